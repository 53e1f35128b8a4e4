"""Shortcut refinement of a plan (core.planner.shortcut): shorter, still valid, free with the
margin, unchanged before its start, deterministic for a stream."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.model.config import load
from core.model.trajectory import validate
from core.planner.planning import first_plan
from core.planner.rounds import RoundPlanner
from core.planner.rrt_settings import RRTStats
from core.planner.shortcut import Shortcutter, segment, segment_free
from tests.unit.test_rrt import dense_clearance

PAPER = load("configs/paper.toml")
PLAIN = dataclasses.replace(PAPER, planner=dataclasses.replace(PAPER.planner, rewire=False))
SC = PAPER.shape
_CACHE: dict[int, tuple] = {}


def _first(seed: int):
    """A first plan of the paper's map (every obstacle known), unrefined (a plain RRT's: no
    rewiring once it is found within its batch), and its checker."""
    if seed not in _CACHE:
        rp = RoundPlanner(PLAIN, seed)
        tree = rp.tree
        tree.reset(0.0, SC.start, np.zeros_like(SC.start))
        plan = None
        while plan is None:
            plan = tree.grow(100)
        _CACHE[seed] = (plan, rp.knowledge.checker)
    return _CACHE[seed]


def _valid(plan) -> None:
    validate(plan, n=SC.shape.n, v_max=SC.v_max, a_max=SC.a_max, q_min=SC.q_min, q_max=SC.q_max)
    q_end, v_end = plan.end_state()
    np.testing.assert_allclose(q_end, SC.goal, atol=1e-6)
    np.testing.assert_allclose(v_end, 0.0, atol=1e-6)


def test_shortcuts_shorten_a_first_plan_and_keep_it_valid_and_free() -> None:
    plan, checker = _first(0)
    stats = RRTStats()
    sc = Shortcutter(checker, SC.v_max, SC.a_max, PAPER.planner.step, stats)
    got = sc.refine(plan, plan.t0, 300, np.random.default_rng(1))
    assert stats.shortcuts_tried == 300 and stats.shortcuts_taken > 0
    assert got.cost() < 0.9 * plan.cost()
    _valid(got)
    assert checker.plan_free(got)
    assert dense_clearance(PAPER, got) > 0.0
    again = Shortcutter(checker, SC.v_max, SC.a_max, PAPER.planner.step, RRTStats()).refine(
        plan, plan.t0, 300, np.random.default_rng(1))
    assert again.digest() == got.digest()  # the same stream, the same plan


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(0.0, 0.9), st.integers(0, 2**16), st.integers(1, 40))
def test_a_refined_plan_is_the_old_one_before_its_start(frac: float, seed: int,
                                                       tries: int) -> None:
    plan, checker = _first(0)
    t_from = plan.t0 + frac * plan.duration
    sc = Shortcutter(checker, SC.v_max, SC.a_max, PAPER.planner.step, RRTStats())
    got = sc.refine(plan, t_from, tries, np.random.default_rng(seed))
    assert got.cost() <= plan.cost() + 1e-9
    _valid(got)
    assert checker.plan_free(got, t_from=t_from)
    ts = np.linspace(plan.t0, t_from, 50)
    np.testing.assert_allclose(got.state(ts)[0], plan.state(ts)[0], atol=1e-9)


def test_a_segment_through_a_wall_is_not_free() -> None:
    _, checker = _first(0)
    z = np.zeros_like(SC.start)
    seg = segment(SC.start, z, SC.goal, z, SC.v_max, SC.a_max)
    assert seg is not None and not segment_free(checker, seg, PAPER.planner.step, SC.a_max)
    assert segment(SC.start, z, SC.start, z, SC.v_max, SC.a_max) is None


def test_a_first_plan_comes_refined() -> None:
    """``first_plan`` spends ``shortcut_share`` tries per iteration on its plan."""
    rp = RoundPlanner(PLAIN, 0)
    plan, iters, _ = first_plan(rp.tree, PLAIN)
    raw, _ = _first(0)
    assert plan is not None and plan.cost() < raw.cost()
    assert rp.tree.stats.shortcuts_tried >= 0.25 * iters
    _valid(plan)
