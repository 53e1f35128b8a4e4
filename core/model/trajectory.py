"""Piecewise-quadratic, C1 shape trajectories ``τ(t)`` (Section III).

A plan is ``m`` segments ``[t_i, t_{i+1})`` of constant acceleration per dimension:
``τ_i(t) = a_i (t − t_i)²/2 + v_i (t − t_i) + q_i``, the paper's ``a t²/2 + b t + c``. Each
segment stores its start state ``(q_i, v_i)`` and acceleration ``a_i``; when built with
:meth:`Plan.from_controls` the start states are integrated from the previous segment, so the
plan is C1 by construction, and :func:`validate` checks it for plans from the network.

Before ``t_0`` a plan holds its first state; after ``t_f`` it holds ``q(t_f)`` (plans end at
rest; if not, it continues at constant velocity, still C1).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numba
import numpy as np

from core.model.jit import R1, R2, helper, njit

WIRE_VERSION = 1
MAX_SEGMENTS = 4096


class PlanError(ValueError):
    """A plan that must not be followed: the message says which check failed and where."""


@dataclass(frozen=True, eq=False)
class Plan:
    """τ(t): breakpoints ``t (m+1,)``, per-segment start ``q, v (m, n)`` and acceleration ``a``."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray

    # ---------- construction ----------
    @staticmethod
    def from_controls(t0: float, q0, v0, durations, acc) -> Plan:
        """Integrate ``q̈ = a_i`` over ``durations[i]`` from ``(q0, v0)`` at ``t0``."""
        q0 = np.asarray(q0, float)
        v0 = np.asarray(v0, float)
        d = np.asarray(durations, float).reshape(-1)
        acc = np.asarray(acc, float).reshape(len(d), q0.shape[-1])
        keep = d > 0
        d, acc = d[keep], acc[keep]
        if len(d) == 0:
            return Plan.rest(t0, q0)
        # velocity at segment starts: v0 + cumulative sum of a*d
        dv = acc * d[:, None]
        v = v0 + np.concatenate([np.zeros((1, len(q0))), np.cumsum(dv, 0)[:-1]])
        dq = v * d[:, None] + 0.5 * acc * d[:, None] ** 2
        q = q0 + np.concatenate([np.zeros((1, len(q0))), np.cumsum(dq, 0)[:-1]])
        t = t0 + np.concatenate([[0.0], np.cumsum(d)])
        return Plan(t=t, q=q, v=v, a=acc)

    @staticmethod
    def rest(t0: float, q0) -> Plan:
        """A zero-length plan that holds ``q0`` at rest (segment of duration 0 is not stored)."""
        q0 = np.asarray(q0, float)
        n = len(q0)
        return Plan(t=np.array([t0, t0]), q=q0[None].copy(), v=np.zeros((1, n)),
                    a=np.zeros((1, n)))

    # ---------- basic properties ----------
    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def m(self) -> int:
        return len(self.a)

    @property
    def t0(self) -> float:
        return float(self.t[0])

    @property
    def tf(self) -> float:
        return float(self.t[-1])

    @property
    def duration(self) -> float:
        return self.tf - self.t0

    def cost(self) -> float:
        """cost(τ) = its duration (minimum time objective)."""
        return self.duration

    def end_state(self) -> tuple[np.ndarray, np.ndarray]:
        dt = self.t[-1] - self.t[-2]
        q = self.q[-1] + self.v[-1] * dt + 0.5 * self.a[-1] * dt * dt
        v = self.v[-1] + self.a[-1] * dt
        return q, v

    # ---------- evaluation ----------
    def state(self, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, q̇, q̈)`` at ``times`` (any shape), each of shape ``times.shape + (n,)``."""
        times = np.asarray(times, float)
        if times.ndim == 0:
            return self._state_at(float(times))
        tc = np.clip(times, self.t[0], self.t[-1])
        i = np.clip(np.searchsorted(self.t, tc, side="right") - 1, 0, self.m - 1)
        s = (tc - self.t[i])[..., None]
        a = self.a[i]
        v = self.v[i] + a * s
        q = self.q[i] + self.v[i] * s + 0.5 * a * s * s
        after = (times > self.t[-1])[..., None]
        if np.any(after):
            extra = (times - self.t[-1])[..., None]
            q = np.where(after, q + v * extra, q)
            a = np.where(after, 0.0, a)
        before = (times < self.t[0])[..., None]
        if np.any(before):
            v = np.where(before, 0.0 * v, v)
            a = np.where(before, 0.0, a)
        return q, v, a

    def _state_at(self, x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`state` at one time: the same arithmetic on the segment's rows (so the same
        numbers), without the array machinery (a tick evaluates τ at one time, many times)."""
        t = self.t
        t0, tf = float(t[0]), float(t[-1])
        if not math.isfinite(x):  # (NaN, ±inf: the array path's clip and masks decide)
            q, v, a = self.state(np.array([x]))
            return q[0], v[0], a[0]
        tc = min(max(x, t0), tf)
        i = min(max(int(np.searchsorted(t, tc, side="right")) - 1, 0), self.m - 1)
        s = tc - t[i]
        a = self.a[i].copy()
        v0 = self.v[i]
        v = v0 + a * s
        q = self.q[i] + v0 * s + 0.5 * a * s * s
        if x > tf:
            q = q + v * (x - tf)
            a = np.zeros_like(a)
        if x < t0:
            v = 0.0 * v
            a = np.zeros_like(a)
        return q, v, a

    def segment_velocity_bounds(self) -> np.ndarray:
        """``max |q̇|`` per segment and dimension, ``(m, n)`` (velocity is linear on a segment)."""
        d = np.diff(self.t)[:, None]
        return np.maximum(np.abs(self.v), np.abs(self.v + self.a * d))

    def position_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Min and max of every dimension over the whole plan, turning points included."""
        d = np.diff(self.t)[:, None]
        q_end = self.q + self.v * d + 0.5 * self.a * d * d
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(self.a != 0, -self.v / self.a, -1.0)
        interior = (s > 0) & (s < d)
        q_turn = np.where(interior, self.q + self.v * s + 0.5 * self.a * s * s, self.q)
        stack = np.stack([self.q, q_end, q_turn])
        return stack.min(axis=(0, 1)), stack.max(axis=(0, 1))

    # ---------- composition ----------
    def knots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Breakpoint times with the state there: ``t (m+1,)``, ``q, v (m+1, n)``."""
        qe, ve = self.end_state()
        return self.t.copy(), np.vstack([self.q, qe]), np.vstack([self.v, ve])

    def truncated(self, t_end: float) -> Plan:
        """The prefix of τ on ``[t_0, t_end]`` (``t_end`` clipped into the plan)."""
        t_end = min(max(t_end, self.t0), self.tf)
        k = int(np.searchsorted(self.t[:-1], t_end, side="left"))  # segments starting before
        if k == 0:
            return Plan.rest(self.t0, self.q[0])
        t = np.concatenate([self.t[:k], [t_end]])
        return Plan(t=t, q=self.q[:k].copy(), v=self.v[:k].copy(), a=self.a[:k].copy())

    def window(self, t_a: float, t_b: float) -> Plan:
        """The piece of τ on ``[t_a, t_b]`` as a plan of its own (same times, C1)."""
        t_a = min(max(t_a, self.t0), self.tf)
        t_b = min(max(t_b, t_a), self.tf)
        if t_b <= t_a:
            q, _, _ = self.state(np.array(t_a))
            return Plan.rest(t_a, q)
        i0 = int(np.clip(np.searchsorted(self.t, t_a, side="right") - 1, 0, self.m - 1))
        i1 = int(np.searchsorted(self.t[:-1], t_b, side="left"))  # segments starting before t_b
        q, v, _ = self.state(np.array(t_a))
        qs, vs = self.q[i0:i1].copy(), self.v[i0:i1].copy()
        qs[0], vs[0] = q, v
        t = np.concatenate([[t_a], self.t[i0 + 1:i1], [t_b]])
        return Plan(t=t, q=qs, v=vs, a=self.a[i0:i1].copy())

    def then(self, other: Plan, tol: float = 1e-6) -> Plan:
        """Concatenate ``other`` after this plan; it must start at ``t_f`` in the same state."""
        if other.duration <= 0:
            return self
        if self.duration <= 0:
            return other
        qe, ve = self.end_state()
        if abs(other.t0 - self.tf) > tol:
            raise PlanError(f"join at t={self.tf:.6g} but next plan starts at {other.t0:.6g}")
        scale = 1.0 + np.abs(qe)
        if np.any(np.abs(other.q[0] - qe) > tol * scale) or np.any(np.abs(other.v[0] - ve) > tol):
            raise PlanError(f"join at t={self.tf:.6g} is not C1 (state mismatch)")
        t = np.concatenate([self.t, other.t[1:] - other.t0 + self.tf])
        return Plan(t=t, q=np.vstack([self.q, other.q]), v=np.vstack([self.v, other.v]),
                    a=np.vstack([self.a, other.a])).compact()

    def shifted(self, dt: float) -> Plan:
        """The same τ, ``dt`` seconds later (a plan that starts at rest can start any time).

        Segments that the shift's rounding leaves without duration are dropped (see
        :meth:`compact`).
        """
        return Plan(t=self.t + dt, q=self.q, v=self.v, a=self.a).compact()

    def compact(self) -> Plan:
        """τ without its segments of no duration (``t_{i+1} <= t_i`` in floating point).

        Such a segment (a rounding leftover: a DIMT phase of ~1e-16 s, or two times that
        became equal when added to a large offset) changes nothing of τ, but a plan with one
        is not strictly increasing in time and the receivers' check would drop it. The
        segment before it absorbs its (zero) duration.
        """
        dt = np.diff(self.t)
        keep = dt > 0
        if keep.all():
            return self
        idx = np.flatnonzero(keep)
        if len(idx) == 0:
            return Plan.rest(float(self.t[0]), self.q[0])
        t = np.concatenate([self.t[idx], [self.t[-1]]])
        t[0] = self.t[0]
        return Plan(t=t, q=self.q[idx].copy(), v=self.v[idx].copy(), a=self.a[idx].copy())

    def held(self, t_until: float) -> Plan:
        """τ, then at rest in its final state until ``t_until`` (τ must end at rest)."""
        if t_until <= self.tf + 1e-9:
            return self
        qe, ve = self.end_state()
        if np.any(np.abs(ve) > 1e-9):
            raise PlanError("only a plan that ends at rest can be held")
        rest = Plan(t=np.array([self.tf, t_until]), q=qe[None], v=np.zeros((1, self.n)),
                    a=np.zeros((1, self.n)))
        return self.then(rest)

    def spliced(self, t_switch: float, tail: Plan, tol: float = 1e-6) -> Plan:
        """Follow τ until ``t_switch``, then ``tail`` (which must start there in τ's state)."""
        return self.truncated(t_switch).then(tail, tol)

    def next_node(self, t: float) -> tuple[float, np.ndarray, np.ndarray]:
        """``τ.next_node()``: the first breakpoint strictly after ``t`` and the state there.

        Trees are rooted there (Algorithm 2, line 21) so the root is still ahead of the shape
        when the next improvement is spliced in. After the end of the plan, the final state.
        """
        tk, qk, vk = self.knots()
        i = int(np.searchsorted(tk, t, side="right"))
        if i >= len(tk):
            return max(t, self.tf), qk[-1], vk[-1]
        return float(tk[i]), qk[i], vk[i]

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Times and positions every ``dt`` (end included), for drawing."""
        if self.duration <= 0:
            return np.array([self.t0]), self.q[:1].copy()
        k = max(2, int(math.ceil(self.duration / dt)) + 1)
        ts = np.linspace(self.t0, self.tf, k)
        return ts, self.state(ts)[0]

    # ---------- identity and wire ----------
    def digest(self) -> str:
        """A short content hash (hex) of the plan's numbers."""
        h = hashlib.blake2b(digest_size=8)
        for arr in (self.t, self.q, self.v, self.a):
            h.update(np.ascontiguousarray(arr, "<f8").tobytes())
        return h.hexdigest()

    def to_dict(self) -> dict:
        """A compact, versioned, msgpack-able dict (float64 arrays as raw little-endian bytes)."""
        return {
            "v": WIRE_VERSION,
            "n": self.n,
            "m": self.m,
            "t": np.ascontiguousarray(self.t, "<f8").tobytes(),
            "q": np.ascontiguousarray(self.q, "<f8").tobytes(),
            "vel": np.ascontiguousarray(self.v, "<f8").tobytes(),
            "a": np.ascontiguousarray(self.a, "<f8").tobytes(),
        }

    @staticmethod
    def from_dict(d: dict) -> Plan:
        """Inverse of :meth:`to_dict`; raises :class:`PlanError` on a malformed dict."""
        if not isinstance(d, dict):
            raise PlanError(f"plan must be a dict, got {type(d).__name__}")
        if d.get("v") != WIRE_VERSION:
            raise PlanError(f"plan wire version {d.get('v')!r} is not {WIRE_VERSION}")
        n, m = d.get("n"), d.get("m")
        if not (isinstance(n, int) and isinstance(m, int)) or not (1 <= n <= 64):
            raise PlanError("plan fields 'n' and 'm' must be integers (1 <= n <= 64)")
        if not 1 <= m <= MAX_SEGMENTS:
            raise PlanError(f"plan has {m} segments (allowed 1..{MAX_SEGMENTS})")

        def arr(key: str, shape: tuple[int, ...]) -> np.ndarray:
            raw = d.get(key)
            if not isinstance(raw, (bytes, bytearray)):
                raise PlanError(f"plan field {key!r} must be bytes")
            if len(raw) != 8 * math.prod(shape):
                raise PlanError(f"plan field {key!r} has {len(raw)} bytes, expected shape {shape}")
            return np.frombuffer(raw, "<f8").reshape(shape).astype(float)

        return Plan(t=arr("t", (m + 1,)), q=arr("q", (m, n)), v=arr("vel", (m, n)),
                    a=arr("a", (m, n)))


def braking(t0: float, q0, v0, a_max) -> Plan:
    """Maximum braking from ``(q0, v0)``: each dimension decelerates at ``a_max`` to rest.

    Dimension ``j`` stops at ``|v_j| / a_j``; the breakpoints are the sorted stop times, so the
    plan is piecewise quadratic and C1, and ends at rest.
    """
    q0 = np.asarray(q0, float)
    v0 = np.asarray(v0, float)
    a_max = np.broadcast_to(np.asarray(a_max, float), q0.shape)
    stop = np.abs(v0) / a_max
    # stop times that would not advance the clock at t0 (rounding) are merged into the next
    resolution = 4 * np.spacing(max(abs(t0), 1.0))
    order = np.unique(stop[stop > resolution])
    if len(order):
        order = order[np.concatenate([[True], np.diff(order) > resolution])]
        stop = np.where(stop <= resolution, 0.0, stop)
    if len(order) == 0:
        return Plan.rest(t0, q0)
    starts = np.concatenate([[0.0], order[:-1]])
    durations = order - starts
    mid = 0.5 * (starts + order)
    acc = np.where(mid[:, None] < stop[None, :], -np.sign(v0) * a_max, 0.0)
    return Plan.from_controls(t0, q0, v0, durations, acc)


@helper
def brake_position(q0: float, v0: float, a: float, s: float) -> float:
    """One dimension under maximum braking ``a`` from ``(q0, v0)``, ``s`` later.

    ``q0 + v0 s − ½ sign(v0) a s²`` until it stops at ``|v0|/a``, then it stays.
    """
    ss = min(s, abs(v0) / a)
    return q0 + v0 * ss - 0.5 * math.copysign(1.0, v0) * a * ss * ss if v0 != 0.0 else q0


@njit(numba.void(R2, R2, R1, R1, numba.float64[:, :, :]))
def _braking_rows(q0, v0, a_max, s, out):
    for k in range(q0.shape[0]):
        for i in range(s.shape[0]):
            for j in range(q0.shape[1]):
                out[k, i, j] = brake_position(q0[k, j], v0[k, j], a_max[j], s[i])


def braking_states(q0: np.ndarray, v0: np.ndarray, a_max, s: np.ndarray) -> np.ndarray:
    """Positions along maximum braking from many states at once.

    ``q0, v0 (K, n)``, offsets ``s (J,)`` -> ``(K, J, n)``: dimension ``j`` follows
    :func:`brake_position` (``q0 + v0 s − ½ sign(v0) a_j s²`` until it stops at
    ``|v0|/a_j``, then stays).
    """
    q0, v0 = np.asarray(q0, float), np.asarray(v0, float)
    s = np.asarray(s, float).reshape(-1)
    a_max = np.broadcast_to(np.asarray(a_max, float), q0.shape[-1:])
    out = np.empty((q0.shape[0], len(s), q0.shape[1]))
    _braking_rows(q0, v0, a_max, s, out)
    return out


def emergency_stop(plan: Plan, t_switch: float, a_max) -> Plan:
    """The e-stop plan: follow τ until ``t_switch``, then brake at the maximum (joined C1)."""
    q, v, _ = plan.state(np.array(t_switch))
    return plan.spliced(t_switch, braking(t_switch, q, v, a_max))


def validate(plan: Plan, *, n: int, v_max, a_max, q_min=None, q_max=None,
             tol: float = 1e-6) -> None:
    """Reject a plan that must not be followed, raising :class:`PlanError` with the reason.

    Checks: dimension, finite numbers, strictly increasing times, C1 joins (position and
    velocity at every breakpoint within ``tol``), ``|q̇| <= v_max``, ``|q̈| <= a_max`` and
    (if given) ``q_min <= q <= q_max`` including turning points, each with relative ``tol``.
    """
    if plan.q.ndim != 2 or plan.q.shape[1] != n:
        raise PlanError(f"plan has dimension {plan.q.shape[-1]}, expected n={n}")
    if not (plan.v.shape == plan.a.shape == plan.q.shape and plan.t.shape == (plan.m + 1,)):
        raise PlanError("plan arrays have inconsistent shapes")
    for name, arr in (("t", plan.t), ("q", plan.q), ("v", plan.v), ("a", plan.a)):
        if not np.all(np.isfinite(arr)):
            raise PlanError(f"plan field {name!r} holds NaN or inf")
    dt = np.diff(plan.t)
    if plan.m > 1 or plan.duration != 0:
        if np.any(dt <= 0):
            i = int(np.argmax(dt <= 0))
            raise PlanError(f"plan times are not strictly increasing at segment {i}")
    v_max = np.broadcast_to(np.asarray(v_max, float), (n,))
    a_max = np.broadcast_to(np.asarray(a_max, float), (n,))
    if plan.m > 1:
        d = dt[:-1, None]
        q_end = plan.q[:-1] + plan.v[:-1] * d + 0.5 * plan.a[:-1] * d * d
        v_end = plan.v[:-1] + plan.a[:-1] * d
        gap_q = np.abs(q_end - plan.q[1:]) / (1.0 + np.abs(q_end))
        gap_v = np.abs(v_end - plan.v[1:]) / (1.0 + v_max)
        bad = (gap_q > tol) | (gap_v > tol)
        if np.any(bad):
            i = int(np.argmax(bad.any(axis=1)))
            raise PlanError(f"plan is not C1 at t={plan.t[i + 1]:.6g} (between segments "
                            f"{i} and {i + 1}: Δq={gap_q[i].max():.3g}, Δv={gap_v[i].max():.3g})")
    vb = plan.segment_velocity_bounds()
    over_v = vb > v_max * (1 + tol) + tol
    if np.any(over_v):
        i, j = np.argwhere(over_v)[0]
        raise PlanError(f"plan exceeds v_max[{j}]={v_max[j]:.6g} on segment {i} "
                        f"(|q̇|={vb[i, j]:.6g})")
    over_a = np.abs(plan.a) > a_max * (1 + tol) + tol
    if np.any(over_a):
        i, j = np.argwhere(over_a)[0]
        raise PlanError(f"plan exceeds a_max[{j}]={a_max[j]:.6g} on segment {i} "
                        f"(|q̈|={abs(plan.a[i, j]):.6g})")
    if q_min is not None and q_max is not None:
        lo, hi = plan.position_range()
        q_min = np.asarray(q_min, float)
        q_max = np.asarray(q_max, float)
        span = 1.0 + np.abs(q_max - q_min)
        bad = (lo < q_min - tol * span) | (hi > q_max + tol * span)
        if np.any(bad):
            j = int(np.argmax(bad))
            raise PlanError(f"plan leaves the configuration bounds in dimension {j} (range "
                            f"[{lo[j]:.6g}, {hi[j]:.6g}] vs [{q_min[j]:.6g}, {q_max[j]:.6g}])")
