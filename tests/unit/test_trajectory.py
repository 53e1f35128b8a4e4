"""Tests of core.model.trajectory: C1 plans τ(t), composition, braking, validation and the wire."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from core.model.trajectory import (
    MAX_SEGMENTS,
    WIRE_VERSION,
    Plan,
    PlanError,
    braking,
    braking_states,
    emergency_stop,
    validate,
)

SETTINGS = settings(derandomize=True, deadline=None, max_examples=60)


@st.composite
def plans(draw, n: int | None = None, max_segments: int = 8) -> Plan:
    n = draw(st.integers(1, 5)) if n is None else n
    m = draw(st.integers(1, max_segments))
    f = st.floats
    t0 = draw(f(-50.0, 50.0))
    q0 = draw(st.lists(f(-20.0, 20.0), min_size=n, max_size=n))
    v0 = draw(st.lists(f(-3.0, 3.0), min_size=n, max_size=n))
    d = draw(st.lists(f(0.01, 3.0), min_size=m, max_size=m))
    acc = draw(st.lists(st.lists(f(-2.0, 2.0), min_size=n, max_size=n), min_size=m,
                        max_size=m))
    return Plan.from_controls(t0, q0, v0, d, acc)


def reference_states(plan: Plan, per_segment: int = 400):
    """(t, q, v, a) on a fine grid containing every breakpoint, by explicit integration:
    v from the cumulative sum of the piecewise-constant acceleration, q by the trapezoid rule
    (both exact on such a grid: a is constant and v linear between grid points)."""
    ts, accs = [], []
    for i in range(plan.m):
        g = np.linspace(plan.t[i], plan.t[i + 1], per_segment + 1)[:-1]
        ts.append(g)
        accs.append(np.broadcast_to(plan.a[i], (per_segment, plan.n)))
    t = np.concatenate([*ts, [plan.tf]])
    a = np.concatenate(accs)  # acceleration on [t_k, t_k+1)
    h = np.diff(t)[:, None]
    v = plan.v[0] + np.concatenate([np.zeros((1, plan.n)), np.cumsum(a * h, 0)])
    q = plan.q[0] + np.concatenate([np.zeros((1, plan.n)), np.cumsum(0.5 * (v[1:] + v[:-1]) * h,
                                                                     0)])
    return t, q, v, np.vstack([a, a[-1:]])


# ------------------------------------------------------------------------ evaluation


@SETTINGS
@given(plans())
def test_from_controls_is_c1_at_every_breakpoint(plan: Plan) -> None:
    eps = 1e-7
    vmax = float(np.max(np.abs(plan.segment_velocity_bounds())))
    amax = float(np.max(np.abs(plan.a)))
    for tb in plan.t[1:-1]:
        qa, va, _ = plan.state(tb - eps)
        qb, vb, _ = plan.state(tb + eps)
        assert np.all(np.abs(qb - qa) <= 2 * eps * vmax + 1e-9)
        assert np.all(np.abs(vb - va) <= 2 * eps * amax + 1e-9)
    # and the stored start state of every segment is the end state of the previous one
    d = np.diff(plan.t)[:-1, None]
    np.testing.assert_allclose(plan.q[:-1] + plan.v[:-1] * d + 0.5 * plan.a[:-1] * d * d,
                               plan.q[1:], rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(plan.v[:-1] + plan.a[:-1] * d, plan.v[1:], rtol=1e-12,
                               atol=1e-12)


@SETTINGS
@given(plans())
def test_state_matches_explicit_integration(plan: Plan) -> None:
    t, q, v, a = reference_states(plan)
    qs, vs, as_ = plan.state(t)
    assert qs.shape == vs.shape == as_.shape == (len(t), plan.n)
    np.testing.assert_allclose(qs, q, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(vs, v, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(as_[:-1], a[:-1], rtol=0, atol=0)


@SETTINGS
@given(plans(), st.integers(0, 2**32 - 1))
def test_state_vectorized_over_any_time_shape(plan: Plan, seed: int) -> None:
    rng = np.random.default_rng(seed)
    times = rng.uniform(plan.t0 - 1.0, plan.tf + 1.0, (3, 4))
    q, v, a = plan.state(times)
    assert q.shape == (3, 4, plan.n)
    for idx in np.ndindex(3, 4):
        qi, vi, ai = plan.state(times[idx])
        np.testing.assert_array_equal(q[idx], qi)
        np.testing.assert_array_equal(v[idx], vi)
        np.testing.assert_array_equal(a[idx], ai)


@SETTINGS
@given(plans())
def test_state_at_one_time_equals_the_array_path_bit_for_bit(plan: Plan) -> None:
    """The scalar path (one time) at breakpoints and outside the plan, and it never aliases."""
    times = np.r_[plan.t, plan.t0 - 1.0, plan.tf + 1.0, 0.5 * (plan.t[:-1] + plan.t[1:])]
    q, v, a = plan.state(times)
    for k, x in enumerate(times):
        for got, want in zip(plan.state(float(x)), (q[k], v[k], a[k]), strict=True):
            np.testing.assert_array_equal(got, want)
            np.testing.assert_array_equal(np.signbit(got), np.signbit(want))
    before = plan.a.copy()
    plan.state(plan.t0)[2][:] = 99.0  # the returned arrays are the caller's
    np.testing.assert_array_equal(plan.a, before)


@SETTINGS
@given(plans())
def test_state_outside_the_plan_holds_or_coasts(plan: Plan) -> None:
    q, v, a = plan.state(plan.t0 - 2.0)
    np.testing.assert_array_equal(q, plan.q[0])
    np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_array_equal(a, 0.0)
    qe, ve = plan.end_state()
    q, v, a = plan.state(plan.tf + 2.0)
    np.testing.assert_allclose(q, qe + 2.0 * ve, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v, ve, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(a, 0.0)


def test_from_controls_drops_empty_segments_and_rest() -> None:
    p = Plan.from_controls(1.0, [0.0, 0.0], [1.0, 0.0], [0.0, 2.0, 0.0, 1.0],
                           [[9, 9], [1, 0], [9, 9], [0, -1]])
    assert p.m == 2
    np.testing.assert_allclose(p.t, [1.0, 3.0, 4.0])
    np.testing.assert_allclose(p.a, [[1, 0], [0, -1]])
    r = Plan.from_controls(1.0, [2.0, 3.0], [0.0, 0.0], [0.0], [[1.0, 1.0]])
    assert r.duration == 0 and r.m == 1
    np.testing.assert_array_equal(r.state(5.0)[0], [2.0, 3.0])
    assert p.cost() == p.duration == 3.0


# ----------------------------------------------------------------------- composition


def assert_same_states(p1: Plan, p2: Plan, t_a: float, t_b: float) -> None:
    ts = np.linspace(t_a, t_b, 201)
    for x, y in zip(p1.state(ts)[:2], p2.state(ts)[:2], strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-9)


@SETTINGS
@given(plans(), st.floats(-0.2, 1.2), st.booleans())
def test_truncated(plan: Plan, frac: float, at_breakpoint: bool) -> None:
    t_end = plan.t0 + frac * plan.duration
    if at_breakpoint:
        t_end = float(plan.t[len(plan.t) // 2])
    tr = plan.truncated(t_end)
    t_clip = min(max(t_end, plan.t0), plan.tf)
    assert tr.t0 == plan.t0
    if t_clip <= plan.t0:
        assert tr.duration == 0
        np.testing.assert_array_equal(tr.q[0], plan.q[0])
        return
    assert tr.tf == t_clip
    assert np.all(np.diff(tr.t) > 0)  # no empty segment, even when cut at a breakpoint
    assert_same_states(tr, plan, plan.t0, t_clip)
    validate(tr, n=plan.n, v_max=1e9, a_max=1e9)


@SETTINGS
@given(plans(), st.floats(-0.2, 1.2), st.floats(-0.2, 1.2), st.booleans())
def test_window(plan: Plan, fa: float, fb: float, at_breakpoints: bool) -> None:
    t_a, t_b = plan.t0 + fa * plan.duration, plan.t0 + fb * plan.duration
    if at_breakpoints:
        t_a, t_b = float(plan.t[0]), float(plan.t[-1 - plan.m // 2])
    w = plan.window(t_a, t_b)
    ca = min(max(t_a, plan.t0), plan.tf)
    cb = min(max(t_b, ca), plan.tf)
    assert w.t0 == ca
    if cb <= ca:
        assert w.duration == 0
        np.testing.assert_allclose(w.q[0], plan.state(ca)[0])
        return
    assert w.tf == cb
    assert np.all(np.diff(w.t) > 0)
    assert_same_states(w, plan, ca, cb)
    # interior breakpoints are the original ones
    inner = plan.t[(plan.t > ca) & (plan.t < cb)]
    np.testing.assert_array_equal(w.t[1:-1], inner)
    validate(w, n=plan.n, v_max=1e9, a_max=1e9)


@SETTINGS
@given(plans(n=3), st.floats(0.0, 1.0), plans(n=3))
def test_then_and_spliced(plan: Plan, frac: float, shape_of_tail: Plan) -> None:
    t_s = plan.t0 + frac * plan.duration
    q, v, _ = plan.state(t_s)
    d = np.diff(shape_of_tail.t)
    tail = Plan.from_controls(t_s, q, v, d, shape_of_tail.a)
    sp = plan.spliced(t_s, tail)
    if t_s > plan.t0:
        assert_same_states(sp, plan, plan.t0, t_s)
    assert_same_states(sp, tail, t_s, tail.tf)
    assert sp.t0 == plan.t0 and sp.tf == pytest.approx(tail.tf)
    validate(sp, n=3, v_max=1e9, a_max=1e9)
    # then: a plan ending where the next starts
    head = plan.truncated(t_s)
    joined = head.then(tail)
    if head.duration > 0:
        assert joined.m == head.m + tail.m
    np.testing.assert_allclose(joined.t[-1], tail.tf)


def test_then_rejects_gaps_and_jumps() -> None:
    a = Plan.from_controls(0.0, [0.0], [1.0], [1.0], [[0.0]])
    good = Plan.from_controls(1.0, [1.0], [1.0], [1.0], [[0.0]])
    assert a.then(good).m == 2
    late = Plan.from_controls(1.5, [1.0], [1.0], [1.0], [[0.0]])
    with pytest.raises(PlanError, match="join at t=1 but next plan starts at 1.5"):
        a.then(late)
    jump = Plan.from_controls(1.0, [1.1], [1.0], [1.0], [[0.0]])
    with pytest.raises(PlanError, match="not C1"):
        a.then(jump)
    kink = Plan.from_controls(1.0, [1.0], [0.5], [1.0], [[0.0]])
    with pytest.raises(PlanError, match="not C1"):
        a.then(kink)
    # empty plans on either side are neutral
    assert a.then(Plan.rest(7.0, [3.0])) is a
    assert Plan.rest(-3.0, [0.0]).then(good) is good


def test_next_node() -> None:
    p = Plan.from_controls(0.0, [0.0], [0.0], [1.0, 2.0, 1.0], [[1.0], [0.0], [-1.0]])
    tk, qk, vk = p.knots()
    np.testing.assert_allclose(tk, [0, 1, 3, 4])
    np.testing.assert_allclose(qk[:, 0], [0, 0.5, 2.5, 3.0])
    np.testing.assert_allclose(vk[:, 0], [0, 1, 1, 0])
    assert p.next_node(-1.0)[0] == 0.0
    t, q, v = p.next_node(0.0)  # strictly after
    assert t == 1.0 and q[0] == pytest.approx(0.5) and v[0] == pytest.approx(1.0)
    assert p.next_node(0.5)[0] == 1.0
    assert p.next_node(1.0)[0] == 3.0
    assert p.next_node(3.999)[0] == 4.0
    t, q, v = p.next_node(4.0)  # at or after the end: the final state
    assert t == 4.0 and q[0] == pytest.approx(3.0) and v[0] == pytest.approx(0.0)
    assert p.next_node(10.0)[0] == 10.0


def test_position_range_includes_turning_points() -> None:
    p = Plan.from_controls(0.0, [0.0, 0.0], [2.0, -1.0], [4.0], [[-1.0, 0.0]])
    lo, hi = p.position_range()
    np.testing.assert_allclose(lo, [0.0, -4.0])
    np.testing.assert_allclose(hi, [2.0, 0.0])  # q0 peaks at t=2, q0(2) = 2


# --------------------------------------------------------------------------- braking


# velocities are 0 or not tiny: see test_braking_with_a_tiny_velocity_gives_a_valid_plan
SPEEDS = st.one_of(st.just(0.0), st.floats(1e-3, 5.0), st.floats(-5.0, -1e-3))


@SETTINGS
@given(st.integers(1, 5).flatmap(lambda n: st.tuples(
    st.lists(st.floats(-10, 10), min_size=n, max_size=n),
    st.lists(SPEEDS, min_size=n, max_size=n),
    st.lists(st.floats(0.05, 3.0), min_size=n, max_size=n))), st.floats(-10, 10))
def test_braking(args, t0: float) -> None:
    q0, v0, a_max = (np.array(x) for x in args)
    b = braking(t0, q0, v0, a_max)
    n = len(q0)
    assert b.t0 == t0
    stop = np.abs(v0) / a_max
    assert b.tf == pytest.approx(t0 + stop.max(), abs=1e-12)
    qe, ve = b.end_state()
    np.testing.assert_allclose(ve, 0.0, atol=1e-12)
    np.testing.assert_allclose(qe, q0 + v0 * stop / 2, rtol=1e-10, atol=1e-10)  # v²/(2a)
    assert np.all(np.abs(b.a) <= a_max * (1 + 1e-12))
    validate(b, n=n, v_max=np.abs(v0) + 1e-9, a_max=a_max)
    # dimension j decelerates at a_j until |v_j|/a_j, then stays at rest
    ts = t0 + np.linspace(0.0, stop.max() + 1.0, 301)
    _, v, a = b.state(ts)
    for j in range(n):
        moving = ts - t0 < stop[j] - 1e-9
        resting = ts - t0 > stop[j] + 1e-9
        np.testing.assert_allclose(a[moving, j], -np.sign(v0[j]) * a_max[j])
        np.testing.assert_allclose(v[moving, j], v0[j] - np.sign(v0[j]) * a_max[j] *
                                   (ts[moving] - t0), atol=1e-10)
        np.testing.assert_allclose(v[resting, j], 0.0, atol=1e-10)
        np.testing.assert_array_equal(a[resting, j], 0.0)
    # braking_states (the batch formula) gives the same positions
    s = np.linspace(0.0, stop.max() + 0.5, 37)
    bs = braking_states(q0[None], v0[None], a_max, s)
    assert bs.shape == (1, len(s), n)
    np.testing.assert_allclose(bs[0], b.state(t0 + s)[0], rtol=1e-10, atol=1e-10)


def test_braking_with_a_tiny_velocity_gives_a_valid_plan() -> None:
    b = braking(100.0, [0.0, 0.0], [1.0, 1e-17], [1.0, 1.0])
    validate(b, n=2, v_max=1.0, a_max=1.0)


def test_braking_from_rest_is_a_rest_plan() -> None:
    b = braking(2.0, [1.0, 2.0], [0.0, 0.0], 1.0)
    assert b.duration == 0
    np.testing.assert_array_equal(b.state(5.0)[0], [1.0, 2.0])


def test_braking_states_batch_equals_per_state_braking() -> None:
    rng = np.random.default_rng(7)
    q0 = rng.uniform(-5, 5, (6, 3))
    v0 = rng.uniform(-2, 2, (6, 3))
    v0[2, 1] = 0.0
    a_max = np.array([0.5, 1.0, 2.0])
    s = np.linspace(0.0, 6.0, 25)
    got = braking_states(q0, v0, a_max, s)
    assert got.shape == (6, 25, 3)
    for k in range(6):
        np.testing.assert_allclose(got[k], braking(0.0, q0[k], v0[k], a_max).state(s)[0],
                                   rtol=1e-10, atol=1e-10)


@SETTINGS
@given(plans(n=2), st.floats(0.0, 1.0))
def test_emergency_stop(plan: Plan, frac: float) -> None:
    a_max = np.array([2.0, 2.0])  # the plans' accelerations are within ±2
    t_s = plan.t0 + frac * plan.duration
    stop = np.abs(plan.state(t_s)[1]) / a_max
    assume(np.all((stop == 0) | (stop > 1e-6)))  # see the tiny-velocity bug above
    e = emergency_stop(plan, t_s, a_max)
    if t_s > plan.t0:
        assert_same_states(e, plan, plan.t0, t_s)
    q, v, _ = plan.state(t_s)
    assert_same_states(e.window(t_s, e.tf), braking(t_s, q, v, a_max), t_s, e.tf)
    np.testing.assert_allclose(e.end_state()[1], 0.0, atol=1e-9)
    validate(e, n=2, v_max=1e9, a_max=a_max)


# ------------------------------------------------------------------------------ wire


def packed(plan: Plan) -> bytes:
    return msgpack.packb(plan.to_dict())


@settings(derandomize=True, deadline=None, max_examples=100)
@given(st.integers(1, 6), st.integers(1, 12), st.data())
def test_wire_round_trip_is_exact(n: int, m: int, data) -> None:
    # any float64 at all, NaN and infinities included: the wire is bit-exact
    fl = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
    t = np.array(data.draw(st.lists(fl, min_size=m + 1, max_size=m + 1)))
    q, v, a = (np.array(data.draw(st.lists(fl, min_size=m * n, max_size=m * n))).reshape(m, n)
               for _ in range(3))
    plan = Plan(t=t, q=q, v=v, a=a)
    back = Plan.from_dict(msgpack.unpackb(packed(plan)))
    for x, y in ((plan.t, back.t), (plan.q, back.q), (plan.v, back.v), (plan.a, back.a)):
        assert x.shape == y.shape and x.dtype == y.dtype == np.float64
        assert x.tobytes() == y.tobytes()
    assert back.digest() == plan.digest()
    assert back.q.flags.writeable  # a private copy, not a view of the message buffer


@SETTINGS
@given(plans())
def test_wire_round_trip_of_real_plans(plan: Plan) -> None:
    back = Plan.from_dict(msgpack.unpackb(packed(plan)))
    assert back.digest() == plan.digest()
    assert_same_states(back, plan, plan.t0, plan.tf)




def test_packed_size_of_a_200_segment_plan_is_compact() -> None:
    rng = np.random.default_rng(1)
    plan = Plan.from_controls(0.0, rng.normal(size=4), rng.normal(size=4),
                              rng.uniform(0.1, 1.0, 200), rng.normal(size=(200, 4)))
    size = len(packed(plan))
    # raw payload: (201 + 3·200·4)·8 = 20,808 bytes; msgpack adds a few dozen bytes of framing
    assert 20_808 < size < 20_808 + 100
    assert size < 30_000


def test_digest_changes_with_the_numbers() -> None:
    p = Plan.from_controls(0.0, [0.0], [1.0], [1.0], [[0.0]])
    p2 = Plan.from_controls(0.0, [0.0], [1.0], [1.0], [[1e-12]])
    assert p.digest() != p2.digest()
    assert len(p.digest()) == 16


def good_dict() -> dict:
    return Plan.from_controls(0.0, [0.0, 0.0], [1.0, 0.0], [1.0, 2.0],
                              [[0.0, 1.0], [0.0, -1.0]]).to_dict()


def _with(**kw) -> dict:
    d = good_dict()
    for k, v in kw.items():
        if v is None:
            del d[k]
        else:
            d[k] = v
    return d


@pytest.mark.parametrize(("msg", "match"), [
    ([1, 2], "must be a dict, got list"),
    (_with(v=2), "wire version 2 is not 1"),
    (_with(v="1"), "wire version '1' is not 1"),
    (_with(v=None), "wire version None"),
    (_with(n="2"), "'n' and 'm' must be integers"),
    (_with(m=2.0), "'n' and 'm' must be integers"),
    (_with(n=0), "1 <= n <= 64"),
    (_with(n=65), "1 <= n <= 64"),
    (_with(m=0), "plan has 0 segments"),
    (_with(m=MAX_SEGMENTS + 1), f"plan has {MAX_SEGMENTS + 1} segments"),
    (_with(m=10**12), "segments"),
    (_with(t=b"\x00" * 16), "field 't' has 16 bytes"),
    (_with(q=b"\x00" * 40), "field 'q' has 40 bytes"),
    (_with(vel=b""), "field 'vel' has 0 bytes"),
    (_with(a=[0.0] * 4), "field 'a' must be bytes"),
    (_with(t="abc"), "field 't' must be bytes"),
    (_with(vel=None), "field 'vel' must be bytes"),
    (_with(m=3), "field 't' has 24 bytes, expected shape \\(4,\\)"),
])
def test_from_dict_rejects_malformed_messages(msg, match: str) -> None:
    with pytest.raises(PlanError, match=match):
        Plan.from_dict(msg)


def test_from_dict_accepts_the_current_version_and_bytearray() -> None:
    d = good_dict()
    assert d["v"] == WIRE_VERSION
    d["q"] = bytearray(d["q"])
    assert Plan.from_dict(d).m == 2


# -------------------------------------------------------------------------- validate


def base_plan() -> Plan:
    return Plan.from_controls(0.0, [0.0, 0.0], [1.0, 0.0], [1.0, 1.0],
                              [[0.5, 0.0], [-0.5, 0.0]])


LIMITS = {"n": 2, "v_max": [2.0, 2.0], "a_max": [1.0, 1.0]}


def mutated(**arrays) -> Plan:
    p = base_plan()
    parts = {"t": p.t.copy(), "q": p.q.copy(), "v": p.v.copy(), "a": p.a.copy()}
    for k, f in arrays.items():
        parts[k] = f(parts[k])
    return Plan(**parts)


def _set(index, value):
    def f(x):
        x = np.array(x, float)
        x[index] = value
        return x
    return f


def test_validate_accepts_a_good_plan() -> None:
    validate(base_plan(), **LIMITS, q_min=[-1, -1], q_max=[2.5, 1])  # q0 ends at 2.5
    validate(Plan.rest(0.0, [0.0, 0.0]), **LIMITS)


@pytest.mark.parametrize(("plan", "kw", "match"), [
    (mutated(q=_set((1, 0), math.nan)), {}, "field 'q' holds NaN or inf"),
    (mutated(t=_set(2, math.inf)), {}, "field 't' holds NaN or inf"),
    (mutated(v=_set((0, 1), -math.inf)), {}, "field 'v' holds NaN or inf"),
    (mutated(a=_set((1, 1), math.nan)), {}, "field 'a' holds NaN or inf"),
    (mutated(t=_set(1, 2.5)), {}, "not strictly increasing at segment 1"),
    (mutated(t=_set(1, 0.0)), {}, "not strictly increasing at segment 0"),
    (mutated(q=_set((1, 0), 1.3)), {}, "not C1 at t=1 "),
    (mutated(v=_set((1, 1), 0.01)), {}, "not C1 at t=1 "),
    (base_plan(), {"v_max": [1.2, 2.0]}, "exceeds v_max\\[0\\]=1.2 on segment 0"),
    (base_plan(), {"a_max": [0.4, 1.0]}, "exceeds a_max\\[0\\]=0.4 on segment 0"),
    (base_plan(), {"q_min": [-1, -1], "q_max": [1.5, 1]},
     "leaves the configuration bounds in dimension 0"),
    (base_plan(), {"q_min": [0.1, -1], "q_max": [5, 1]}, "dimension 0"),
    (base_plan(), {"n": 3}, "dimension 2, expected n=3"),
])
def test_validate_rejects(plan: Plan, kw: dict, match: str) -> None:
    with pytest.raises(PlanError, match=match):
        validate(plan, **{**LIMITS, **kw})


def test_validate_checks_turning_points_against_the_bounds() -> None:
    # q rises from 0 to 2 (at t = 2) and comes back to 0: both ends are inside [-1, 1.5]
    p = Plan.from_controls(0.0, [0.0], [2.0], [4.0], [[-1.0]])
    assert p.end_state()[0][0] == pytest.approx(0.0)
    with pytest.raises(PlanError, match=r"range \[0, 2\] vs \[-1, 1.5\]"):
        validate(p, n=1, v_max=3.0, a_max=1.0, q_min=[-1.0], q_max=[1.5])
    validate(p, n=1, v_max=3.0, a_max=1.0, q_min=[-1.0], q_max=[2.0])


def test_validate_tolerates_rounding_but_not_more() -> None:
    p = base_plan()
    validate(p, **LIMITS, tol=1e-6)
    validate(mutated(q=_set((1, 0), p.q[1, 0] + 1e-8)), **LIMITS)
    validate(base_plan(), n=2, v_max=[1.5 * (1 + 1e-7), 2.0], a_max=[0.5, 1.0])
    with pytest.raises(PlanError):
        validate(mutated(q=_set((1, 0), p.q[1, 0] + 1e-4)), **LIMITS)


def test_validate_rejects_a_single_segment_running_backwards_in_time() -> None:
    p = Plan(t=np.array([5.0, 3.0]), q=np.zeros((1, 2)), v=np.ones((1, 2)), a=np.zeros((1, 2)))
    with pytest.raises(PlanError, match="not strictly increasing at segment 0"):
        validate(p, **LIMITS)


def test_shift_and_join_drop_segments_rounding_left_without_duration() -> None:
    """A DIMT phase of 1e-16 s vanishes when the plan is shifted by 10 s: the shifted plan,
    and a join with it, must still pass the receivers' check (strictly increasing times)."""
    q0, v0 = np.zeros(2), np.zeros(2)
    p = Plan.from_controls(0.3, q0, v0, [1.0, 1e-16, 1.0], [[1.0, 0.5], [0.0, 0.0],
                                                           [-1.0, -0.5]])
    assert p.m == 3
    s = p.shifted(10.0)
    assert np.all(np.diff(s.t) > 0) and s.m == 2
    validate(s, n=2, v_max=[2.0, 2.0], a_max=[1.0, 1.0])
    q, v, _ = s.state(np.array([10.3, 11.3, 12.3]))
    q_ref, v_ref, _ = p.state(np.array([0.3, 1.3, 2.3]))
    np.testing.assert_allclose(q, q_ref, atol=1e-12)
    np.testing.assert_allclose(v, v_ref, atol=1e-12)
    rest = Plan.rest(0.0, q0).held(10.3 + 1e-12)  # (no rest segment of 1e-12 s)
    joined = rest.then(s)
    validate(joined, n=2, v_max=[2.0, 2.0], a_max=[1.0, 1.0])
    assert joined.tf == pytest.approx(s.tf)
