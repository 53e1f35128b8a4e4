"""Exact DIMT steering of n dimensions, after Kunz & Stilman (IROS 2014): the synchronized time.

Every dimension is an independent double integrator (:mod:`core.planner.dimt_1d`: its minimum
time ``Tmin``, infeasible interval and fixed-time profile). n dimensions reach their targets
together at ``T = maxᵢ Tminᵢ``, raised past every dimension's infeasible interval that contains
it; each then follows its own profile of duration ``T``, and the switch times of all of them
merged give one piecewise-constant-acceleration trajectory.

The public functions take numpy arrays and broadcast; the per-pair work is compiled
(:mod:`core.model.jit`).  Nothing expensive is validated (only :func:`profile` checks a
caller-given ``T``, for a single state).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike

from core.model.jit import R2, helper, njit
from core.planner.dimt_1d import FloatArray, analyze, as_float, fixed_time_1d, tmin

__all__ = [
    "integrate",
    "merge_pieces",
    "profile",
    "sync_pair",
    "sync_time",
    "truncate",
]

#: Pieces shorter than this (seconds) are merged away in :func:`profile`.
PIECE_TOL = 1e-12
#: Relative slack of the checks on a caller-given duration in :func:`profile`.
T_RTOL = 1e-9

_F1 = numba.float64[:]


@helper
def _row(x, i):
    """Row index ``i`` of a ``(m, n)`` argument, or 0 for a ``(1, n)`` one (broadcast)."""
    return i if x.shape[0] > 1 else 0


@helper
def sync_pair(q0, v0, q1, v1, vmax, amax, lo, hi, has, limit, best) -> float:
    """Synchronized time from ``(q0, v0)`` to ``(q1, v1)`` (rows of n; ``lo, hi, has``:
    scratch of n), or ``inf`` as soon as it is certain to exceed ``limit`` or to reach
    ``best`` (every partial ``max Tminᵢ`` is a lower bound: raising only increases it)."""
    n = lo.shape[0]
    tt = 0.0
    any_has = False
    for j in range(n):
        t, lo[j], hi[j], has[j] = tmin(q0[j], v0[j], q1[j], v1[j], vmax[j], amax[j])
        tt = max(tt, t)
        if tt > limit or tt >= best:
            return math.inf
        any_has = any_has or has[j]
    if any_has:
        for _ in range(n):  # T ← the largest upper end of an interval that contains it
            raised = -1.0
            for j in range(n):
                if has[j] and lo[j] < tt < hi[j]:
                    raised = max(raised, hi[j])
            if raised < 0.0:
                break
            tt = max(tt, raised)
    return math.inf if tt > limit or tt >= best else tt


@njit(numba.void(R2, R2, R2, R2, R2, R2, _F1))
def _sync_rows(q0, v0, q1, v1, vmax, amax, out):
    """:func:`sync_time` of ``(m, n)`` rows; an argument of one row ``(1, n)`` is broadcast."""
    n = q0.shape[1]
    lo, hi = np.empty(n), np.empty(n)
    has = np.empty(n, np.bool_)
    for i in range(out.shape[0]):
        out[i] = sync_pair(q0[_row(q0, i)], v0[_row(v0, i)], q1[_row(q1, i)], v1[_row(v1, i)],
                           vmax[_row(vmax, i)], amax[_row(amax, i)], lo, hi, has, math.inf,
                           math.inf)


def _rows(x: FloatArray, shape: tuple[int, ...], m: int) -> FloatArray:
    """``x`` as ``(m, n)`` rows of the broadcast ``shape = (..., n)``, or as one ``(1, n)`` row
    when it is the same for every row (the kernels broadcast it)."""
    n = shape[-1]
    if x.shape == shape:
        return x if x.ndim == 2 else x.reshape(m, n)
    if x.ndim == 1 and x.shape[0] == n:
        return x[None]
    if x.size == n:
        return x.reshape(1, n)
    return np.broadcast_to(x, shape).reshape(m, n)


def sync_time(
    q0: ArrayLike, v0: ArrayLike, q1: ArrayLike, v1: ArrayLike, v_max: ArrayLike, a_max: ArrayLike
) -> FloatArray:
    """Synchronized minimum time of ``(..., n)`` states; returns shape ``(...)``.

    ``T = maxᵢ Tminᵢ``; while ``loᵢ < T < hiᵢ`` for some dimension, ``T ← hiᵢ`` (the largest
    such upper end; at most ``n`` rounds).  One compiled loop over the pairs; arguments that
    broadcast along the leading axes (one query state against a tree) are not copied.
    """
    args = [as_float(x) for x in (q0, v0, q1, v1, v_max, a_max)]
    shape = np.broadcast_shapes(*(x.shape for x in args))
    lead = shape[:-1]
    m = math.prod(lead)
    rows = [_rows(x, shape, m) for x in args]
    out = np.empty(m)
    _sync_rows(*rows, out)
    return out.reshape(lead)


def profile(
    q0: ArrayLike,
    v0: ArrayLike,
    q1: ArrayLike,
    v1: ArrayLike,
    v_max: ArrayLike,
    a_max: ArrayLike,
    T: float | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Synchronized piecewise-constant-acceleration trajectory for single ``(n,)`` states.

    ``T`` defaults to :func:`sync_time`; a given ``T`` must be at least that and avoid every
    dimension's open infeasible interval (both checked, with a relative slack of
    :data:`T_RTOL`; ``ValueError`` otherwise).  Each dimension follows
    :func:`fixed_time_1d`; the switch times of all dimensions are merged (pieces shorter
    than :data:`PIECE_TOL` are absorbed into their neighbours).

    Returns ``durations`` ``(k,)`` (all > 0, summing to ``T``) and ``acc`` ``(k, n)``;
    ``T == 0`` gives arrays of shapes ``(0,)`` and ``(0, n)``.  Integrating
    ``q += v dt + a dt²/2``, ``v += a dt`` from ``(q0, v0)`` lands on ``(q1, v1)``.
    """
    q0a, v0a, q1a, v1a, vm, am = np.broadcast_arrays(
        *(as_float(x) for x in (q0, v0, q1, v1, v_max, a_max))
    )
    if q0a.ndim != 1:
        raise ValueError(f"profile expects single (n,) states, got shape {q0a.shape}")
    n = q0a.shape[0]
    t_sync = float(sync_time(q0a, v0a, q1a, v1a, vm, am))
    if T is None:
        t_total = t_sync
    else:
        t_total = float(T)
        slack = T_RTOL * max(t_total, t_sync, 1e-300)
        if t_total < t_sync - slack:
            raise ValueError(f"T = {t_total!r} is below the synchronized minimum {t_sync!r}")
        _, _, lo, hi, has = analyze([q0a, v0a, q1a, v1a, vm, am])
        bad = has & (lo + slack < t_total) & (t_total < hi - slack)
        if bad.any():
            i = int(np.flatnonzero(bad.ravel())[0])
            raise ValueError(
                f"T = {t_total!r} lies in the infeasible interval "
                f"({float(lo.ravel()[i])!r}, {float(hi.ravel()[i])!r}) of dimension {i}"
            )
    if t_total <= 0.0:
        return np.zeros(0), np.zeros((0, n))
    dur3, acc3 = fixed_time_1d(q0a, v0a, q1a, v1a, vm, am, t_total)
    return merge_pieces(dur3, acc3, t_total)


def merge_pieces(dur3: FloatArray, acc3: FloatArray, t_total: float
                 ) -> tuple[FloatArray, FloatArray]:
    """One synchronized profile from per-dimension three-piece ones of duration ``t_total``.

    ``dur3, acc3 (n, 3)`` (:func:`fixed_time_1d`) -> ``durations (k,)``, ``acc (k, n)``: the
    switch times of all dimensions merged, pieces shorter than :data:`PIECE_TOL` absorbed.
    """
    if t_total <= 0.0:
        return np.zeros(0), np.zeros((0, dur3.shape[0]))
    c1 = dur3[:, 0]
    c2 = dur3[:, 0] + dur3[:, 1]
    cuts = np.sort(np.concatenate([c1, c2]))
    bounds = [0.0]
    for c in cuts:
        if c - bounds[-1] >= PIECE_TOL and t_total - c >= PIECE_TOL:
            bounds.append(float(c))
    bounds.append(t_total)
    edges = np.asarray(bounds)
    durations = np.diff(edges)
    mid = 0.5 * (edges[:-1] + edges[1:])[:, None]
    acc = np.where(mid < c1, acc3[:, 0], np.where(mid < c2, 0.0, acc3[:, 2]))
    return durations, acc


def truncate(durations: ArrayLike, acc: ArrayLike, t: float) -> tuple[FloatArray, FloatArray]:
    """Keep the first ``t`` seconds of a piecewise profile ``(durations (k,), acc (k, n))``.

    Pieces after ``t`` are dropped and the one straddling ``t`` is shortened; pieces of zero
    length are removed.  ``t >= Σ durations`` returns copies; ``t <= 0`` empty arrays.
    """
    dur = as_float(durations)
    acc_a = as_float(acc)
    starts = np.concatenate([[0.0], np.cumsum(dur)[:-1]])
    new = np.minimum(dur, t - starts)
    keep = new > 0.0
    return new[keep].copy(), acc_a[keep].copy()


def integrate(
    q0: ArrayLike, v0: ArrayLike, durations: ArrayLike, acc: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Final state of ``(q0, v0)`` after the piecewise profile (``q += v dt + a dt²/2``)."""
    q = as_float(q0).copy()
    v = as_float(v0).copy()
    for dt, a in zip(as_float(durations), as_float(acc), strict=True):
        q = q + v * dt + 0.5 * a * dt * dt
        v = v + a * dt
    return q, v
