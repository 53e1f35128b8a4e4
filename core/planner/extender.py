"""The DIMT-RRT's extension (lines 6–19 of Algorithm 1): steer, check, prune, add.

From ``x_nearest`` the extension follows the exact time-optimal DIMT path toward ``x_rand``
in steps of ``Δt`` (``sat`` repeated), each new node kept only if

* the swept edge into it and its maximum-braking continuation are free (no inevitable
  collision: a node the shape can always stop from);
* it could still improve the committed plan: ``cost(x_new) + DIMT(x_new, x_f) < cost(τ)``.

Nodes are checked in chunks, each in one collision call (:mod:`core.planner.rrt_kernels`); a
batch of samples is first screened together on its first ``Δt`` (:meth:`Extender.screen`),
since most samples of a cluttered map fail there. A node an extension was blocked from gets a
dynamic domain of ``domain·Δt``: it stops drawing samples from beyond the obstacle it faces.
"""

from __future__ import annotations

import math

import numpy as np

from core.model.collision import CollisionChecker
from core.model.trajectory import Plan
from core.planner import dimt, dimt_1d
from core.planner.nearest import Known, Nearest
from core.planner.rrt_kernels import chunk_states, first_blocked
from core.planner.rrt_settings import RRTSettings, RRTStats
from core.planner.tree import Path, Tree

#: A sample ``(q, v, is_goal)`` of :class:`core.planner.sampler.Sampler`.
Sample = tuple[np.ndarray, np.ndarray, bool]


class Extender:
    """Extensions of one tree toward samples, against ``checker`` under ``v_max, a_max``."""

    def __init__(self, tree: Tree, nearest: Nearest, checker: CollisionChecker,
                 v_max: np.ndarray, a_max: np.ndarray, goal_q: np.ndarray,
                 settings: RRTSettings, stats: RRTStats) -> None:
        self.tree, self.nearest, self.checker = tree, nearest, checker
        self.v_max, self.a_max = v_max, a_max
        self.goal_q, self.goal_v = goal_q, np.zeros_like(goal_q)
        self.settings, self.stats = settings, stats
        self.radius = settings.domain * settings.step  # a blocked node's dynamic domain

    def steer(self, near: int, q1: np.ndarray, v1: np.ndarray) -> Path | None:
        """The DIMT trajectory from node ``near`` to ``(q1, v1)`` (None if they coincide).

        ``sat`` of Algorithm 1 is its first Δt; repeating ``sat`` from each ``x_new`` follows
        consecutive Δt windows of it, which is how the extension uses it (in chunks).
        """
        tree = self.tree
        q0, v0 = tree.q[near].copy(), tree.v[near].copy()
        T = float(dimt.sync_time(q0, v0, q1, v1, self.v_max, self.a_max))
        if not T > 0.0:
            return None
        dur, acc = dimt_1d.fixed_time_1d(q0, v0, q1, v1, self.v_max, self.a_max, T)
        # |q̇| per dimension peaks at a piece boundary (velocity is linear on each piece)
        v_peak = np.maximum(np.maximum(np.abs(v0), np.abs(v1)), np.abs(v0 + acc[:, 0] * dur[:, 0]))
        return Path(near, float(tree.cost[near]), q0, v0, dur, acc, T,
                    float(self.checker.sweep_step(v_peak)), q1, v1)

    def screen(self, samples: list[Sample]) -> list[tuple[np.ndarray, np.ndarray, Known | None]]:
        """Drop the samples whose first Δt of extension from their nearest node collides.

        Lines 5–8 for a batch of samples in a few vectorized calls (nearest by DIMT, the
        per-dimension DIMT profiles, one sweep). The survivors run the full extension, which
        re-does these lines with the tree as it is then (nodes added by earlier samples of
        the batch included). Each survivor ``(q, v, known)`` carries its nearest node among
        the nodes screened (:data:`core.planner.nearest.Known`; None for a batch of one).
        """
        if len(samples) <= 1:
            return [(q, v, None) for q, v, _ in samples]
        tree = self.tree
        qr = np.array([s[0] for s in samples])
        vr = np.array([s[1] for s in samples])
        n = tree.size
        near, t_near = self.nearest.batch(qr, vr)
        seen = near >= 0  # in some node's dynamic domain
        near = np.where(seen, near, 0)
        t_near = np.where(seen, t_near, 0.0)
        q0, v0 = tree.q[near], tree.v[near]
        dur3, acc3 = dimt_1d.fixed_time_1d(q0, v0, qr, vr, self.v_max, self.a_max,
                                           t_near[:, None])
        step = self.settings.step
        horizon = np.minimum(t_near, step)
        dt = float(self.checker.sweep_step(self.v_max))
        j = max(2, int(np.ceil(step / dt)) + 1)
        s = np.linspace(0.0, 1.0, j)[None, :] * horizon[:, None]  # (B, J)
        qs = dimt_1d.evaluate_1d(q0[:, None, :], v0[:, None, :], dur3[:, None], acc3[:, None],
                                 s[..., None])
        hit = self.checker.collides(qs.reshape(-1, qs.shape[-1])).reshape(len(samples), j)
        blocked = np.any(hit, axis=1) & (t_near > 0) & seen
        self.stats.blocked += int(blocked.sum())
        self.stats.rejected += int((~seen).sum())
        tree.domain[near[blocked]] = self.radius
        blocked |= ~seen
        return [(smp[0], smp[1], (int(i), float(t), n))
                for smp, b, i, t in zip(samples, blocked, near, t_near, strict=True) if not b]

    def extend(self, q_rand: np.ndarray, v_rand: np.ndarray, limit: float,
               known: Known | None = None) -> Plan | None:
        """Lines 5–19 for one sample ``x_rand``: ``τ*`` if it reached ``x_f``, else None.

        ``limit`` is ``cost(τ)`` (from the root) that a new node must be able to beat. The
        node the extension was blocked from (the last one it added, or its start) gets its
        dynamic domain.
        """
        near = self.nearest.node(q_rand, v_rand, known)
        if near < 0:
            self.stats.rejected += 1
            return None
        path = self.steer(near, q_rand, v_rand)
        if path is None:
            return None
        plan, last, blocked = self._follow(path, limit)
        if blocked:
            self.tree.domain[last] = self.radius
        return plan

    def _follow(self, path: Path, limit: float) -> tuple[Plan | None, int, bool]:
        """Lines 6–19 along ``path`` from its node to ``x_rand``, in chunks of nodes.

        Each chunk of up to ``chunk`` new nodes ``Δt`` apart (2, then 4, then 8: most
        extensions are blocked early) is checked in one collision call
        (:func:`core.planner.rrt_kernels.chunk_states`: the edge sweep and every node's braking
        continuation), pruned by ``cost(x_new) + DIMT(x_new, x_f) >= cost(τ)`` (line 11) and
        added. Returns ``(τ*, last, blocked)``: the solution if ``x_f`` was reached (else
        None), the last node added (the start node if none), and whether a collision stopped
        the extension.
        """
        tree, st = self.tree, self.settings
        blocked = False
        step, T, near = st.step, path.T, path.node
        s_all = np.minimum(step * np.arange(1, max(1, math.ceil(T / step - 1e-9)) + 1), T)
        c, chunk = 0, 2
        while c < len(s_all):
            s_nodes = s_all[c:c + chunk]
            s_from = max(float(s_nodes[0]) - step, 0.0)
            qn, vn, checks, s_sweep, j = chunk_states(
                path.q0, path.v0, path.dur, path.acc, s_from, s_nodes, path.dt, self.a_max,
                path.q1, path.v1, T)
            self.stats.extensions += len(s_nodes)
            ok = first_blocked(self.checker.collides(checks), s_sweep, s_nodes, j)
            if ok < len(s_nodes):
                self.stats.blocked += 1
                blocked = True
            cost = path.cost0 + s_nodes[:ok]
            if ok and math.isfinite(limit):  # line 11: cannot improve cost(τ)
                t_goal = dimt.sync_time(qn[:ok], vn[:ok], self.goal_q, self.goal_v,
                                        self.v_max, self.a_max)
                over = t_goal + cost >= limit
                if np.any(over):
                    ok = int(np.argmax(over))
                    self.stats.pruned += 1
            tol = st.goal_tolerance
            at_goal = np.flatnonzero(np.all((np.abs(qn[:ok] - self.goal_q) <= tol)
                                            & (np.abs(vn[:ok]) <= tol), axis=1))
            if len(at_goal):
                ok = int(at_goal[0]) + 1
            s_prev = s_all[c - 1] if c else 0.0
            added = tree.add(near, path, qn[:ok], vn[:ok], cost, s_prev, s_nodes[:ok])
            if added < ok:  # the tree is full
                return None, near if added == 0 else tree.size - 1, blocked
            if ok:
                near = tree.size - 1
            if len(at_goal):
                self.stats.solutions += 1
                return tree.solution(near), near, blocked
            if ok < len(s_nodes):
                return None, near, blocked
            c += len(s_nodes)
            chunk = min(2 * chunk, st.chunk)
        return None, near, blocked
