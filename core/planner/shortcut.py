"""Shortcut refinement of a plan by exact DIMT segments (issue 22, items 4 and "refine").

A plan ``τ`` from the tree is a chain of DIMT windows through random samples: it wanders. Two
of its states ``x_a = τ(t_a)`` and ``x_b = τ(t_b)`` can often be joined directly by the
time-optimal DIMT segment, which takes ``DIMT(x_a, x_b) <= t_b − t_a`` (DIMT is the least
time between two states). When that segment is free, ``τ`` follows it instead and the rest of
``τ`` (from ``x_b`` on, the same states) comes ``t_b − t_a − DIMT(x_a, x_b)`` seconds earlier:
the plan is shorter and ends at rest at the goal exactly as before.

A segment is accepted by the tree's own test (:mod:`core.planner.rrt_kernels`): its sweep at
the checker's resolution and the maximum-braking continuation of its states ``Δt`` apart are
free with the margin, so a refined plan keeps what a tree's plan guarantees (the shape can stop
from every node). Limits hold by construction (a DIMT profile respects ``v_max``, ``a_max``).

Pure and deterministic: the pairs tried come from the caller's random stream; nothing reads a
clock. The number of tries is the caller's budget.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.model.collision import CollisionChecker
from core.model.trajectory import Plan
from core.planner import dimt, dimt_1d
from core.planner.rrt_kernels import chunk_states, first_blocked
from core.planner.rrt_settings import RRTStats

#: A shortcut must save more than this (s) to be taken (rounding never counts as a gain).
MIN_GAIN = 1e-6
#: Share of the tries whose far end is the plan's end (the goal at rest): the largest cuts.
GOAL_SHARE = 0.25
#: Configurations of a segment checked before its full test (a cheap first rejection).
COARSE = 12


@dataclass(frozen=True)
class Segment:
    """The DIMT segment from ``(q0, v0)`` to ``(q1, v1)`` in ``T``: per dimension three pieces
    ``dur, acc (n, 3)`` (:func:`core.planner.dimt_1d.fixed_time_1d`)."""

    q0: np.ndarray
    v0: np.ndarray
    q1: np.ndarray
    v1: np.ndarray
    T: float
    dur: np.ndarray
    acc: np.ndarray

    def plan(self, t0: float) -> Plan:
        """The segment as a plan starting at ``t0``."""
        durations, acc = dimt.merge_pieces(self.dur, self.acc, self.T)
        return Plan.from_controls(t0, self.q0, self.v0, durations, acc)


def segment(q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, v1: np.ndarray,
            v_max: np.ndarray, a_max: np.ndarray) -> Segment | None:
    """The time-optimal DIMT segment between two states (None if they coincide)."""
    T = float(dimt.sync_time(q0, v0, q1, v1, v_max, a_max))
    if not (T > 0.0 and math.isfinite(T)):
        return None
    dur, acc = dimt_1d.fixed_time_1d(q0, v0, q1, v1, v_max, a_max, T)
    return Segment(np.asarray(q0, float), np.asarray(v0, float), np.asarray(q1, float),
                   np.asarray(v1, float), T, dur, acc)


def segment_free(checker: CollisionChecker, seg: Segment, step: float,
                 a_max: np.ndarray, coarse: bool = True) -> bool:
    """Whether ``seg`` passes a tree edge's test: its sweep and the braking continuation of
    its states every ``step`` (``Δt``) to its end are free with the checker's margin.

    :data:`COARSE` evenly spaced configurations are checked first: most segments that are
    blocked are blocked there, for a fraction of the full test's cost (``coarse=False``:
    already done, by :func:`coarse_free`).
    """
    s = np.linspace(0.0, seg.T, COARSE)[:, None]
    if coarse and np.any(checker.collides(dimt_1d.evaluate_1d(seg.q0, seg.v0, seg.dur,
                                                                seg.acc, s))):
        return False
    v_peak = np.maximum(np.maximum(np.abs(seg.v0), np.abs(seg.v1)),
                        np.abs(seg.v0 + seg.acc[:, 0] * seg.dur[:, 0]))
    dt = float(checker.sweep_step(v_peak))
    s_nodes = np.minimum(step * np.arange(1, max(1, math.ceil(seg.T / step - 1e-9)) + 1), seg.T)
    _, _, checks, s_sweep, j = chunk_states(seg.q0, seg.v0, seg.dur, seg.acc, 0.0, s_nodes, dt,
                                            a_max, seg.q1, seg.v1, seg.T)
    return first_blocked(checker.collides(checks), s_sweep, s_nodes, j) == len(s_nodes)


def segments(q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, v1: np.ndarray,
             v_max: np.ndarray, a_max: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """DIMT segments of ``m`` pairs of states at once (rows of ``(m, n)``, or one ``(n,)``
    state broadcast): ``T (m,)``, ``dur, acc (m, n, 3)``."""
    T = np.atleast_1d(dimt.sync_time(q0, v0, q1, v1, v_max, a_max))
    dur, acc = dimt_1d.fixed_time_1d(q0, v0, q1, v1, v_max, a_max, T[:, None])
    return T, dur, acc


def coarse_free(checker: CollisionChecker, q0: np.ndarray, v0: np.ndarray, T: np.ndarray,
                dur: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """Whether each of ``m`` segments (:func:`segments`) is free at :data:`COARSE` evenly
    spaced configurations: one collision call for all (the first rejection of
    :func:`segment_free`)."""
    m = len(T)
    s = np.linspace(0.0, 1.0, COARSE)[None, :] * T[:, None]  # (m, J)
    q0 = np.broadcast_to(q0, (m, q0.shape[-1]))
    v0 = np.broadcast_to(v0, (m, v0.shape[-1]))
    qs = dimt_1d.evaluate_1d(q0[:, None, :], v0[:, None, :], dur[:, None], acc[:, None],
                             s[..., None])
    return ~np.any(checker.collides(qs.reshape(-1, qs.shape[-1])).reshape(m, COARSE), axis=1)


def join(plan: Plan, t_a: float, t_b: float, seg: Segment) -> Plan:
    """``τ`` until ``t_a``, then ``seg`` (from ``τ(t_a)`` to ``τ(t_b)``), then ``τ`` from
    ``t_b`` on, shifted earlier by what the segment saves."""
    head = plan.truncated(t_a)
    mid = seg.plan(t_a)
    tail = plan.window(t_b, plan.tf).shifted(t_a + seg.T - t_b)
    out = head.then(mid) if head.duration > 0 else mid
    return out.then(tail) if tail.duration > 0 else out


@dataclass(frozen=True)
class Shortcutter:
    """Shortcuts of plans against ``checker`` under ``v_max, a_max`` (``step``: ``Δt``),
    counted in ``stats``."""

    checker: CollisionChecker
    v_max: np.ndarray
    a_max: np.ndarray
    step: float
    stats: RRTStats

    def refine(self, plan: Plan, t_from: float, tries: int, rng: np.random.Generator) -> Plan:
        """``τ`` with up to ``tries`` shortcuts tried after ``t_from`` (τ unchanged before it).

        Each try draws ``t_a`` uniform in ``[t_from, t_f)`` and ``t_b`` uniform in
        ``(t_a, t_f]`` (``t_f`` itself for a share :data:`GOAL_SHARE`: the goal), and takes the
        DIMT segment ``τ(t_a) → τ(t_b)`` when it saves time and is free.
        """
        cur = plan
        for _ in range(max(0, tries)):
            t0, tf = max(t_from, cur.t0), cur.tf
            if tf - t0 <= MIN_GAIN:
                break
            t_a = float(rng.uniform(t0, tf))
            t_b = tf if rng.random() < GOAL_SHARE else float(rng.uniform(t_a, tf))
            got = self.try_pair(cur, t_a, t_b)
            if got is not None:
                cur = got
        return cur

    def try_pair(self, plan: Plan, t_a: float, t_b: float) -> Plan | None:
        """``τ`` with ``τ(t_a) → τ(t_b)`` joined directly, if that saves time and is free."""
        self.stats.shortcuts_tried += 1
        if not t_b - t_a > MIN_GAIN:
            return None
        qa, va, _ = plan.state(np.array(t_a))
        qb, vb, _ = plan.state(np.array(t_b))
        if t_b >= plan.tf:
            vb = np.zeros_like(vb)  # (the end: at rest exactly)
        seg = segment(qa, va, qb, vb, self.v_max, self.a_max)
        if seg is None or not seg.T < t_b - t_a - MIN_GAIN:
            return None
        if not segment_free(self.checker, seg, self.step, self.a_max):
            return None
        self.stats.shortcuts_taken += 1
        return join(plan, t_a, t_b, seg)
