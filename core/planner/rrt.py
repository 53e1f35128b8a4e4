"""The modified DIMT-RRT (Algorithm 1 of the paper, after Kunz & Stilman's DIMT-RRT).

Line by line, :meth:`DimtRRT.grow` runs::

    1–3   if new x_init: V ← {x_init}, E ← ∅                       (reset)
    4     sample x_rand from Q_free (rejection) or x_f with probability goal_bias
    5     x_nearest ← argmin_v DIMT(v, x_rand) over the nodes v whose dynamic domain holds
          x_rand, DIMT(v, x_rand) <= r_v (r_v = ∞, or domain·Δt once an extension from v was
          blocked; no such v: the sample is dropped)           (one compiled dimt.nearest)
    6–19  repeat: x_new, a_params ← sat(x_nearest, x_rand, X, U, Δt)
              break if x_new is in inevitable collision (the edge, or the maximum-braking
                    continuation of x_new, hits an obstacle / leaves the bounds)
              t_goal ← DIMT(x_new, x_f); break if t_goal + cost(x_new) >= cost(τ)   (prune)
              V ← V ∪ {x_new}, E ← E ∪ {a_params}
              return τ* if x_new reached x_f
              break if x_new reached x_rand; x_nearest ← x_new

``sat`` follows the time-optimal, time-synchronized DIMT trajectory from ``x_nearest`` toward
``x_rand`` for ``Δt`` (or to ``x_rand`` if it is closer): a few constant-acceleration pieces
that respect ``|q̇| <= v_max`` and ``|q̈| <= a_max``. ``cost(x)`` is the time from ``x_init``.
States are ``x = (q, q̇)``; the goal is ``x_f = (q_f, 0)``.

Lines 5–8 are screened for a batch of samples at once (:meth:`DimtRRT._screen`); an
extension checks its new nodes in chunks, each in one collision call
(:mod:`core.planner.rrt_kernels`).

The tree is anytime and resumable: every :meth:`grow` call continues it with an iteration
budget (deterministic for a seed) or a wall-clock deadline, and the bound ``cost(τ)`` tightens
with every solution found, so later solutions only improve.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from core.model.collision import CollisionChecker
from core.model.trajectory import Plan
from core.planner import dimt
from core.planner.rrt_kernels import chunk_states, first_blocked

CHUNK = 8  # nodes checked per vectorized collision call while extending
POOL = 256  # configurations drawn per vectorized rejection-sampling batch
BATCH = 16  # samples screened together (lines 5–8 vectorized over the batch)


@dataclass(frozen=True, eq=False)
class _Path:
    """One extension's DIMT path: from ``node`` (``cost0`` after the root) to ``(q1, v1)``
    in ``T``, per dimension the three pieces ``dur, acc (n, 3)`` of
    :func:`core.planner.dimt.fixed_time_1d`; ``dt`` is its sweep step ``δt`` (from its peak
    speeds)."""

    node: int
    cost0: float
    q0: np.ndarray
    v0: np.ndarray
    dur: np.ndarray
    acc: np.ndarray
    T: float
    dt: float
    q1: np.ndarray
    v1: np.ndarray

    def plan(self, root_t: float) -> Plan:
        """The path as a plan ``τ`` starting at its node's time."""
        durations, acc = dimt.merge_pieces(self.dur, self.acc, self.T)
        return Plan.from_controls(root_t + self.cost0, self.q0, self.v0, durations, acc)


@dataclass(frozen=True)
class RRTSettings:
    step: float  # Δt of sat (s)
    goal_bias: float = 0.05
    max_nodes: int = 20000
    goal_tolerance: float = 1e-6
    velocity_scale: float = 0.25  # sampled q̇ uniform in ±velocity_scale·v_max
    bridge_bias: float = 0.5  # fraction of Q_free samples drawn by the bridge test
    bridge_spread: float = 0.05  # bridge length (std per dimension) / configuration range
    domain: float = 2.0  # dynamic-domain radius after a failed extension, in units of Δt


@dataclass
class RRTStats:
    iterations: int = 0
    extensions: int = 0
    blocked: int = 0
    pruned: int = 0
    solutions: int = 0
    resets: int = 0
    rejected: int = 0  # samples outside every node's dynamic domain
    refills: int = 0  # rejection-sampling batches drawn and checked
    refills_reused: int = 0  # ... taken from the stream's last first batch (_refill)


class DimtRRT:
    """One robot's DIMT-RRT tree for the shared shape-planning problem."""

    def __init__(self, checker: CollisionChecker, v_max, a_max, goal_q, settings: RRTSettings,
                 seed: int = 0) -> None:
        self.checker = checker
        self.v_max = np.asarray(v_max, float)
        self.a_max = np.asarray(a_max, float)
        self.goal_q = np.asarray(goal_q, float)
        self.goal_v = np.zeros_like(self.goal_q)
        self.settings = settings
        self.rng = np.random.default_rng(seed)
        self._stream0 = self.rng.bit_generator.state  # (which stream: its state when seeded)
        self._fresh = True  # no refill yet from this random stream
        # (stream, checker, stream state after it, pool): the first refill of the last stream
        self._first_refill: tuple[dict, CollisionChecker, dict, np.ndarray] | None = None
        self.stats = RRTStats()
        n, cap = len(self.goal_q), settings.max_nodes
        self._q = np.zeros((cap, n))
        self._v = np.zeros((cap, n))
        self._cost = np.zeros(cap)
        self._parent = np.full(cap, -1, dtype=np.int64)
        self._domain = np.full(cap, np.inf)  # DIMT radius a node still extends toward
        # edge into each node k: offsets (s_a, s_b) along the DIMT path of extension
        # _edge_path[k] (an index into _paths), windowed only when a solution is built
        self._edge_path = np.full(cap, -1, dtype=np.int64)
        self._edge_s = np.zeros((cap, 2))
        self._paths: list[_Path] = []
        self.size = 0
        self.root_t = 0.0
        self.best: Plan | None = None  # best τ* found from the current root
        self._radius = settings.domain * settings.step
        self._blocked = False  # the last _follow stopped at a collision
        self._pool: list[np.ndarray] = []
        self._last_edges = np.zeros((0, 2, 2))  # sample of the last tree that had edges

    # ---------- lines 1–3 ----------
    def reset(self, t_root: float, q_root, v_root) -> bool:
        """Re-root the tree at ``x_init = (q_root, v_root)`` at time ``t_root`` if it changed."""
        q_root = np.asarray(q_root, float)
        v_root = np.asarray(v_root, float)
        if (self.size > 0 and t_root == self.root_t and np.array_equal(q_root, self._q[0])
                and np.array_equal(v_root, self._v[0])):
            return False
        if self.size > 1:
            self._last_edges = self.edge_sample()  # what edge_sample() shows if this stays bare
        self.root_t = float(t_root)
        self._q[0], self._v[0], self._cost[0], self._parent[0] = q_root, v_root, 0.0, -1
        self._domain[0] = np.inf
        self._paths = []
        self.size = 1
        self.best = None
        self.stats.resets += 1
        return True

    def clear(self) -> None:
        """Drop the tree; the next :meth:`reset` roots a new one even at the same root."""
        if self.size > 1:
            self._last_edges = self.edge_sample()
        self.size = 0
        self.best = None

    def reseed(self, seed: int | Sequence[int]) -> None:
        """A fresh random stream (a round's tree then depends only on its root and seed)."""
        self.rng = np.random.default_rng(seed)
        self._stream0 = self.rng.bit_generator.state
        self._fresh = True
        self._pool = []

    def set_checker(self, checker: CollisionChecker) -> None:
        """New obstacle knowledge: the old tree may cross them, so it is dropped (re-rooted)."""
        self.checker = checker
        self._pool = []
        if self.size:
            q, v, t = self._q[0].copy(), self._v[0].copy(), self.root_t
            self.size = 0
            self.reset(t, q, v)

    # ---------- line 4 ----------
    def sample(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """``x_rand``: the goal with probability goal_bias, else a free configuration."""
        if self.rng.random() < self.settings.goal_bias:
            return self.goal_q, self.goal_v, True
        if not self._pool:
            self._refill()
        q = self._pool.pop()
        v = self.rng.uniform(-self.v_max, self.v_max) * self.settings.velocity_scale
        return q, v, False

    def _refill(self) -> None:
        """Rejection-sample a batch of free configurations with one vectorized check.

        A fraction ``bridge_bias`` of the batch comes from the bridge test (Hsu et al. 2003):
        free midpoints of two colliding configurations a short distance apart. They are still
        samples of ``Q_free``, concentrated in its narrow passages (a fence exit, say), where
        uniform samples almost never land.

        The first refill of a random stream always starts at the same point of it (after the
        goal-bias draws that precede the first non-goal sample). So when a round restarts on
        a new ``τ`` with the same seed and checker (a plan adopted, an e-stop), that batch and
        the stream's state after it are taken from the last time instead of drawn and checked
        again: the same tree, ~0.4 ms less (paper map) for every robot at once.
        """
        first, self._fresh = self._fresh, False
        memo = self._first_refill
        if first and memo is not None and memo[0] == self._stream0 and memo[1] is self.checker:
            self.rng.bit_generator.state = memo[2]
            self._pool = list(memo[3].copy())
            self.stats.refills_reused += 1
            return
        self.stats.refills += 1
        ch = self.checker
        lo, hi = ch.q_min, ch.q_max
        qs = self.rng.uniform(lo, hi, size=(POOL, len(lo)))
        free = qs[~ch.collides(qs)]
        if len(free) == 0:  # nearly no free space: fall back to raw samples
            free = qs
        want = int(round(self.settings.bridge_bias * len(free)))
        if want:
            spread = self.settings.bridge_spread * (hi - lo)
            q1 = self.rng.uniform(lo, hi, size=(4 * POOL, len(lo)))
            q2 = q1 + self.rng.normal(0.0, 1.0, q1.shape) * spread
            mid = 0.5 * (q1 + q2)
            # q2 only where q1 collides, the midpoint only where both do (same bridges as
            # checking all three: a third fewer checks on a cluttered map)
            pair = np.flatnonzero(ch.collides(q1))
            pair = pair[ch.collides(q2[pair])] if len(pair) else pair
            pair = pair[~ch.collides(mid[pair])] if len(pair) else pair
            bridges = mid[pair[:want]]
            order = self.rng.permutation(len(free))
            free = np.concatenate([free[: len(free) - len(bridges)], bridges])[order]
        pool = free[::-1]
        self._pool = list(pool)
        if first:
            self._first_refill = (self._stream0, ch, self.rng.bit_generator.state, pool.copy())

    # ---------- line 7: sat ----------
    def steer(self, near: int, q1: np.ndarray, v1: np.ndarray) -> _Path | None:
        """The DIMT trajectory from node ``near`` to ``(q1, v1)`` (None if they coincide).

        ``sat`` of Algorithm 1 is its first Δt; repeating ``sat`` from each ``x_new`` follows
        consecutive Δt windows of it, which is how the extension loop uses it (in chunks).
        """
        q0, v0 = self._q[near].copy(), self._v[near].copy()
        T = float(dimt.sync_time(q0, v0, q1, v1, self.v_max, self.a_max))
        if not T > 0.0:
            return None
        dur, acc = dimt.fixed_time_1d(q0, v0, q1, v1, self.v_max, self.a_max, T)
        # |q̇| per dimension peaks at a piece boundary (velocity is linear on each piece)
        v_peak = np.maximum(np.maximum(np.abs(v0), np.abs(v1)), np.abs(v0 + acc[:, 0] * dur[:, 0]))
        return _Path(near, float(self._cost[near]), q0, v0, dur, acc, T,
                     float(self.checker.sweep_step(v_peak)), q1, v1)

    # ---------- the loop ----------
    def grow(self, iterations: int | None = None, *, bound: float = math.inf,
             deadline: float | None = None) -> Plan | None:
        """Run Algorithm 1 for ``iterations`` samples (or until ``deadline``, ``time.monotonic``).

        ``bound`` is ``cost(τ)`` of the committed plan measured from the root. Returns the best
        new ``τ*`` found in this call (starting at the root, ending at rest at ``q_f``), or None.
        """
        if self.size == 0:
            raise RuntimeError("reset() the tree at x_init before growing it")
        found: Plan | None = None
        done = 0
        while (iterations is None or done < iterations) and (
            deadline is None or time.monotonic() < deadline
        ):
            if self.size >= self.settings.max_nodes:
                break
            k = BATCH if iterations is None else min(BATCH, iterations - done)
            done += k
            samples = [self.sample() for _ in range(k)]
            self.stats.iterations += k
            for q_rand, v_rand, is_goal, nearest in self._screen(samples):
                plan = self._extend(q_rand, v_rand, is_goal, bound, nearest)
                if plan is not None:
                    found = plan
        return found

    def _screen(self, samples: list[tuple[np.ndarray, np.ndarray, bool]]):
        """Drop the samples whose first Δt of extension from their nearest node collides.

        Lines 5–8 for a batch of samples in a few vectorized calls (nearest by DIMT, the
        per-dimension DIMT profiles, one sweep). Most samples of a cluttered map fail here;
        the survivors run the full extension loop, which re-does these lines with the tree
        as it is then (nodes added by earlier samples of the batch included). Each survivor
        carries its nearest node among the ``n`` nodes screened, ``(index, DIMT, n)``, so the
        extension only needs the DIMT to the nodes added since (:meth:`_nearest`).
        """
        if len(samples) <= 1:
            return [(*smp, None) for smp in samples]
        qr = np.array([s[0] for s in samples])
        vr = np.array([s[1] for s in samples])
        n = self.size
        near, t_near = dimt.nearest(self._q[:n], self._v[:n], self._domain[:n], qr, vr,
                                    self.v_max, self.a_max)
        seen = near >= 0  # in some node's dynamic domain
        near = np.where(seen, near, 0)
        t_near = np.where(seen, t_near, 0.0)
        q0, v0 = self._q[near], self._v[near]
        dur3, acc3 = dimt.fixed_time_1d(q0, v0, qr, vr, self.v_max, self.a_max,
                                        t_near[:, None])
        horizon = np.minimum(t_near, self.settings.step)
        dt = float(self.checker.sweep_step(self.v_max))
        j = max(2, int(np.ceil(self.settings.step / dt)) + 1)
        s = np.linspace(0.0, 1.0, j)[None, :] * horizon[:, None]  # (B, J)
        qs = dimt.evaluate_1d(q0[:, None, :], v0[:, None, :], dur3[:, None], acc3[:, None],
                              s[..., None])
        hit = self.checker.collides(qs.reshape(-1, qs.shape[-1])).reshape(len(samples), j)
        blocked = np.any(hit, axis=1) & (t_near > 0) & seen
        self.stats.blocked += int(blocked.sum())
        self.stats.rejected += int((~seen).sum())
        self._domain[near[blocked]] = self._radius
        blocked |= ~seen
        return [(*smp, (int(i), float(t), n))
                for smp, b, i, t in zip(samples, blocked, near, t_near, strict=True) if not b]

    def _bound(self, bound: float) -> float:
        return min(bound, self.best.duration) if self.best is not None else bound

    def _nearest(self, q_rand: np.ndarray, v_rand: np.ndarray,
                 known: tuple[int, float, int] | None) -> int:
        """Line 5: ``argmin_v DIMT(v, x_rand)`` over the nodes whose dynamic domain holds
        ``x_rand`` (the first such node on ties; -1 if there is none).

        ``known = (index, DIMT, n)``: the nearest among the first ``n`` nodes, already computed
        (by :meth:`_screen`); only nodes added since are compared with it, which gives the same
        node as a search over the whole tree (unless that node's domain shrank since: then the
        whole tree is searched again).
        """
        if known is not None and self._domain[known[0]] < known[1]:
            known = None  # its domain shrank since (an earlier extension failed from it)
        start = 0 if known is None else known[2]
        n = self.size
        if start >= n:
            return known[0]
        idx, t = dimt.nearest(self._q[:n], self._v[:n], self._domain[:n], q_rand, v_rand,
                              self.v_max, self.a_max, start)
        k, t_k = int(idx[0]), float(t[0])
        if known is not None and known[1] <= t_k:
            return known[0]
        if k < 0:
            self.stats.rejected += 1
            return -1
        return k

    def _extend(self, q_rand: np.ndarray, v_rand: np.ndarray, is_goal: bool,
                bound: float, known: tuple[int, float, int] | None = None) -> Plan | None:
        """Lines 5–19 for one sample ``x_rand``.

        Dynamic domain (Yershova et al. 2005): the node an extension was blocked from (the
        last one it added, or its start) only extends toward samples within ``domain·Δt`` of
        DIMT from then on. Nodes facing an obstacle (the inside of a fence) stop drawing the
        samples beyond it, which go to the nearest node that can still reach them.
        """
        near = self._nearest(q_rand, v_rand, known)
        if near < 0:
            return None
        path = self.steer(near, q_rand, v_rand)
        if path is None:
            return None
        plan, last = self._follow(path, self._bound(bound))
        if self._blocked:
            self._domain[last] = self._radius
        return plan

    def _follow(self, path: _Path, limit: float) -> tuple[Plan | None, int]:
        """Lines 6–19 along ``path`` from its node to ``x_rand``, in chunks of nodes.

        Each chunk of up to :data:`CHUNK` new nodes ``Δt`` apart (2, then 4, then 8: most
        extensions are blocked early) is checked in one collision call
        (:func:`core.planner.rrt_kernels.chunk_states`: the edge sweep and every node's braking
        continuation), pruned by ``cost(x_new) + DIMT(x_new, x_f) >= cost(τ)`` (line 11) and
        added. Returns ``(τ*, last)``: the solution if ``x_f`` was reached (else None) and the
        last node added (the start node if none).
        """
        self._blocked = False
        step, T, near = self.settings.step, path.T, path.node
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
                self._blocked = True
            cost = path.cost0 + s_nodes[:ok]
            if ok and math.isfinite(limit):  # line 11: cannot improve cost(τ)
                t_goal = dimt.sync_time(qn[:ok], vn[:ok], self.goal_q, self.goal_v,
                                        self.v_max, self.a_max)
                over = t_goal + cost >= limit
                if np.any(over):
                    ok = int(np.argmax(over))
                    self.stats.pruned += 1
            tol = self.settings.goal_tolerance
            at_goal = np.flatnonzero(np.all((np.abs(qn[:ok] - self.goal_q) <= tol)
                                            & (np.abs(vn[:ok]) <= tol), axis=1))
            if len(at_goal):
                ok = int(at_goal[0]) + 1
            s_prev = s_all[c - 1] if c else 0.0
            added = self._add(near, path, qn[:ok], vn[:ok], cost, s_prev, s_nodes[:ok])
            if added < ok:  # the tree is full
                return None, near if added == 0 else self.size - 1
            if ok:
                near = self.size - 1
            if len(at_goal):
                return self._solution(near), near
            if ok < len(s_nodes):
                return None, near
            c += len(s_nodes)
            chunk = min(2 * chunk, CHUNK)
        return None, near

    def _add(self, parent: int, path: _Path, q: np.ndarray, v: np.ndarray, cost: np.ndarray,
             s_prev: float, s_nodes: np.ndarray) -> int:
        """Append nodes ``q, v (k, n)`` in a chain below ``parent`` (as many as fit)."""
        k0 = self.size
        k = min(len(q), self.settings.max_nodes - k0)
        if k <= 0:
            return 0
        if not self._paths or self._paths[-1] is not path:
            self._paths.append(path)
        sl = slice(k0, k0 + k)
        self._q[sl], self._v[sl], self._cost[sl] = q[:k], v[:k], cost[:k]
        self._parent[sl] = np.arange(k0 - 1, k0 + k - 1)
        self._parent[k0] = parent
        self._domain[sl] = np.inf
        self._edge_path[sl] = len(self._paths) - 1
        self._edge_s[sl, 1] = s_nodes[:k]
        self._edge_s[k0, 0] = s_prev
        self._edge_s[k0 + 1:k0 + k, 0] = s_nodes[:k - 1]
        self.size += k
        return k

    def _solution(self, node: int) -> Plan:
        """τ* from the root to ``node``: the windows of the DIMT paths along the chain."""
        chain = []
        while node > 0:
            chain.append(node)
            node = int(self._parent[node])
        chain.reverse()
        plans: dict[int, Plan] = {}
        durations, acc = [], []
        for k in chain:
            i = int(self._edge_path[k])
            if i not in plans:
                plans[i] = self._paths[i].plan(self.root_t)
            s_a, s_b = self._edge_s[k]
            t0 = plans[i].t0
            e = plans[i].window(t0 + s_a, t0 + s_b)
            durations.append(np.diff(e.t))
            acc.append(e.a)
        plan = Plan.from_controls(self.root_t, self._q[0], self._v[0], np.concatenate(durations),
                                  np.concatenate(acc))
        self.best = plan
        self.stats.solutions += 1
        return plan

    # ---------- export ----------
    def segments(self, dims: tuple[int, int] | None = None) -> np.ndarray:
        """Tree edges as straight segments parent → child in the (x, y) plane.

        Shape ``(size − 1, 2, 2)``.
        """
        n = self.size
        if n <= 1:
            return np.zeros((0, 2, 2))
        if dims is None:
            nc = self.checker.shape.n_c
            dims = (nc, nc + 1)
        child = self._q[1:n][:, list(dims)]
        parent = self._q[self._parent[1:n]][:, list(dims)]
        return np.stack([parent, child], 1)

    def edge_sample(self, limit: int = 1500) -> np.ndarray:
        """At most ``limit`` edges (x, y) of the last tree that had any, for reports.

        The current tree's :meth:`segments` (every k-th edge when more), or, when it is still
        bare (just re-rooted, or every extension pruned), a sample of the previous tree that
        had edges, kept at :meth:`reset`. Shape ``(k, 2, 2)``, ``k <= limit``.
        """
        seg = self.segments()
        if len(seg) == 0:
            seg = self._last_edges
        if len(seg) <= limit:
            return seg
        return seg[np.linspace(0, len(seg) - 1, max(limit, 0)).astype(int)]
