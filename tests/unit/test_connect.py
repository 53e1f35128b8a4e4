"""The bidirectional search (core/planner/connect.py) and the adaptive dynamic domains."""

from __future__ import annotations

import dataclasses

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import load
from core.model.mission import reaches_goal
from core.model.trajectory import validate
from core.planner.planning import rrt_settings
from core.planner.rrt import DimtRRT


def _planner(path: str, seed: int, **kw) -> tuple[DimtRRT, object]:
    scen = load(path)
    sc = scen.shape
    checker = CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds, sc.margin,
                               sc.q_min, sc.q_max)
    settings = dataclasses.replace(rrt_settings(scen), **kw)
    p = DimtRRT(checker, sc.v_max, sc.a_max, sc.goal, settings, seed=seed)
    p.reset(0.0, sc.start, np.zeros(sc.shape.n))
    return p, scen


def test_joined_plan_on_a_map_that_needs_a_turn_is_free_within_limits_and_at_the_goal():
    p, scen = _planner("bench/maps/exit_turn.toml", 1, bidirectional=True)
    plan = None
    while plan is None and p.stats.iterations < 20000:
        plan = p.grow(100)
    assert plan is not None, f"no solution in {p.stats.iterations} iterations"
    sc = scen.shape
    assert p.goal_tree.tree.size > 1  # both trees grew
    assert p.goal_tree.stats.iterations > 0
    validate(plan, n=sc.shape.n, v_max=sc.v_max, a_max=sc.a_max, q_min=sc.q_min,
             q_max=sc.q_max)
    assert reaches_goal(plan, sc)
    assert p.checker.plan_free(plan)
    np.testing.assert_allclose(plan.state(np.array(0.0))[0], sc.start, atol=1e-9)


def test_a_blocked_root_grows_its_domain_back():
    p, _ = _planner("configs/small.toml", 0)
    p.tree.domain[0] = 0.01  # as if the first extension had been blocked
    p.tree.relax_domains(rejected=16, drawn=16, factor=2.0)
    assert p.tree.domain[0] == 0.02
    p.tree.relax_domains(rejected=8, drawn=16, factor=2.0)  # half rejected: unchanged
    assert p.tree.domain[0] == 0.02
    p.grow(2000)
    assert p.size > 1
