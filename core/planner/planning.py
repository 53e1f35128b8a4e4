"""Planning steps shared by the in-process simulation and the robot processes (Algorithm 2).

- :func:`first_plan`: grow from ``x_0`` until a first ``τ`` (or the budget runs out), refined;
- :func:`start_round`: re-root the tree at ``τ.next_node()`` ahead of the clock (line 21);
- :func:`take_improvement`: at the end of a round, ``τ`` spliced with the tree's ``τ*`` if that
  is cheaper (line 10 for the token holder, the bid ``cost(τ) − cost(τ*)`` for the others);
- :func:`rrt_settings`, :func:`lower_bound`: scenario to parameters.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from core.model.config import Scenario
from core.model.trajectory import Plan
from core.planner import dimt
from core.planner.rrt import DimtRRT
from core.planner.rrt_settings import RRTSettings

# An improvement must beat cost(τ) by more than this (s) to count.
MIN_IMPROVEMENT = 1e-9
# shape candidates per coordinate the clearance choice varies (docs/planner.md)
CANDIDATES_PER_COORDINATE = 16


def rrt_settings(scen: Scenario) -> RRTSettings:
    """DIMT-RRT settings of the scenario: ``[planner]`` (docs/planner.md) and the shape's
    goal tolerance."""
    p = scen.planner
    return RRTSettings(step=p.step, goal_bias=p.goal_bias, max_nodes=p.max_nodes,
                       goal_tolerance=scen.shape.goal_tolerance,
                       velocity_scale=p.velocity_scale, bridge_bias=p.bridge_bias,
                       bridge_spread=p.bridge_spread, domain=p.domain,
                       domain_growth=p.domain_growth, shape_candidates=shape_candidates(scen),
                       clearance_levels=p.clearance_levels, along_axis=p.along_axis,
                       bidirectional=p.bidirectional, connect_bias=p.connect_bias,
                       rewire=p.rewire, shortcut_share=p.shortcut_share)


def shape_candidates(scen: Scenario) -> int:
    """``[planner] shape_candidates``, or its rule: 16 per coordinate the choice varies
    (``q_C`` and ``θ``), ``16·(n_c + 1)``."""
    return scen.planner.shape_candidates or CANDIDATES_PER_COORDINATE * (scen.shape.shape.n_c + 1)


def lower_bound(scen: Scenario) -> float:
    """Obstacle-free DIMT time from start to goal (rest to rest)."""
    sc = scen.shape
    z = np.zeros_like(sc.start)
    return float(dimt.sync_time(sc.start, z, sc.goal, z, sc.v_max, sc.a_max))


def first_plan(planner: DimtRRT, scen: Scenario, start_t: float = 0.0,
               progress: Callable[[int], None] | None = None) -> tuple[Plan | None, int, float]:
    """Grow from the start until a first solution or ``first_plan_budget`` iterations, then
    refine it by shortcuts (:func:`refine_tries` of the iterations it took).

    Returns ``(plan, iterations, wall seconds)``.
    """
    sc = scen.shape
    planner.reset(start_t, sc.start, np.zeros_like(sc.start))
    budget = scen.planner.first_plan_budget
    t0 = time.perf_counter()
    done = 0
    plan = None
    while plan is None and done < budget:
        k = min(100, budget - done)
        plan = planner.grow(k)
        done += k
        if progress:
            progress(done)
    if plan is not None:  # refined: shortcut_share tries per iteration it took
        plan = planner.refine(plan, plan.t0, refine_tries(planner.settings, done))
    return plan, planner.stats.iterations, time.perf_counter() - t0


def refine_tries(settings: RRTSettings, iterations: int) -> int:
    """Shortcut tries that go with ``iterations`` grown: ``shortcut_share`` per iteration."""
    return math.ceil(settings.shortcut_share * max(0, iterations))


def start_round(planner: DimtRRT, plan: Plan, t: float, round_s: float,
                lead: float = 0.0) -> float | None:
    """Re-root the tree at ``τ.next_node(t + round + lead)``; returns the root time ``t_root``.

    A τ* found from there can be spliced into τ at ``t_root``, which lies after the round's end
    (plus ``lead``, the time a committed plan needs to reach every robot). None when τ ends
    before the round does: nothing is left to improve.
    """
    if t + round_s >= plan.tf:
        return None
    t_root, q_root, v_root = plan.next_node(t + round_s + lead)
    if t_root >= plan.tf:
        return None
    planner.reset(t_root, q_root, v_root)
    return t_root


def take_improvement(planner: DimtRRT, plan: Plan, t_root: float) -> Plan | None:
    """τ followed until ``t_root`` then the tree's best τ*, if that lowers cost(τ); else None."""
    best = planner.best
    if best is not None and best.t0 == t_root and best.tf < plan.tf - MIN_IMPROVEMENT:
        return plan.spliced(t_root, best)
    return None
