"""Tests for ``core.planner.dimt`` and ``core.planner.dimt_1d`` (exact double-integrator minimum
time) against ruckig.

Ruckig 0.19 accepts ``max_jerk = inf`` (its second-order, acceleration-limited mode), so
times are compared at 1e-9 relative (+1e-12 absolute), no loosening needed.  Known
differences, each checked in its own way instead:

* Near ties (``d`` within rounding of ``(v0 + v1)|v1 − v0|/(2a)``, not exactly on it):
  with same-sign velocities ``Tmin`` jumps there from the ramp time to the interval's
  upper end, and ruckig picks either branch (or raises); ``dimt`` snaps the far side to
  the ramp.  With a velocity at rest the time is ``√(rounding)``-sensitive: ~1e-6 only.
  Exactly representable ties must agree at 1e-9.
* Dimensions already at their goal: ``dimt`` gives exactly 0; ruckig can give ~1e-9 (tiny
  velocities) and, when every dimension is already at its (moving) goal, a positive
  sync time instead of 0.
* Ruckig raises on a few exact edge inputs; the profile is then checked on its own.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from core.planner.dimt import integrate, profile, sync_time, truncate
from core.planner.dimt_1d import fixed_time_1d, infeasible_interval, min_time
from core.planner.nearest import nearest

RTOL = 1e-9
ATOL = 1e-12
LAND_TOL = 1e-9
LIMIT_RTOL = 1e-9

FAST = settings(derandomize=True, deadline=None, max_examples=150)


# --------------------------------------------------------------------------- helpers


def ruckig_solve(p0, v0, p1, v1, vmax, amax) -> tuple[float, np.ndarray]:
    """Ruckig with unbounded jerk: (synchronized duration, per-dimension min durations)."""
    n = len(p0)
    inp = InputParameter(n)
    inp.current_position = np.asarray(p0, float).tolist()
    inp.current_velocity = np.asarray(v0, float).tolist()
    inp.current_acceleration = [0.0] * n
    inp.target_position = np.asarray(p1, float).tolist()
    inp.target_velocity = np.asarray(v1, float).tolist()
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = np.asarray(vmax, float).tolist()
    inp.max_acceleration = np.asarray(amax, float).tolist()
    inp.max_jerk = [float("inf")] * n
    otg = Ruckig(n)
    traj = Trajectory(n)
    res = otg.calculate(inp, traj)
    assert res == Result.Working, res
    return traj.duration, np.asarray(traj.independent_min_durations)


def close(a, b) -> bool:
    return bool(np.all(np.abs(np.asarray(a) - np.asarray(b)) <= RTOL * np.abs(b) + ATOL))


def check_profile(p0, v0, p1, v1, vmax, amax, durations, acc, total) -> None:
    """Lands on the target, respects |a| <= a_max and |v| <= V, sums to ``total``."""
    n = len(p0)
    assert durations.ndim == 1 and acc.shape == (durations.size, n)
    assert np.all(durations > 0.0)
    assert math.isclose(float(durations.sum()), total, rel_tol=1e-12, abs_tol=1e-12)
    q, v = integrate(p0, v0, durations, acc)
    scale = 1.0 + np.abs(p1) + total * vmax
    assert np.all(np.abs(q - p1) <= LAND_TOL * scale), (q, p1)
    assert np.all(np.abs(v - v1) <= LAND_TOL * (1.0 + vmax)), (v, v1)
    assert np.all(np.abs(acc) <= amax * (1.0 + LIMIT_RTOL) + 1e-12)
    # velocity is piecewise linear: checking the piece ends suffices
    vel = v0 + np.cumsum(durations[:, None] * acc, axis=0)
    assert np.all(np.abs(vel) <= vmax * (1.0 + LIMIT_RTOL) + 1e-12)


def feasible_above(t, lo, hi) -> float:
    """Smallest time >= t outside every open interval (lo_i, hi_i)."""
    for _ in range(lo.size + 1):
        inside = (lo < t) & (t < hi)
        if not inside.any():
            return t
        t = float(hi[inside].max())
    return t


# ------------------------------------------------------------------------ strategies

# Magnitudes below 1e-9 are flushed to 0: with velocities like 1e-308 ruckig reports a
# positive minimum time for an identical state (and then jumps over another dimension's
# interval), which is a ruckig artefact, not a property of the problem.
unit = st.floats(-1.0, 1.0, allow_nan=False).map(lambda u: 0.0 if abs(u) < 1e-9 else u)
coords = st.floats(-5.0, 5.0, allow_nan=False).map(lambda x: 0.0 if abs(x) < 1e-9 else x)


@st.composite
def random_problem(draw, n=None):
    n = draw(st.integers(1, 5)) if n is None else n
    vmax = np.array(draw(st.lists(st.floats(0.2, 3.0), min_size=n, max_size=n)))
    amax = np.array(draw(st.lists(st.floats(0.2, 5.0), min_size=n, max_size=n)))
    v0 = vmax * np.array(draw(st.lists(unit, min_size=n, max_size=n)))
    v1 = vmax * np.array(draw(st.lists(unit, min_size=n, max_size=n)))
    p0 = np.array(draw(st.lists(coords, min_size=n, max_size=n)))
    p1 = np.array(draw(st.lists(coords, min_size=n, max_size=n)))
    return p0, v0, p1, v1, vmax, amax


@st.composite
def interval_problem(draw, n=None):
    """Same-sign velocities and |d| <= (v0² + v1²)/(2a) in most dimensions."""
    p0, v0, p1, v1, vmax, amax = draw(random_problem(n))
    n = p0.size
    sgn = np.array(draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=n, max_size=n)))
    v0 = np.abs(v0) * sgn
    v1 = np.abs(v1) * sgn
    frac = np.array(draw(st.lists(st.floats(0.0, 1.1), min_size=n, max_size=n)))
    p1 = p0 + sgn * frac * (v0**2 + v1**2) / (2.0 * amax)
    return p0, v0, p1, v1, vmax, amax


@st.composite
def open_interval_problem(draw):
    """One dimension whose infeasible interval exists and has positive width."""
    vmax = draw(st.floats(0.2, 3.0))
    amax = draw(st.floats(0.2, 5.0))
    sgn = draw(st.sampled_from([-1.0, 1.0]))
    v0 = sgn * vmax * draw(st.floats(0.05, 1.0))
    v1 = sgn * vmax * draw(st.floats(0.05, 1.0))
    # σ = sign(v) needs frac > |v1² − v0²|/(v0² + v1²); the interval needs frac <= 1
    f_min = abs(v1**2 - v0**2) / (v0**2 + v1**2)
    frac = f_min + draw(st.floats(0.05, 0.95)) * (1.0 - f_min)
    p0 = draw(coords)
    p1 = p0 + sgn * frac * (v0**2 + v1**2) / (2.0 * amax)
    return tuple(np.array([x]) for x in (p0, v0, p1, v1, vmax, amax))


@st.composite
def dyadic_tie_problem(draw, n=None):
    """Exact ties in binary floating point: d == (v0 + v1)|v1 − v0|/(2a) exactly."""
    n = draw(st.integers(1, 4)) if n is None else n
    amax = np.array(draw(st.lists(st.sampled_from([0.5, 1.0, 2.0, 4.0]), min_size=n, max_size=n)))
    vmax = np.full(n, 4.0)
    ints = st.lists(st.integers(-32, 32), min_size=n, max_size=n)
    v0 = np.array(draw(ints)) / 8.0
    v1 = np.array(draw(ints)) / 8.0
    p0 = np.array(draw(st.lists(st.integers(-16, 16), min_size=n, max_size=n))) / 4.0
    tie = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    d_tie = (v0 + v1) * np.abs(v1 - v0) / (2.0 * amax)
    d_free = np.array(draw(st.lists(st.integers(-16, 16), min_size=n, max_size=n))) / 8.0
    p1 = p0 + np.where(tie, d_tie, d_free)
    return p0, v0, p1, v1, vmax, amax


# ------------------------------------------------------------------ against ruckig


def near_tie(problem, exact_zero: bool = True) -> np.ndarray:
    """Dimensions within rounding of the tie d = (v0+v1)|v1−v0|/(2a).

    A tie that is exact in floating point may still be off in real arithmetic (ruckig's
    own rounding then shows through a ``√``), so it counts unless ``exact_zero=False``
    (inputs known to be exact, e.g. dyadic).
    """
    p0, v0, p1, v1, vmax, amax = problem
    d = p1 - p0
    h = 0.5 * (v0 + v1) * np.abs(v1 - v0) / amax
    extra = np.abs(d - h)
    thr = 1e-12 * (np.abs(d) + np.abs(h)) + 1e-15 * (
        np.abs(p0) + np.abs(p1) + (v0**2 + v1**2) / amax
    )
    return (extra <= thr) & ((extra > 0.0) | exact_zero)


def check_near_tie_dim(problem, i, ti, ti_rk) -> None:
    """Near a tie ``Tmin`` is ill-conditioned; check what must hold whatever the rounding.

    Same-sign velocities: ``Tmin`` jumps there from the ramp time to (at least) the
    interval's upper end.  dimt gives the ramp (exact tie, snapped far side) or the near
    branch; ruckig either branch.  Otherwise ``Tmin`` is continuous but, where the ramp
    starts or ends at rest, behaves like ``√(rounding)``: agreement only to ~1e-6.
    """
    p0, v0, p1, v1, vmax, amax = problem
    if ti_rk is not None and close(ti[i], ti_rk[i]):
        return
    ramp = abs(v1[i] - v0[i]) / amax[i]
    if v0[i] * v1[i] > 0.0:
        _, hi = infeasible_interval(*problem)
        assert ti[i] >= ramp * (1.0 - 1e-12)
        assert ti[i] <= ramp * (1.0 + 1e-6) + 1e-7
        if ti_rk is not None:
            assert ti_rk[i] >= ramp * (1.0 - 1e-9)
            near = ti_rk[i] <= ramp * (1.0 + 1e-6) + 1e-7
            far = abs(ti_rk[i] - hi[i]) <= 1e-6 * (1.0 + hi[i])
            assert near or far, (ti[i], ti_rk[i], ramp, hi[i])
    elif ti_rk is not None:
        assert math.isclose(ti[i], ti_rk[i], rel_tol=1e-6, abs_tol=1e-7), (ti[i], ti_rk[i])


def assert_matches_ruckig(problem, exact_inputs: bool = False) -> None:
    """Per-dimension and synchronized times equal ruckig's (1e-9 relative)."""
    p0, v0, p1, v1, vmax, amax = problem
    ti = min_time(*problem)
    t = float(sync_time(*problem))
    if t > 0.0:
        check_profile(*problem, *profile(*problem), t)
    try:
        t_rk, ti_rk = ruckig_solve(*problem)
    except RuckigError:
        # Ruckig rejects a few exact edge inputs (e.g. v0 = v1 = -3, d = -1.75, a = 4,
        # V = 4, whose bang-bang peak is exactly -V); the profile check above still holds.
        t_rk, ti_rk = None, None
    # Dimensions already at their goal take exactly 0; ruckig sometimes reports ~1e-9 there
    # (small velocities), so they are checked exactly instead of against ruckig.
    same = (p0 == p1) & (v0 == v1)
    assert np.all(ti[same] == 0.0)
    fuzzy = near_tie(problem, exact_zero=not exact_inputs) & ~same
    for i in np.flatnonzero(fuzzy):
        check_near_tie_dim(problem, i, ti, ti_rk)
    if ti_rk is None:
        return
    regular = ~same & ~fuzzy
    assert close(ti[regular], ti_rk[regular]), (ti, ti_rk)
    if np.all(same):
        # Already at the goal: the empty trajectory (T = 0) is exact.  Ruckig, with two or
        # more moving dimensions, returns the largest interval end instead (artefact).
        assert t == 0.0
    elif not fuzzy.any():  # (a near-tie dimension may legitimately move the sync time)
        assert close(t, t_rk), (t, t_rk)


@FAST
@given(random_problem())
def test_random_matches_ruckig(problem):
    assert_matches_ruckig(problem)


@settings(derandomize=True, deadline=None, max_examples=300)
@given(interval_problem())
def test_infeasible_interval_cases_match_ruckig(problem):
    assert_matches_ruckig(problem)


@FAST
@given(dyadic_tie_problem())
def test_exact_ties_match_ruckig(problem):
    assert_matches_ruckig(problem, exact_inputs=True)


@FAST
@given(open_interval_problem(), st.floats(0.01, 0.99))
def test_slack_dimension_is_pushed_past_interval(problem, where):
    """A second dimension whose Tmin falls inside the first one's interval."""
    p0, v0, p1, v1, vmax, amax = problem
    lo, hi = infeasible_interval(*problem)
    assert np.isfinite(lo[0]) and hi[0] > lo[0] >= min_time(*problem)[0]
    target = lo[0] + where * (hi[0] - lo[0])
    # dimension 2 from rest to rest over distance a·T²/4 takes exactly `target`
    a2 = 1.0
    prob2 = (
        np.array([p0[0], 0.0]),
        np.array([v0[0], 0.0]),
        np.array([p1[0], a2 * target**2 / 4.0]),
        np.array([v1[0], 0.0]),
        np.array([vmax[0], 100.0]),
        np.array([amax[0], a2]),
    )
    assert_matches_ruckig(prob2)


@settings(derandomize=True, deadline=None, max_examples=300)
@given(random_problem(), st.data())
def test_float_near_ties(problem, data):
    """Ties built in floating point (see :func:`check_near_tie_dim`)."""
    p0, v0, p1, v1, vmax, amax = problem
    if data.draw(st.booleans()):
        v1 = np.abs(v1) * np.sign(v0)
    p1 = p0 + (v0 + v1) * np.abs(v1 - v0) / (2.0 * amax)
    prob = (p0, v0, p1, v1, vmax, amax)
    try:
        _, ti_rk = ruckig_solve(*prob)
    except RuckigError:
        ti_rk = None  # ruckig itself fails on some rounded ties
    ti = min_time(*prob)
    for i in range(p0.size):
        check_near_tie_dim(prob, i, ti, ti_rk)
    t = float(sync_time(*prob))
    if t > 0.0:
        check_profile(*prob, *profile(*prob), t)


# -------------------------------------------------------------------------- profiles


@FAST
@given(st.one_of(random_problem(), interval_problem(), dyadic_tie_problem()))
def test_profile_lands_at_sync_time(problem):
    t = float(sync_time(*problem))
    durations, acc = profile(*problem)
    if t == 0.0:
        assert durations.shape == (0,) and acc.shape == (0, problem[0].size)
        return
    check_profile(*problem, durations, acc, t)


@FAST
@given(st.one_of(random_problem(), interval_problem()), st.floats(0.0, 3.0))
def test_profile_lands_for_longer_time(problem, stretch):
    lo, hi = infeasible_interval(*problem)
    t = feasible_above(float(sync_time(*problem)) * (1.0 + stretch) + 1e-3 * stretch, lo, hi)
    durations, acc = profile(*problem, T=t)
    check_profile(*problem, durations, acc, t)


@FAST
@given(interval_problem())
def test_profile_at_interval_ends(problem):
    """Both ends of an infeasible interval (when above the sync time) are attainable."""
    t_sync = float(sync_time(*problem))
    lo, hi = infeasible_interval(*problem)
    for t in np.concatenate([lo, hi]):
        if not np.isfinite(t) or t < t_sync:
            continue
        if t != feasible_above(t, lo, hi):
            continue
        durations, acc = profile(*problem, T=float(t))
        check_profile(*problem, durations, acc, float(t))


@FAST
@given(open_interval_problem(), st.floats(0.05, 0.95))
def test_inside_interval_needs_more_acceleration(problem, where):
    """The open interval really is infeasible: the least-acceleration profile exceeds a."""
    lo, hi = infeasible_interval(*problem)
    t = lo[0] + where * (hi[0] - lo[0])
    _, acc = fixed_time_1d(*problem, t, clip=False)
    assert np.abs(acc).max() > problem[5][0] * (1.0 + 1e-9)
    # ... while both ends are attainable within the limits
    for end in (lo[0], hi[0]):
        durations, acc = profile(*problem, T=float(end))
        check_profile(*problem, durations, acc, float(end))


def test_dyadic_examples():
    # tie, same sign: ramp 1 s, interval (1, 5)
    for v0, v1, d in [(1.0, 2.0, 1.5), (-1.0, -2.0, -1.5), (2.0, 1.0, 1.5), (-2.0, -1.0, -1.5)]:
        args = ([0.0], [v0], [d], [v1], [3.0], [1.0])
        assert min_time(*args)[0] == 1.0
        lo, hi = infeasible_interval(*args)
        assert (lo[0], hi[0]) == (1.0, 5.0)
    # identical states, nonzero velocity: T = 0, interval (0, 4|v|/a)
    args = ([0.3], [0.5], [0.3], [0.5], [1.0], [1.0])
    assert min_time(*args)[0] == 0.0
    assert tuple(np.concatenate(infeasible_interval(*args))) == (0.0, 2.0)
    # ... which pushes a second dimension needing 1 s up to 2 s
    args2 = ([0.3, 0.0], [0.5, 0.0], [0.3, 0.25], [0.5, 0.0], [1.0, 1.0], [1.0, 1.0])
    assert float(sync_time(*args2)) == 2.0
    check_profile(*map(np.array, args2), *profile(*args2), 2.0)
    # starting at the velocity limit: pure coast
    assert min_time([0.0], [1.0], [5.0], [1.0], [1.0], [1.0])[0] == 5.0
    # opposite-sign tie and zero velocities: no interval
    assert min_time([0.0], [-1.0], [0.0], [1.0], [3.0], [1.0])[0] == 2.0
    assert np.isnan(infeasible_interval([0.0], [0.0], [0.5], [1.0], [3.0], [1.0])[0][0])


def test_zero_time_profile_shapes():
    q = np.array([0.1, -0.2, 0.3])
    v = np.array([0.0, 0.4, -0.5])
    durations, acc = profile(q, v, q, v, np.ones(3), np.ones(3))
    assert durations.shape == (0,) and acc.shape == (0, 3)


# --------------------------------------------------------------------- vectorization


@settings(derandomize=True, deadline=None, max_examples=30)
@given(st.integers(1, 5), st.integers(1, 40), st.integers(0, 2**31 - 1))
def test_vectorized_equals_scalar(n, m, seed):
    rng = np.random.default_rng(seed)
    vmax = rng.uniform(0.2, 3.0, n)
    amax = rng.uniform(0.2, 5.0, n)
    q = rng.uniform(-3.0, 3.0, (m, n))
    v = vmax * rng.uniform(-1.0, 1.0, (m, n))
    # mix in interval-prone pairs: same-sign velocities, small displacement
    v[: m // 2] = np.abs(v[: m // 2]) * np.sign(v[0])
    q[: m // 2] = q[0] + rng.uniform(-0.3, 0.3, (m // 2, n))
    q0, v0 = q[0], v[0]
    batch = sync_time(q0, v0, q, v, vmax, amax)
    assert batch.shape == (m,)
    scalar = np.array([float(sync_time(q0, v0, q[k], v[k], vmax, amax)) for k in range(m)])
    np.testing.assert_allclose(batch, scalar, rtol=1e-15, atol=0.0)
    # reversed roles, per-node limits, extra leading axes
    rev = sync_time(q, v, q0, v0, np.broadcast_to(vmax, (m, n)), amax)
    scalar_rev = np.array([float(sync_time(q[k], v[k], q0, v0, vmax, amax)) for k in range(m)])
    np.testing.assert_allclose(rev, scalar_rev, rtol=1e-15, atol=0.0)
    many = sync_time(q[None, :, :], v[None], q[:, None, :], v[:, None], vmax, amax)
    assert many.shape == (m, m)
    # many[i, j]: from (q[j], v[j]) to (q[i], v[i])
    np.testing.assert_allclose(many[:, 0], batch, rtol=1e-15)
    np.testing.assert_allclose(many[0, :], rev, rtol=1e-15)
    assert min_time(q0, v0, q, v, vmax, amax).shape == (m, n)


@settings(derandomize=True, deadline=None, max_examples=30)
@given(st.integers(1, 5), st.integers(1, 60), st.integers(0, 2**31 - 1))
def test_nearest_equals_brute_force(n, m, seed):
    """``nearest`` (pruned search) == argmin of ``sync_time`` over the nodes within radius,
    ties to the first, ``-1``/``inf`` when none qualifies."""
    rng = np.random.default_rng(seed)
    vmax = rng.uniform(0.2, 3.0, n)
    amax = rng.uniform(0.2, 5.0, n)
    q = np.round(rng.uniform(-3.0, 3.0, (m, n)), 1)  # coarse: duplicate nodes, exact ties
    v = np.round(vmax * rng.uniform(-1.0, 1.0, (m, n)), 1).clip(-vmax, vmax)
    q[m // 2:] = q[: m - m // 2]
    v[m // 2:] = v[: m - m // 2]
    radius = np.where(rng.random(m) < 0.3, rng.uniform(0.0, 3.0, m), np.inf)
    qs, vs = q[rng.integers(0, m, 7)] + rng.normal(0, 0.5, (7, n)), np.zeros((7, n))
    for start in (0, m // 3):
        idx, t = nearest(q, v, radius, qs, vs, vmax, amax, start)
        for b in range(len(qs)):
            times = sync_time(q[start:], v[start:], qs[b], vs[b], vmax, amax)
            times = np.where(times <= radius[start:], times, np.inf)
            if np.isfinite(times.min()):
                assert idx[b] == start + int(np.argmin(times)) and t[b] == times.min()
            else:
                assert idx[b] == -1 and t[b] == np.inf


def test_vectorized_large_batch():
    rng = np.random.default_rng(7)
    n, m = 4, 20_011
    vmax = np.array([1.0, 1.5, 2.0, 0.8])
    amax = np.array([2.0, 1.0, 3.0, 0.5])
    q = rng.uniform(-2.0, 2.0, (m, n))
    v = vmax * rng.uniform(-1.0, 1.0, (m, n))
    q0, v0 = q[3], v[3]
    batch = sync_time(q0, v0, q, v, vmax, amax)
    idx = rng.choice(m, 200, replace=False)
    for k in idx:
        assert batch[k] == float(sync_time(q0, v0, q[k], v[k], vmax, amax))
    for k in idx[:50]:
        t_rk, _ = ruckig_solve(q0, v0, q[k], v[k], vmax, amax)
        assert close(batch[k], t_rk)


# -------------------------------------------------------------------------- truncate


def test_truncate():
    q0 = np.array([0.0, 1.0])
    v0 = np.array([0.5, -0.2])
    q1 = np.array([2.0, -1.0])
    v1 = np.array([0.0, 0.3])
    vmax = np.array([1.0, 1.0])
    amax = np.array([1.0, 2.0])
    durations, acc = profile(q0, v0, q1, v1, vmax, amax)
    total = float(durations.sum())
    for frac in (0.0, 0.1, 0.5, 0.999, 1.0, 1.5):
        t = frac * total
        d2, a2 = truncate(durations, acc, t)
        assert d2.ndim == 1 and a2.shape == (d2.size, 2)
        assert np.all(d2 > 0.0)
        assert math.isclose(float(d2.sum()), min(t, total), abs_tol=1e-12)
        # the truncated profile is a prefix: integrating it and the rest gives the target
        q, v = integrate(q0, v0, d2, a2)
        cut = np.cumsum(durations)
        k = int(np.searchsorted(cut, t, side="right"))
        if k < durations.size:
            rest_d = np.concatenate([[cut[k] - t], durations[k + 1 :]])
            rest_a = acc[k:]
            keep = rest_d > 0
            qf, vf = integrate(q, v, rest_d[keep], rest_a[keep])
        else:
            qf, vf = q, v
        np.testing.assert_allclose(qf, q1, atol=1e-9)
        np.testing.assert_allclose(vf, v1, atol=1e-9)
    d0, a0 = truncate(durations, acc, 0.0)
    assert d0.shape == (0,) and a0.shape == (0, 2)


def test_longer_time_rest_to_rest():
    args = ([0.0], [0.0], [1.0], [0.0], [1.0], [1.0])
    assert float(sync_time(*args)) == 2.0
    for t in (2.0, 2.5, 10.0):
        check_profile(*map(np.array, args), *profile(*args, T=t), t)


def test_profile_rejects_infeasible_durations():
    # dimension 0 (identical state, v = 0.5) blocks (0, 2); dimension 1 alone needs 1 s
    args = ([0.0, 0.0], [0.5, 0.0], [0.0, 0.25], [0.5, 0.0], [1.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError):
        profile(*args, T=0.5)
    # a single dimension: T inside its own interval (1, 5)
    one = ([0.0], [1.0], [1.5], [2.0], [3.0], [1.0])
    with pytest.raises(ValueError):
        profile(*one, T=3.0)
    for t in (1.0, 5.0, 6.0):
        check_profile(*map(np.array, one), *profile(*one, T=t), t)


@settings(derandomize=True, deadline=None, max_examples=300)
@given(st.one_of(random_problem(), interval_problem()), st.data())
def test_trivial_lower_bounds(problem, data):
    """Tmin >= |v1 − v0|/a (velocity change) and >= |d|/V (distance), also at near ties."""
    p0, v0, p1, v1, vmax, amax = problem
    if data.draw(st.booleans()):
        p1 = p0 + (v0 + v1) * np.abs(v1 - v0) / (2.0 * amax)
    ti = min_time(p0, v0, p1, v1, vmax, amax)
    assert np.all(ti >= np.abs(v1 - v0) / amax * (1.0 - 1e-15))
    assert np.all(ti >= np.abs(p1 - p0) / vmax * (1.0 - 1e-12) - 1e-15)


def test_regressions():
    # rounded tie, v0 tiny and of the other sign: |vp| fell below σv0 by rounding
    v0, v1, vmax, amax = 1.625e-09, -0.203125, 1.625, 3.18359375
    p1 = (v0 + v1) * abs(v1 - v0) / (2.0 * amax)
    args = ([0.0], [v0], [p1], [v1], [vmax], [amax])
    t = float(sync_time(*args))
    assert t >= abs(v1 - v0) / amax * (1.0 - 1e-15)
    check_profile(*map(np.array, args), *profile(*args), t)
    # bang-bang peak exactly at -V (ruckig raises here)
    args = ([0.0], [-3.0], [-1.75], [-3.0], [4.0], [4.0])
    assert min_time(*args)[0] == 0.5
    check_profile(*map(np.array, args), *profile(*args), 0.5)
    # every dimension already at its (moving) goal: nothing to do
    args = ([0.0, 0.0], [-2.8, -1.0], [0.0, 0.0], [-2.8, -1.0], [2.8, 1.0], [0.75, 1.0])
    assert float(sync_time(*args)) == 0.0
    # one ulp short of a rest-to-motion tie: exact answer 1 + 2√(ulp/2)
    t = min_time([0.0], [0.0], [-0.49999999999999994], [-1.0], [1.0], [1.0])[0]
    assert math.isclose(t, 1.0 + 2.0 * math.sqrt(2.0**-54), rel_tol=1e-9)
