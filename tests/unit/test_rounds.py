"""One robot's planning rounds (core.planner.rounds), in-process: deterministic trees, e-stop
recovery.
"""

from __future__ import annotations

import numpy as np

from core.model.config import load
from core.model.mission import team_view
from core.model.trajectory import emergency_stop
from core.planner.planning import first_plan
from core.planner.rounds import RoundPlanner
from core.wire.fields import Ctx, PlanLimits, PlanWire, decode_body

ESTOP = load("configs/estop.toml")
TEAM = team_view(ESTOP)


def test_an_obstacle_learnt_before_the_first_round_is_fine() -> None:
    rp = RoundPlanner(TEAM, 5)
    assert rp.learn(ESTOP.world.obstacles)  # the unknown wall, before any round
    assert rp.rnd == -1 and rp.left == 0


def test_a_round_is_the_same_whenever_it_is_restarted() -> None:
    """Restarting a round mid-way (a plan or an obstacle arrived) gives the tree a round
    started on that plan would have had: the budget is grown again in the same chunks."""
    rp_a, rp_b = RoundPlanner(TEAM, 9), RoundPlanner(TEAM, 9)
    plan, _, _ = first_plan(rp_a.tree, TEAM)
    assert plan is not None
    rp_a.start(plan, "p", 3.0, 3, 0.1)
    rp_a.grow_chunk()
    rp_a.grow_chunk()  # ... then restarted:
    rp_a.start(plan, "p", 3.0, 3, 0.1)
    rp_a.grow_rest()
    rp_b.start(plan, "p", 3.0, 3, 0.1)
    rp_b.grow_rest()
    assert rp_a.tree.size == rp_b.tree.size
    np.testing.assert_array_equal(rp_a.tree.segments(), rp_b.tree.segments())


def test_a_warm_up_grows_a_scratch_tree_and_leaves_mine_as_it_was() -> None:
    """``warm_up`` (at a robot's start-up) grows iterations, but a round grown after it is the
    tree that round would have been without it: its own tree, stream and budget untouched."""
    rp_a, rp_b = RoundPlanner(TEAM, 9), RoundPlanner(TEAM, 9)
    assert rp_a.warm_up(16) == 16
    assert rp_a.tree.size == 0 and rp_a.iterations == 0 and rp_a.left == 0
    plan, _, _ = first_plan(rp_a.tree, TEAM)
    plan_b, _, _ = first_plan(rp_b.tree, TEAM)
    assert plan is not None and plan_b is not None and plan.cost() == plan_b.cost()
    for rp, p in ((rp_a, plan), (rp_b, plan_b)):
        rp.start(p, "p", 3.0, 3, 0.1)
        rp.grow_rest()
    np.testing.assert_array_equal(rp_a.tree.segments(), rp_b.tree.segments())


def test_after_an_estop_the_braked_team_finds_a_valid_way_to_the_goal() -> None:
    rp = RoundPlanner(TEAM, 11)
    plan, _, _ = first_plan(rp.tree, TEAM)
    assert plan is not None
    stop = emergency_stop(plan, 9.8, TEAM.shape.a_max)
    assert rp.cost(stop) == float("inf")  # it stops short of the goal
    rp.learn(ESTOP.world.obstacles)
    lim = PlanLimits.of(TEAM.shape)
    for rnd in range(10, 80):
        rp.start(stop, "estop", float(rnd), rnd, 0.1)
        assert rp.persistent and rp.t_root == stop.tf
        rp.grow_rest()
        cand = rp.finish(stop, float(rnd + 1), 0.1)
        if cand is not None:
            break
    else:
        raise AssertionError("no way to the goal from the braked state in 70 rounds")
    assert cand.t_switch >= rnd + 1 + 0.1 - 1e-9 and cand.cost < float("inf")
    got = decode_body(PlanWire, cand.plan.to_dict()).plan()
    Ctx((), lim).plan(got, cand.plan.digest())  # what every receiver checks
    assert rp.knowledge.checker.plan_free(cand.plan, t_from=cand.t_switch)
    q, v, _ = cand.plan.state(np.array(cand.t_switch - 1e-6))
    np.testing.assert_allclose(v, 0.0, atol=1e-9)  # held at rest until the switch


def test_realtime_growth_ends_near_its_deadline_in_small_calls() -> None:
    """``grow_for`` asks the tree for what fits in the time left (at least one iteration), so
    it never runs a whole batch past the deadline. A fake clock: 1 ms per iteration."""
    rp = RoundPlanner(TEAM, 3)
    plan, _, _ = first_plan(rp.tree, TEAM)
    assert plan is not None
    rp.start(plan, "p", 3.0, 3, 0.1)
    now = [0.0]
    real_grow = rp.tree.grow

    def grow(iterations: int | None = None, **kw: object) -> object:
        assert iterations is not None and iterations >= 1
        before = rp.tree.stats.iterations
        out = real_grow(iterations, **kw)  # type: ignore[arg-type]
        now[0] += 1e-3 * (rp.tree.stats.iterations - before)
        return out

    rp.tree.grow = grow  # type: ignore[method-assign]
    assert rp.grow_for(-1.0, clock=lambda: now[0]) == 0  # past its deadline: nothing
    done = rp.grow_for(0.0105, clock=lambda: now[0])
    assert 10 <= done <= 11 and now[0] < 0.0105 + 1e-3  # within one iteration of it
    assert rp.grow_for(now[0] + 1e-6, clock=lambda: now[0]) == 1  # at least one
    # a CPU budget (clock) cut short by the end of the window on the wall clock
    wall = [5.0]
    assert rp.grow_for(now[0] + 1.0, clock=lambda: now[0], until=5.0,
                       wall=lambda: wall[0]) == 0
    t0 = now[0]
    done = rp.grow_for(now[0] + 1.0, clock=lambda: now[0], until=5.0 + 4.5e-3,
                       wall=lambda: wall[0] + now[0] - t0)
    assert 1 <= done <= 5 + 16  # stopped by the wall, not the budget (1000 iterations)


def test_a_round_bids_a_shortcut_of_its_plan_when_its_tree_finds_nothing() -> None:
    """Item 4 of issue 22: a round also tries shortcuts of ``τ`` after its switch, so a tree
    that found nothing (bound too tight, budget too small) still bids a local improvement."""
    rp = RoundPlanner(TEAM, 3)
    tree = rp.tree
    tree.reset(0.0, TEAM.shape.start, np.zeros_like(TEAM.shape.start))
    plan = None
    while plan is None:
        plan = tree.grow(100)  # (unrefined: first_plan would shortcut it)
    rp.start(plan, "p", 0.0, 0, 0.1)
    rp.grow_rest()
    assert rp.tree.best is None or rp.tree.best.t0 == rp.t_root
    before = rp.tree.stats.shortcuts_tried
    cand = rp.finish(plan, 1.0, 0.1)
    assert rp.tree.stats.shortcuts_tried - before == -(-TEAM.planner.iterations_per_round // 4)
    assert cand is not None and cand.cost < plan.cost() and cand.t_switch == rp.t_root
    assert rp.knowledge.checker.plan_free(cand.plan, t_from=cand.t_switch)
    ts = np.linspace(plan.t0, cand.t_switch, 20)
    np.testing.assert_allclose(cand.plan.state(ts)[0], plan.state(ts)[0], atol=1e-9)
