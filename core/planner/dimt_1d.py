"""Exact Double-Integrator Minimum Time (DIMT) of one dimension, after Kunz & Stilman (IROS 2014).

One dimension is a double integrator ``q̈ = u`` with ``|u| <= a`` and ``|q̇| <= V``.  With
``d = p1 − p0`` and ``|v0|, |v1| <= V``:

* First acceleration sign ``σ = sign(d − (v0 + v1)|v1 − v0| / (2a))``.  At the tie
  (the bracket is 0) the profile is a single ramp, ``T = |v1 − v0| / a``; identical states
  (``d = 0``, ``v0 = v1``) give ``T = 0`` whatever the velocity.
* Bang-bang peak ``vp = σ √(σ a d + (v0² + v1²)/2)``, ``T = (2 vp − v0 − v1) / (σ a)``.
* If ``|vp| > V``: bang-coast-bang at ``σV`` with ramps ``(σV − v0)/(σa)``,
  ``(σV − v1)/(σa)`` and a coast covering the remaining distance.
* Infeasible interval: only when ``v0, v1`` share a (nonzero) sign, ``σ`` equals it and
  ``|d| <= (v0² + v1²)/(2a)``.  With ``vm = √((v0² + v1²)/2 − a|d|)`` the durations in the
  open interval ``((|v0| + |v1| − 2 vm)/a, (|v0| + |v1| + 2 vm)/a)`` cannot be met exactly.

For a duration ``T`` (``T >= Tmin``, outside the infeasible interval) the dimension follows
the minimum-acceleration bang-bang profile of that duration, or, if its peak would exceed
``V``, the bang-coast-bang profile that coasts at ``±V`` with the acceleration magnitude
chosen to meet ``T`` exactly: three pieces (accelerate, coast, decelerate).

Tie handling: where ``Tmin`` is discontinuous (same-sign velocities at the tie) a
rounded tie counts as the tie (see :data:`TIE_RTOL`); everything else is computed exactly.

The n-dimensional synchronization of these profiles is :mod:`core.planner.dimt`. The public
functions take numpy arrays and broadcast; the per-element work is compiled
(:mod:`core.model.jit`: numba, IEEE arithmetic), since the planner calls them on a few elements
at a time millions of times.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.model.jit import R1, R2, helper, njit

__all__ = [
    "analyze",
    "evaluate_1d",
    "fixed_time_1d",
    "infeasible_interval",
    "min_time",
    "profile_state_1d",
    "tmin",
]

FloatArray = NDArray[np.float64]


#: Tie tolerance.  With same-sign velocities ``Tmin`` is discontinuous at the tie
#: ``d = (v0+v1)|v1−v0|/(2a)``: just on one side (``σ = sign v``) it tends to the single
#: ramp, just on the other (``σ = −sign v``) it is at least the upper end of the infeasible
#: interval.  On that far side, ``|d − (v0+v1)|v1−v0|/(2a)|`` up to
#: ``TIE_RTOL·(|d| + |ramp distance|) + ε(|p0| + |p1| + (v0² + v1²)/a)`` (rounding of the
#: inputs, positions and velocities) counts as the tie, so a rounded tie never jumps to the
#: far branch.  Everywhere else ``Tmin`` is continuous and computed exactly, no snapping.
TIE_RTOL = 1e-13
_EPS = float(np.finfo(np.float64).eps)


def as_float(x: ArrayLike) -> FloatArray:
    """``x`` as a float64 array (no copy when it already is one)."""
    return np.asarray(x, dtype=np.float64)


_TINY = 1e-300
_F2 = numba.float64[:, :]
_F1 = numba.float64[:]


@helper
def tmin(p0: float, v0: float, p1: float, v1: float, vmax: float, amax: float):
    """``Tmin`` of one dimension and its infeasible interval ``(lo, hi)``, valid if ``has``.

    The bang-bang and bang-coast-bang times share one formula: with ``s = |vp|`` and
    ``w = min(s, V)``, ``Tmin = (w + s²/w − σ(v0 + v1)) / a`` (``w = s`` gives
    ``(2s − σ(v0 + v1))/a``; ``w = V`` gives the two ramps plus the coast).
    """
    inv_a = 1.0 / amax
    d = p1 - p0
    ramp = abs(v1 - v0) * inv_a  # |v1 − v0| / a
    vsum = v0 + v1
    h = vsum * ramp * 0.5  # (v0 + v1)|v1 − v0| / (2a)
    extra = d - h
    sq = (v0 * v0 + v1 * v1) * 0.5  # (v0² + v1²)/2
    # rounding of the inputs: ε(|p0| + |p1| + (v0² + v1²)/a)
    tol = (abs(d) + abs(h)) * TIE_RTOL + (sq * inv_a * 2.0 + abs(p0) + abs(p1)) * _EPS
    same = v0 * v1 > 0.0
    sigma = math.copysign(1.0, extra)
    sv0 = sigma * v0
    # snap only on the far (discontinuous) side; the near side is continuous down to the tie
    tie = (abs(extra) <= tol and same and sv0 < 0.0) or extra == 0.0
    # vp² = σ a d + (v0² + v1²)/2.  |vp| >= σv0, σv1 holds exactly (both ramps take t >= 0);
    # enforce it under rounding (r is left untouched, and exact, when it already holds).
    r = sigma * d * amax + sq
    floor = max(max(sv0, sigma * v1), 0.0)
    r = max(r, floor * floor)
    s = math.sqrt(r)
    w = max(min(s, vmax), _TINY)
    t = (r / w + w - sigma * vsum) * inv_a
    t = max(t, ramp)  # |v1 − v0|/a is a lower bound (cancellation above)
    if tie:
        t = ramp  # the tie is a single ramp
    g = sq - abs(d) * amax  # vm² = (v0² + v1²)/2 − a|d|
    has = (sv0 > 0.0 or tie) and same and g >= 0.0
    vm2 = math.sqrt(max(g, 0.0)) * 2.0
    speed = abs(v0) + abs(v1)
    lo = max((speed - vm2) * inv_a, t)  # mathematically lo >= Tmin: keeps Tmin outside
    hi = max((speed + vm2) * inv_a, lo)
    return t, lo, hi, has


@helper
def _el(x, i):
    """Element ``i`` of a flat argument, or its only element (a broadcast constant)."""
    return x[i] if x.shape[0] > 1 else x[0]


@njit(numba.void(R1, R1, R1, R1, R1, R1, _F1, _F1, _F1, numba.boolean[:]))
def _tmin_all(p0, v0, p1, v1, vmax, amax, t, lo, hi, has):
    """:func:`tmin` elementwise over flat arrays (length k, or 1: the same for all), results
    written into ``t, lo, hi, has``."""
    for i in range(t.shape[0]):
        t[i], lo[i], hi[i], has[i] = tmin(_el(p0, i), _el(v0, i), _el(p1, i), _el(v1, i),
                                           _el(vmax, i), _el(amax, i))


def _flat(args: list[FloatArray]) -> tuple[tuple[int, ...], list[FloatArray]]:
    """The broadcast shape of ``args`` and each of them flat: of its full size, or of one
    element (a constant, broadcast by the kernels)."""
    shape = np.broadcast_shapes(*(x.shape for x in args))
    return shape, [x.reshape(-1) if x.size == 1 or x.shape == shape
                   else np.broadcast_to(x, shape).reshape(-1) for x in args]


def analyze(args: list[FloatArray]):
    """``(shape, Tmin, lo, hi, has)`` elementwise for broadcasting inputs (float arrays)."""
    shape, flat = _flat(args)
    k = math.prod(shape)
    t, lo, hi, has = np.empty(k), np.empty(k), np.empty(k), np.empty(k, bool)
    _tmin_all(*flat, t, lo, hi, has)
    return shape, t.reshape(shape), lo.reshape(shape), hi.reshape(shape), has.reshape(shape)


def min_time(
    p0: ArrayLike, v0: ArrayLike, p1: ArrayLike, v1: ArrayLike, v_max: ArrayLike, a_max: ArrayLike
) -> FloatArray:
    """Per-dimension minimum time ``Tmin`` from ``(p0, v0)`` to ``(p1, v1)``.

    With ``d = p1 − p0``, ``σ = sign(d − (v0+v1)|v1−v0|/(2a))`` and
    ``vp = σ√(σ a d + (v0² + v1²)/2)``: ``Tmin = (2vp − v0 − v1)/(σa)`` if ``|vp| <= V``,
    else the bang-coast-bang time at ``σV``; ``|v1 − v0|/a`` at the tie.

    All arguments broadcast (e.g. ``(..., n)`` states against ``(n,)`` limits); the result
    has the broadcast shape.  Requires ``|v0|, |v1| <= V`` and ``a > 0``.
    """
    _, t, _, _, _ = analyze([as_float(x) for x in (p0, v0, p1, v1, v_max, a_max)])
    return t


def infeasible_interval(
    p0: ArrayLike, v0: ArrayLike, p1: ArrayLike, v1: ArrayLike, v_max: ArrayLike, a_max: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Lower and upper ends of the open infeasible interval per dimension (NaN if none).

    It exists only when ``v0 v1 > 0``, ``σ = sign(v0)`` (or at the tie) and
    ``|d| <= (v0² + v1²)/(2a)``; with ``vm = √((v0² + v1²)/2 − a|d|)`` it is
    ``((|v0| + |v1| − 2vm)/a, (|v0| + |v1| + 2vm)/a)``.  When ``vm = 0`` both ends coincide
    (an empty open interval).  Broadcasts like :func:`min_time`.
    """
    _, _, lo, hi, has = analyze([as_float(x) for x in (p0, v0, p1, v1, v_max, a_max)])
    return np.where(has, lo, np.nan), np.where(has, hi, np.nan)


@helper
def _fixed(p0, v0, p1, v1, vm, am, T, clip, dur, acc, k):
    """:func:`fixed_time_1d` of one dimension, written into ``dur[k], acc[k]`` (3 pieces)."""
    if not T > 0.0:
        for j in range(3):
            dur[k, j] = 0.0
            acc[k, j] = 0.0
        return
    tt = T
    d = p1 - p0
    dv = v1 - v0
    b = 2.0 * d - (v0 + v1) * tt
    disc = math.hypot(b, tt * dv)  # √(b² + T²(v1 − v0)²) without under/overflow
    if b > 0.0:
        sgn = 1.0
    elif b < 0.0:
        sgn = -1.0
    else:
        sgn = 1.0 if dv > 0.0 else (-1.0 if dv < 0.0 else 0.0)
    alpha = (b + sgn * disc) / tt / tt  # (not / T²: no underflow for tiny T)
    if clip:
        alpha = min(max(alpha, -am), am)
    t1 = 0.5 * (tt + dv / alpha) if alpha != 0.0 else tt
    t1 = min(max(t1, 0.0), tt)
    vp = v0 + alpha * t1
    if abs(vp) > vm:
        sv = 1.0 if alpha >= 0.0 else -1.0
        vc = sv * vm
        num = (vc - v0) * (vc - v0) + (vc - v1) * (vc - v1)
        ap = 0.0
        if num > 0.0:
            ap = num / (2.0 * (vm * tt - sv * d))
            if clip and (ap > am or ap < 0.0):
                ap = am
        apd = ap if ap > 0.0 else 1.0
        u1 = abs(vc - v0) / apd if num > 0.0 else 0.0
        u3 = abs(vc - v1) / apd if num > 0.0 else 0.0
        dur[k, 0], dur[k, 1], dur[k, 2] = u1, max(tt - u1 - u3, 0.0), u3
        acc[k, 0], acc[k, 1], acc[k, 2] = sv * ap, 0.0, -sv * ap
    else:
        dur[k, 0], dur[k, 1], dur[k, 2] = t1, 0.0, tt - t1
        acc[k, 0], acc[k, 1], acc[k, 2] = alpha, 0.0, -alpha


@njit(numba.void(R1, R1, R1, R1, R1, R1, R1, numba.boolean, _F2, _F2))
def _fixed_all(p0, v0, p1, v1, vm, am, T, clip, dur, acc):
    for k in range(dur.shape[0]):
        _fixed(_el(p0, k), _el(v0, k), _el(p1, k), _el(v1, k), _el(vm, k), _el(am, k),
               _el(T, k), clip, dur, acc, k)


def fixed_time_1d(
    p0: ArrayLike,
    v0: ArrayLike,
    p1: ArrayLike,
    v1: ArrayLike,
    v_max: ArrayLike,
    a_max: ArrayLike,
    T: ArrayLike,
    clip: bool = True,
) -> tuple[FloatArray, FloatArray]:
    """Minimum-acceleration profile of duration ``T`` per dimension, as three pieces.

    Bang-bang: the signed first acceleration ``α`` solves ``α²T² − 2αb − (v1 − v0)² = 0``
    with ``b = 2d − (v0 + v1)T`` (the root of the sign of ``b``, the one with both switch
    times in ``[0, T]``), ``t1 = (T + (v1 − v0)/α)/2``, peak ``vp = v0 + α t1``.  If
    ``|vp| > V`` it coasts at ``vc = sign(α)V`` instead, with acceleration magnitude
    ``a' = ((vc − v0)² + (vc − v1)²) / (2(VT − sign(α) d))`` and ramps ``|vc − v0|/a'``,
    ``|vc − v1|/a'``.

    Returns ``durations`` and ``acc`` of shape ``(..., 3)``: accelerate, coast (always zero
    acceleration), decelerate; zero-length pieces are possible.  Valid for ``T >= Tmin``
    outside the infeasible interval.  At ``T = Tmin`` (or an interval end) the magnitude is
    ``a`` only up to rounding, and the problem is ill-conditioned for tiny ``T``; with
    ``clip`` (default) it is clipped to ``a`` before the switch times are derived from it,
    so the final velocity stays exact and the position error is ``O(Δa·T²)``.
    ``clip=False`` returns the raw least acceleration (> ``a`` inside an infeasible
    interval).
    """
    shape, flat = _flat([as_float(x) for x in (p0, v0, p1, v1, v_max, a_max, T)])
    k = math.prod(shape)
    dur, acc = np.empty((k, 3)), np.empty((k, 3))
    _fixed_all(*flat, bool(clip), dur, acc)
    return dur.reshape(shape + (3,)), acc.reshape(shape + (3,))


@helper
def profile_state_1d(p0, v0, u1, u2, u3, a1, a3, s):
    """Position and velocity at ``s`` of one dimension's three-piece profile."""
    s1 = min(s, u1)
    s2 = min(max(s - u1, 0.0), u2)
    s3 = max(s - u1 - u2, 0.0)
    s3c = min(s3, u3)
    vb = v0 + a1 * s1
    q = p0 + v0 * s1 + 0.5 * a1 * s1 * s1 + vb * (s2 + s3) + 0.5 * a3 * s3c * (2 * s3 - s3c)
    return q, vb + a3 * s3c


@njit(numba.void(R1, R1, R2, R2, R1, _F1))
def _positions(p0, v0, dur, acc, s, q):
    for i in range(q.shape[0]):
        q[i] = profile_state_1d(p0[i], v0[i], dur[i, 0], dur[i, 1], dur[i, 2], acc[i, 0],
                                acc[i, 2], s[i])[0]


def evaluate_1d(
    p0: ArrayLike, v0: ArrayLike, durations: ArrayLike, acc: ArrayLike, s: ArrayLike
) -> FloatArray:
    """Position at time ``s`` of per-dimension three-piece profiles (:func:`fixed_time_1d`).

    ``durations, acc (..., 3)`` with ``p0, v0, s`` broadcasting against ``(...)``; after the
    last piece the position continues at the final velocity. Vectorized over everything.
    """
    p0, v0, s = as_float(p0), as_float(v0), as_float(s)
    durations, acc = as_float(durations), as_float(acc)
    shape = np.broadcast_shapes(p0.shape, v0.shape, s.shape, durations.shape[:-1],
                                acc.shape[:-1])
    flat = [np.broadcast_to(x, shape).reshape(-1) for x in (p0, v0)]
    pieces = [np.broadcast_to(x, shape + (3,)).reshape(-1, 3) for x in (durations, acc)]
    q = np.empty(math.prod(shape))
    _positions(*flat, *pieces, np.broadcast_to(s, shape).reshape(-1), q)
    return q.reshape(shape)
