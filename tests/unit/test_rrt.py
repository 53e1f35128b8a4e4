"""The modified DIMT-RRT (Algorithm 1): solutions, determinism, anytime pruning, tree export."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from core.model.collision import CollisionChecker
from core.model.config import parse
from core.model.trajectory import validate
from core.planner import dimt
from core.planner.rrt import DimtRRT, RRTSettings
from ringfence.sim import lower_bound


def _paper() -> dict:
    with open("configs/paper.toml", "rb") as f:
        return tomllib.load(f)


def _open_field() -> dict:
    """The paper's map without the start fence: an easy problem, solved in few iterations."""
    data = _paper()
    data["world"]["obstacles"] = data["world"]["obstacles"][3:]
    return data


def _planner(data: dict, seed: int, **kw) -> tuple[DimtRRT, object]:
    scen = parse(data, "test")
    sc = scen.shape
    checker = CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds, sc.margin,
                               sc.q_min, sc.q_max)
    settings = RRTSettings(step=scen.planner.step, goal_bias=scen.planner.goal_bias, **kw)
    p = DimtRRT(checker, sc.v_max, sc.a_max, sc.goal, settings, seed=seed)
    p.reset(0.0, sc.start, np.zeros(sc.shape.n))
    return p, scen


def _solve(p: DimtRRT, budget: int, bound: float = math.inf):
    found = None
    while found is None and p.stats.iterations < budget:
        found = p.grow(50, bound=bound)
    return found


def dense_clearance(scen, plan, dt: float = 0.05, k: int = 512) -> float:
    """Independent check: signed distance of densely sampled boundaries along the plan."""
    sh = scen.shape.shape
    ts = np.arange(plan.t0, plan.tf + dt, dt)
    pts = sh.boundary(plan.state(ts)[0], k)  # (T, k, 2)
    xmin, ymin, xmax, ymax = scen.world.bounds
    best = float(np.min([pts[..., 0] - xmin, xmax - pts[..., 0], pts[..., 1] - ymin,
                         ymax - pts[..., 1]]))
    for o in scen.world.obstacles:
        best = min(best, float(o.distance(pts).min()))
    return best


def _check_solution(scen, plan) -> None:
    sc = scen.shape
    validate(plan, n=sc.shape.n, v_max=sc.v_max, a_max=sc.a_max, q_min=sc.q_min, q_max=sc.q_max)
    q_end, v_end = plan.end_state()
    np.testing.assert_allclose(q_end, sc.goal, atol=1e-6)
    np.testing.assert_allclose(v_end, 0.0, atol=1e-6)
    np.testing.assert_allclose(plan.state(np.array(plan.t0))[0], sc.start, atol=1e-9)
    assert dense_clearance(scen, plan) > 0.0


@pytest.mark.parametrize("seed", [0])
def test_paper_first_solution_is_free_c1_and_reaches_goal(seed):
    p, scen = _planner(_paper(), seed)
    plan = _solve(p, scen.planner.first_plan_budget)
    assert plan is not None, f"no solution in {p.stats.iterations} iterations"
    _check_solution(scen, plan)
    assert plan.cost() >= lower_bound(scen) - 1e-9


def test_deterministic_for_seed_and_budget():
    a, _ = _planner(_open_field(), 5)
    b, _ = _planner(_open_field(), 5)
    pa, pb = a.grow(300), b.grow(300)
    assert a.size == b.size and a.stats == b.stats
    assert (pa is None) == (pb is None)
    if pa is not None:
        assert pa.digest() == pb.digest()
    np.testing.assert_array_equal(a.segments(), b.segments())
    c, _ = _planner(_open_field(), 6)
    c.grow(300)
    assert c.size != a.size or not np.array_equal(c.segments(), a.segments())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_refill_is_the_bridge_test(seed):
    """The pool holds the free configurations of a uniform batch, a ``bridge_bias`` share of
    them replaced by bridge midpoints (both ends collide, the midpoint is free), shuffled:
    checked against the definition, every configuration of the batch checked (without the
    shape choice, which tests/unit/test_shape_choice.py checks)."""
    p, _ = _planner(_paper(), seed, shape_candidates=1)
    ch, st = p.checker, p.settings
    p.reseed([seed, 9])
    p.sampler.refill()
    got = np.array(p.sampler.pool[::-1])
    rng = np.random.default_rng([seed, 9])
    lo, hi = ch.q_min, ch.q_max
    qs = rng.uniform(lo, hi, size=(st.pool, len(lo)))
    free = qs[~ch.collides(qs)]
    want = int(round(st.bridge_bias * len(free)))
    q1 = rng.uniform(lo, hi, size=(st.bridge_draws * st.pool, len(lo)))
    spread = st.bridge_spread * (hi - lo)
    q2 = q1 + rng.normal(0.0, 1.0, q1.shape) * spread
    mid = 0.5 * (q1 + q2)
    bridges = mid[ch.collides(q1) & ch.collides(q2) & ~ch.collides(mid)][:want]
    assert 0 < len(bridges) <= want
    order = rng.permutation(len(free))
    want_pool = np.concatenate([free[: len(free) - len(bridges)], bridges])[order]
    np.testing.assert_array_equal(got, want_pool)
    assert not ch.collides(got).any()


def test_a_restart_with_the_same_seed_reuses_its_first_batch_and_grows_the_same_tree():
    """A round restarted on a new root with the seed it had (a plan adopted mid-round) takes
    its first sampling batch from the last time, and grows exactly the tree a fresh one does."""
    data = _paper()
    a, scen = _planner(data, 4)
    b, _ = _planner(data, 4)
    sc = scen.shape
    root = (np.asarray(sc.start) + [0.0, 3.0, 2.0, 0.1], np.array([0.0, 0.5, 0.2, 0.0]))
    a.reseed([4, 17])
    a.grow(60)
    assert a.stats.refills >= 1 and a.stats.refills_reused == 0
    a.clear()
    a.reseed([4, 17])
    a.reset(5.0, *root)
    before = a.stats.refills
    got = a.grow(120)
    assert a.stats.refills_reused == 1
    b.reseed([4, 17])
    b.clear()
    b.reset(5.0, *root)
    want = b.grow(120)
    assert b.stats.refills_reused == 0 and a.stats.refills - before == b.stats.refills - 1
    assert a.size == b.size and a.stats.iterations - 60 == b.stats.iterations
    np.testing.assert_array_equal(a.segments(), b.segments())
    assert (got is None) == (want is None) and (got is None or got.digest() == want.digest())
    # another seed, or new obstacle knowledge, draws its own batch
    a.reseed([4, 18])
    a.grow(10)
    a.set_checker(a.checker.with_obstacles(scen.world.obstacles))
    a.reseed([4, 17])
    a.grow(10)
    assert a.stats.refills_reused == 1


def test_anytime_solutions_only_improve_and_respect_the_bound():
    p, scen = _planner(_open_field(), 1)
    first = _solve(p, 3000)
    assert first is not None
    _check_solution(scen, first)
    costs, plans = [first.cost()], []
    while p.stats.iterations < 2500:
        plan = p.grow(100)  # the bound is the best τ* so far
        if plan is not None:
            plans.append(plan)
            costs.append(plan.cost())
    assert all(b < a for a, b in zip(costs, costs[1:], strict=False))
    # (rewiring finds many: the dense check of five of them, spread, the last included)
    for plan in plans[::-1][::max(1, len(plans) // 4)][:5]:
        _check_solution(scen, plan)
    # with cost(τ) = the obstacle-free lower bound nothing can improve: every node is pruned
    q, _ = _planner(_open_field(), 1)
    assert _solve(q, 500, bound=lower_bound(scen)) is None
    assert q.size == 1 and q.stats.pruned > 0


def test_growth_stops_at_its_budget_or_its_deadline():
    """Termination: exactly the iteration budget; with a deadline, batches are drawn while the
    clock is before it (a fake clock that ticks once per batch), none once it is past."""
    p, _ = _planner(_open_field(), 2)
    p.grow(37)
    assert p.stats.iterations == 37
    p.grow(deadline=0.0, clock=lambda: 1.0)
    assert p.stats.iterations == 37
    ticks = iter(range(100))
    p.grow(deadline=3.0, clock=lambda: float(next(ticks)))
    assert p.stats.iterations == 37 + 3 * p.settings.batch


def test_nodes_respect_limits_and_are_not_in_inevitable_collision():
    p, scen = _planner(_paper(), 3)
    p.grow(400)
    sc = scen.shape
    q, v = p.tree.q[: p.size], p.tree.v[: p.size]
    assert np.all(np.abs(v) <= sc.v_max * (1 + 1e-9))
    assert not np.any(p.checker.collides(q))
    # the maximum-braking continuation of every node stays free (line 8)
    from core.model.trajectory import braking

    for k in range(0, p.size, max(1, p.size // 40)):
        stop = braking(0.0, q[k], v[k], sc.a_max)
        assert p.checker.plan_free(stop)


def test_root_reset_and_size_bound_and_export():
    p, scen = _planner(_open_field(), 2, max_nodes=150)
    p.grow(800)  # (a full tree restarts: the whole budget is grown)
    assert p.size <= 150 and p.stats.restarts >= 1 and p.stats.iterations == 800
    seg = p.segments()
    assert seg.shape == (p.size - 1, 2, 2)
    assert p.reset(0.0, scen.shape.start, np.zeros(4)) is False  # same root: tree kept
    assert p.size > 1
    assert p.reset(1.0, scen.shape.start + [0, 1, 0, 0], np.zeros(4)) is True
    assert p.size == 1 and p.best is None


def test_nearest_uses_one_vectorized_dimt_call():
    p, scen = _planner(_open_field(), 4)
    p.grow(200)
    n = p.size
    sc = scen.shape
    goal = sc.goal
    times = dimt.sync_time(p.tree.q[:n], p.tree.v[:n], goal, np.zeros(4), sc.v_max, sc.a_max)
    loop = [float(dimt.sync_time(p.tree.q[i], p.tree.v[i], goal, np.zeros(4), sc.v_max, sc.a_max))
            for i in range(n)]
    np.testing.assert_allclose(times, loop, rtol=1e-12)


def test_nearest_respects_dynamic_domains():
    """Line 5: the nearest by DIMT among the nodes whose dynamic domain holds the sample."""
    p, scen = _planner(_paper(), 2)
    p.grow(300)
    n = p.size
    assert np.any(np.isfinite(p.tree.domain[:n])) and np.any(np.isinf(p.tree.domain[:n]))
    sc = scen.shape
    for _ in range(20):
        q, v, _ = p.sample()
        t = dimt.sync_time(p.tree.q[:n], p.tree.v[:n], q, v, sc.v_max, sc.a_max)
        t = np.where(t <= p.tree.domain[:n], t, np.inf)
        want = int(np.argmin(t)) if np.isfinite(t.min()) else -1
        assert p.nearest.node(q, v) == want


def test_a_tree_keeps_yielding_solutions_after_its_first() -> None:
    """Issue 22: once ``x_f`` is a node, goal samples connect the nodes of least
    ``cost + DIMT(·, x_f)`` directly instead of finding the goal node at T = 0, so one tree
    yields more than one solution; each is a valid plan and beats the last. (Rewiring off:
    the goal connections alone; with it, test_rewire.py.)"""
    p, scen = _planner(_paper(), 2, rewire=False)
    first = _solve(p, 4000)
    assert first is not None
    costs, plans = [first.cost()], [first]
    while p.stats.iterations < 5000:
        plan = p.grow(200)
        if plan is not None:
            costs.append(plan.cost())
            plans.append(plan)
    assert len(costs) >= 2 and p.stats.goal_joins >= 1
    assert all(b < a for a, b in zip(costs, costs[1:], strict=False))
    sc = scen.shape
    for plan in plans[1:]:
        validate(plan, n=sc.shape.n, v_max=sc.v_max, a_max=sc.a_max, q_min=sc.q_min,
                 q_max=sc.q_max)
        assert p.checker.plan_free(plan)
    _check_solution(scen, plans[-1])  # (and the dense, independent check of the last)
