"""Exact Double-Integrator Minimum Time (DIMT) steering, after Kunz & Stilman (IROS 2014).

Every dimension is an independent double integrator ``q̈ = u`` with ``|u| <= a`` and
``|q̇| <= V``.  Per dimension, with ``d = p1 − p0`` and ``|v0|, |v1| <= V``:

* First acceleration sign ``σ = sign(d − (v0 + v1)|v1 − v0| / (2a))``.  At the tie
  (the bracket is 0) the profile is a single ramp, ``T = |v1 − v0| / a``; identical states
  (``d = 0``, ``v0 = v1``) give ``T = 0`` whatever the velocity.
* Bang-bang peak ``vp = σ √(σ a d + (v0² + v1²)/2)``, ``T = (2 vp − v0 − v1) / (σ a)``.
* If ``|vp| > V``: bang-coast-bang at ``σV`` with ramps ``(σV − v0)/(σa)``,
  ``(σV − v1)/(σa)`` and a coast covering the remaining distance.
* Infeasible interval: only when ``v0, v1`` share a (nonzero) sign, ``σ`` equals it and
  ``|d| <= (v0² + v1²)/(2a)``.  With ``vm = √((v0² + v1²)/2 − a|d|)`` the durations in the
  open interval ``((|v0| + |v1| − 2 vm)/a, (|v0| + |v1| + 2 vm)/a)`` cannot be met exactly.
* n dimensions: ``T = maxᵢ Tminᵢ``, raised past every infeasible interval that contains it.

For a duration ``T`` (``T >= Tmin``, outside the infeasible interval) each dimension follows
the minimum-acceleration bang-bang profile of that duration, or, if its peak would exceed
``V``, the bang-coast-bang profile that coasts at ``±V`` with the acceleration magnitude
chosen to meet ``T`` exactly.

Tie handling: where ``Tmin`` is discontinuous (same-sign velocities at the tie) a
rounded tie counts as the tie (see :data:`TIE_RTOL`); everything else is computed exactly.

All functions are pure numpy and broadcast; nothing expensive is validated (only
:func:`profile` checks a caller-given ``T``, for a single state).
"""

from __future__ import annotations

import threading

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "evaluate_1d",
    "fixed_time_1d",
    "infeasible_interval",
    "integrate",
    "min_time",
    "profile",
    "sync_time",
    "truncate",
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
#: Pieces shorter than this (seconds) are merged away in :func:`profile`.
PIECE_TOL = 1e-12
#: Relative slack of the checks on a caller-given duration in :func:`profile`.
T_RTOL = 1e-9


def _f(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


_TINY = 1e-300
#: Elements (columns x dimensions) per block in :func:`sync_time`: keeps the work buffers
#: cache-resident.
_BLOCK_ELEMS = 32768
_N_FLOAT = 17
_N_BOOL = 5


class _Workspace:
    """Preallocated float/bool buffers, so that the kernel allocates nothing per call.

    Allocating and freeing a few dozen 100-kB temporaries per block makes numpy fault in
    fresh pages again and again (malloc returns them to the OS); reusing buffers keeps
    :func:`sync_time` fast and its timing steady.
    """

    __slots__ = ("f", "b", "shape")

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = shape
        self.f = [np.empty(shape) for _ in range(_N_FLOAT)]
        self.b = [np.empty(shape, dtype=bool) for _ in range(_N_BOOL)]

    def view(self, k: int) -> _Workspace:
        """The first ``k`` columns of a 2-D workspace (no copy)."""
        if k == self.shape[1]:
            return self
        ws = _Workspace.__new__(_Workspace)
        ws.shape = (self.shape[0], k)
        ws.f = [x[:, :k] for x in self.f]
        ws.b = [x[:, :k] for x in self.b]
        return ws


_LOCAL = threading.local()


def _block_workspace(n: int, k: int) -> _Workspace:
    """Thread-local cached workspace of at least ``(n, k)``, viewed as ``(n, k)``."""
    ws = getattr(_LOCAL, "ws", None)
    if ws is None or ws.shape[0] != n or ws.shape[1] < k:
        ws = _Workspace((n, k))
        _LOCAL.ws = ws
    return ws.view(k)


def _kernel(
    p0: FloatArray,
    v0: FloatArray,
    p1: FloatArray,
    v1: FloatArray,
    vmax: FloatArray,
    amax: FloatArray,
    ws: _Workspace,
    interval: bool = True,
) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """Elementwise ``Tmin`` and the infeasible interval ``(lo, hi)`` valid where ``has``.

    Inputs broadcast to ``ws.shape``; every result lives in ``ws`` (valid until its next
    use).  Written for speed: no allocation, no ``np.where``.  The bang-bang and
    bang-coast-bang times share one formula: with ``s = |vp|`` and ``w = min(s, V)``,
    ``Tmin = (w + s²/w − σ(v0 + v1)) / a`` (``w = s`` gives ``(2s − σ(v0 + v1))/a``;
    ``w = V`` gives the two ramps plus the coast).
    """
    f, b = ws.f, ws.b
    tmp, btmp = f[0], b[0]
    inv_a = np.divide(1.0, amax, out=f[1])
    d = np.subtract(p1, p0, out=f[2])
    ramp = np.subtract(v1, v0, out=f[3])
    np.abs(ramp, out=ramp)
    ramp *= inv_a  # |v1 − v0| / a
    vsum = np.add(v0, v1, out=f[4])
    h = np.multiply(vsum, ramp, out=f[5])
    h *= 0.5  # (v0 + v1)|v1 − v0| / (2a)
    extra = np.subtract(d, h, out=f[6])
    sq = np.multiply(v0, v0, out=f[7])
    sq += np.multiply(v1, v1, out=tmp)
    sq *= 0.5  # (v0² + v1²)/2
    tol = np.abs(d, out=f[8])
    tol += np.abs(h, out=tmp)
    tol *= TIE_RTOL
    scale = np.multiply(sq, inv_a, out=f[9])
    scale *= 2.0
    scale += np.abs(p0, out=tmp)
    scale += np.abs(p1, out=tmp)
    scale *= _EPS
    tol += scale  # rounding of the inputs: ε(|p0| + |p1| + (v0² + v1²)/a)
    same = np.greater(np.multiply(v0, v1, out=tmp), 0.0, out=b[1])
    sigma = np.copysign(1.0, extra, out=f[10])
    # snap only on the far (discontinuous) side; the near side is continuous down to the tie
    tie = np.less_equal(np.abs(extra, out=tmp), tol, out=b[2])
    tie &= same
    sv0 = np.multiply(sigma, v0, out=f[11])  # σ v0
    tie &= np.less(sv0, 0.0, out=btmp)
    tie |= np.equal(extra, 0.0, out=btmp)
    r = np.multiply(sigma, d, out=f[12])
    r *= amax
    r += sq
    # vp² = σ a d + (v0² + v1²)/2.  |vp| >= σv0, σv1 holds exactly (both ramps take t >= 0);
    # enforce it under rounding (r is left untouched, and exact, when it already holds).
    floor = np.maximum(sv0, np.multiply(sigma, v1, out=tmp), out=f[13])
    np.maximum(floor, 0.0, out=floor)
    floor *= floor
    np.maximum(r, floor, out=r)
    s = np.sqrt(r, out=f[13])
    w = np.minimum(s, vmax, out=f[14])
    np.maximum(w, _TINY, out=w)
    t = np.divide(r, w, out=f[15])
    t += w
    t -= np.multiply(sigma, vsum, out=tmp)
    t *= inv_a
    np.maximum(t, ramp, out=t)  # |v1 − v0|/a is a lower bound (cancellation above)
    np.copyto(t, ramp, where=tie)  # the tie is a single ramp
    if not interval:
        return t, t, t, tie
    ad = np.abs(d, out=f[5])
    ad *= amax
    g = np.subtract(sq, ad, out=f[6])  # vm² = (v0² + v1²)/2 − a|d|
    has = np.greater(sv0, 0.0, out=b[3])
    has |= tie
    has &= same
    has &= np.greater_equal(g, 0.0, out=btmp)
    np.maximum(g, 0.0, out=g)
    vm2 = np.sqrt(g, out=g)
    vm2 *= 2.0
    speed = np.abs(v0, out=f[7])
    speed += np.abs(v1, out=tmp)
    lo = np.subtract(speed, vm2, out=f[8])
    lo *= inv_a
    np.maximum(lo, t, out=lo)  # mathematically lo >= Tmin; keeps Tmin out of its own interval
    hi = np.add(speed, vm2, out=f[9])
    hi *= inv_a
    np.maximum(hi, lo, out=hi)
    return t, lo, hi, has


def _analyze(
    args: list[FloatArray], interval: bool = True
) -> tuple[tuple[int, ...], FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """:func:`_kernel` on arbitrary broadcasting inputs, with a one-off workspace."""
    shape = np.broadcast_shapes(*(x.shape for x in args))
    return (shape, *_kernel(*args, ws=_Workspace(shape), interval=interval))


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
    _, t, _, _, _ = _analyze([_f(x) for x in (p0, v0, p1, v1, v_max, a_max)], interval=False)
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
    _, _, lo, hi, has = _analyze([_f(x) for x in (p0, v0, p1, v1, v_max, a_max)])
    return np.where(has, lo, np.nan), np.where(has, hi, np.nan)


def _rows(x: FloatArray, shape: tuple[int, ...], m: int) -> FloatArray:
    """``x`` broadcast to ``shape = (..., n)`` as ``(m, n)``, or ``(1, n)`` if constant."""
    n = shape[-1]
    if x.ndim <= 1 or all(k == 1 for k in x.shape[:-1]):
        return np.broadcast_to(x.reshape(x.shape[-1:]) if x.ndim > 1 else x, (n,)).reshape(1, n)
    return np.broadcast_to(x, shape).reshape(m, n)


def _sync_block(args: list[FloatArray], ws: _Workspace) -> FloatArray:
    """:func:`sync_time` on one block of ``(n, k)`` (or ``(n, 1)``) columns; returns ``(k,)``."""
    t, lo, hi, has = _kernel(*args, ws=ws)
    n = ws.shape[0]
    tt = np.maximum.reduce(t, axis=0)
    if not has.any():
        return tt
    inside = ws.b[4]
    raised = ws.f[16]
    for _ in range(n):
        np.less(lo, tt, out=inside)
        inside &= np.less(tt, hi, out=ws.b[0])
        inside &= has
        if not inside.any():
            break
        np.multiply(inside, hi, out=raised)
        np.maximum(tt, np.maximum.reduce(raised, axis=0), out=tt)
    return tt


def sync_time(
    q0: ArrayLike, v0: ArrayLike, q1: ArrayLike, v1: ArrayLike, v_max: ArrayLike, a_max: ArrayLike
) -> FloatArray:
    """Synchronized minimum time of ``(..., n)`` states; returns shape ``(...)``.

    ``T = maxᵢ Tminᵢ``; while ``loᵢ < T < hiᵢ`` for some dimension, ``T ← hiᵢ`` (the largest
    such upper end; at most ``n`` rounds).  Fully vectorized over the leading axes; the work
    is done on a transposed ``(n, m)`` layout in cache-sized blocks with reused buffers.
    """
    args = [_f(x) for x in (q0, v0, q1, v1, v_max, a_max)]
    shape = np.broadcast_shapes(*(x.shape for x in args))
    n = shape[-1]
    lead = shape[:-1]
    m = int(np.prod(lead)) if lead else 1
    rows = [_rows(x, shape, m) for x in args]
    # Transposed (n, block) layout: long inner loops, cache-resident buffers.
    consts = [r.T if r.shape[0] == 1 else None for r in rows]
    out = np.empty(m)
    step = max(256, _BLOCK_ELEMS // max(n, 1))
    for j in range(0, m, step):
        k = min(step, m - j)
        blk = [
            c if c is not None else np.ascontiguousarray(r[j : j + k].T)
            for c, r in zip(consts, rows, strict=True)
        ]
        out[j : j + k] = _sync_block(blk, _block_workspace(n, min(step, m)).view(k))
    return out.reshape(lead)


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
    p0a, v0a, p1a, v1a, vm, am, ta = np.broadcast_arrays(
        *(_f(x) for x in (p0, v0, p1, v1, v_max, a_max, T))
    )
    d = p1a - p0a
    dv = v1a - v0a
    pos = ta > 0.0
    tt = np.where(pos, ta, 1.0)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        b = 2.0 * d - (v0a + v1a) * tt
        disc = np.hypot(b, tt * dv)  # √(b² + T²(v1 − v0)²) without under/overflow
        sgn = np.where(b > 0.0, 1.0, np.where(b < 0.0, -1.0, np.sign(dv)))
        alpha = (b + sgn * disc) / tt / tt  # (not / T²: no underflow for tiny T)
        if clip:
            alpha = np.clip(alpha, -am, am)
        nz = alpha != 0.0
        t1 = np.clip(np.where(nz, 0.5 * (tt + dv / np.where(nz, alpha, 1.0)), tt), 0.0, tt)
        vp = v0a + alpha * t1
        over = np.abs(vp) > vm
        sv = np.where(alpha >= 0.0, 1.0, -1.0)
        vc = sv * vm
        num = (vc - v0a) ** 2 + (vc - v1a) ** 2
        den = 2.0 * (vm * tt - sv * d)
        ok = over & (num > 0.0)
        ap = np.where(ok, num / np.where(ok, den, 1.0), 0.0)
        if clip:
            ap = np.where(ok & ((ap > am) | (ap < 0.0)), am, ap)
        apd = np.where(ap > 0.0, ap, 1.0)
        u1 = np.where(ok, np.abs(vc - v0a) / apd, 0.0)
        u3 = np.where(ok, np.abs(vc - v1a) / apd, 0.0)
    u2 = np.maximum(tt - u1 - u3, 0.0)

    durations = np.stack(
        [
            np.where(over, u1, t1),
            np.where(over, u2, 0.0),
            np.where(over, u3, tt - t1),
        ],
        axis=-1,
    )
    acc = np.stack(
        [
            np.where(over, sv * ap, alpha),
            np.zeros_like(alpha),
            np.where(over, -sv * ap, -alpha),
        ],
        axis=-1,
    )
    zero = ~pos[..., None]
    durations = np.where(zero, 0.0, durations)
    acc = np.where(zero, 0.0, acc)
    return durations, acc


def evaluate_1d(
    p0: ArrayLike, v0: ArrayLike, durations: ArrayLike, acc: ArrayLike, s: ArrayLike
) -> FloatArray:
    """Position at time ``s`` of per-dimension three-piece profiles (:func:`fixed_time_1d`).

    ``durations, acc (..., 3)`` with ``p0, v0, s`` broadcasting against ``(...)``; after the
    last piece the position continues at the final velocity. Vectorized over everything.
    """
    p0, v0, s = _f(p0), _f(v0), _f(s)
    durations, acc = _f(durations), _f(acc)
    u1, u2, u3 = durations[..., 0], durations[..., 1], durations[..., 2]
    a1, a3 = acc[..., 0], acc[..., 2]
    s1 = np.minimum(s, u1)
    s2 = np.clip(s - u1, 0.0, u2)
    s3 = np.maximum(s - u1 - u2, 0.0)
    s3c = np.minimum(s3, u3)
    vb = v0 + a1 * s1
    return p0 + v0 * s1 + 0.5 * a1 * s1 * s1 + vb * (s2 + s3) + 0.5 * a3 * s3c * (2 * s3 - s3c)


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
        *(_f(x) for x in (q0, v0, q1, v1, v_max, a_max))
    )
    if q0a.ndim != 1:
        raise ValueError(f"profile expects single (n,) states, got shape {q0a.shape}")
    n = q0a.shape[0]
    cols = [x.reshape(n, 1) for x in (q0a, v0a, q1a, v1a, vm, am)]
    t_sync = float(_sync_block(cols, _Workspace((n, 1)))[0])
    if T is None:
        t_total = t_sync
    else:
        t_total = float(T)
        slack = T_RTOL * max(t_total, t_sync, 1e-300)
        if t_total < t_sync - slack:
            raise ValueError(f"T = {t_total!r} is below the synchronized minimum {t_sync!r}")
        _, _, lo, hi, has = _analyze(cols)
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
    dur = _f(durations)
    acc_a = _f(acc)
    starts = np.concatenate([[0.0], np.cumsum(dur)[:-1]])
    new = np.minimum(dur, t - starts)
    keep = new > 0.0
    return new[keep].copy(), acc_a[keep].copy()


def integrate(
    q0: ArrayLike, v0: ArrayLike, durations: ArrayLike, acc: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Final state of ``(q0, v0)`` after the piecewise profile (``q += v dt + a dt²/2``)."""
    q = _f(q0).copy()
    v = _f(v0).copy()
    for dt, a in zip(_f(durations), _f(acc), strict=True):
        q = q + v * dt + 0.5 * a * dt * dt
        v = v + a * dt
    return q, v
