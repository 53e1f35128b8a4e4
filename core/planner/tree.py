"""The DIMT-RRT's tree storage: nodes in preallocated arrays, edges as windows of DIMT paths.

A node is a state ``(q, q̇)``, its cost (time from the root), its parent and its dynamic-domain
radius. Extensions add chains of nodes along one DIMT path (:class:`Path`); each node's edge is
the window ``[s_a, s_b]`` of its path, so a solution ``τ*`` is read back exactly, the windows of
the paths along the chain from the root, without re-steering. Arrays, not node objects: the
nearest search reads the whole tree in one compiled call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.model.trajectory import Plan
from core.planner import dimt


@dataclass(frozen=True, eq=False)
class Path:
    """One extension's DIMT path: from ``node`` (``cost0`` after the root) to ``(q1, v1)``
    in ``T``, per dimension the three pieces ``dur, acc (n, 3)`` of
    :func:`core.planner.dimt_1d.fixed_time_1d`; ``dt`` is its sweep step ``δt`` (from its peak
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


class Tree:
    """Up to ``cap`` nodes of ``n`` dimensions rooted at ``x_init`` at time ``root_t``;
    ``xy`` are the dimensions of the position drawn by :meth:`segments`."""

    def __init__(self, n: int, cap: int, xy: tuple[int, int]) -> None:
        self.cap, self.xy = cap, xy
        self.q = np.zeros((cap, n))
        self.v = np.zeros((cap, n))
        self.cost = np.zeros(cap)
        self.parent = np.full(cap, -1, dtype=np.int64)
        self.domain = np.full(cap, np.inf)  # DIMT radius a node still extends toward
        # edge into each node k: offsets (s_a, s_b) along the DIMT path of extension
        # edge_path[k] (an index into paths), windowed only when a solution is built
        self.edge_path = np.full(cap, -1, dtype=np.int64)
        self.edge_s = np.zeros((cap, 2))
        self.paths: list[Path] = []
        self.size = 0
        self.root_t = 0.0
        self.best: Plan | None = None  # best τ* found from the current root
        self._last_edges = np.zeros((0, 2, 2))  # sample of the last tree that had edges

    def is_root(self, t_root: float, q_root: np.ndarray, v_root: np.ndarray) -> bool:
        """Whether the tree is rooted at ``(q_root, v_root)`` at ``t_root`` already."""
        return (self.size > 0 and t_root == self.root_t and np.array_equal(q_root, self.q[0])
                and np.array_equal(v_root, self.v[0]))

    def root(self, t_root: float, q_root: np.ndarray, v_root: np.ndarray) -> None:
        """Drop every node and root the tree at ``x_init = (q_root, v_root)`` at ``t_root``."""
        self.clear()
        self.root_t = float(t_root)
        self.q[0], self.v[0], self.cost[0], self.parent[0] = q_root, v_root, 0.0, -1
        self.domain[0] = np.inf
        self.paths = []
        self.size = 1

    def clear(self) -> None:
        """Drop the tree (its edges stay shown by :meth:`edge_sample` until new ones grow)."""
        if self.size > 1:
            self._last_edges = self.edge_sample()
        self.size = 0
        self.best = None

    def discard(self) -> None:
        """Drop the tree and its edges (they may cross obstacles learnt since)."""
        self.size = 0
        self.best = None

    def add(self, parent: int, path: Path, q: np.ndarray, v: np.ndarray, cost: np.ndarray,
            s_prev: float, s_nodes: np.ndarray) -> int:
        """Append nodes ``q, v (k, n)`` at offsets ``s_nodes`` of ``path`` in a chain below
        ``parent`` (at ``s_prev``), as many as fit; returns how many were added."""
        k0 = self.size
        k = min(len(q), self.cap - k0)
        if k <= 0:
            return 0
        if not self.paths or self.paths[-1] is not path:
            self.paths.append(path)
        sl = slice(k0, k0 + k)
        self.q[sl], self.v[sl], self.cost[sl] = q[:k], v[:k], cost[:k]
        self.parent[sl] = np.arange(k0 - 1, k0 + k - 1)
        self.parent[k0] = parent
        self.domain[sl] = np.inf
        self.edge_path[sl] = len(self.paths) - 1
        self.edge_s[sl, 1] = s_nodes[:k]
        self.edge_s[k0, 0] = s_prev
        self.edge_s[k0 + 1:k0 + k, 0] = s_nodes[:k - 1]
        self.size += k
        return k

    def reparent(self, k: int, parent: int, path: Path) -> float:
        """Node ``k``'s edge becomes the whole of ``path`` (from ``parent`` to ``k``'s state:
        choose-parent, rewiring); ``k`` and its subtree get cheaper by what it saves, which is
        returned (their edges, windows from their parents' states, are unchanged)."""
        self.paths.append(path)
        self.parent[k] = parent
        self.edge_path[k] = len(self.paths) - 1
        self.edge_s[k] = (0.0, path.T)
        gain = float(self.cost[k] - (self.cost[parent] + path.T))
        n = self.size
        front = np.array([k])
        while len(front):
            self.cost[front] -= gain
            front = np.flatnonzero(np.isin(self.parent[:n], front))
        return gain

    def ancestors(self, k: int) -> np.ndarray:
        """``k`` and the nodes on its chain to the root, as a mask over the nodes."""
        mask = np.zeros(self.size, dtype=bool)
        while k >= 0 and not mask[k]:
            mask[k] = True
            k = int(self.parent[k])
        return mask

    def edge(self, k: int) -> Plan:
        """The edge into node ``k`` as a plan from its parent's time (``k > 0``)."""
        path = self.paths[int(self.edge_path[k])]
        s_a, s_b = self.edge_s[k]
        whole = path.plan(self.root_t)
        e = whole.window(whole.t0 + s_a, whole.t0 + s_b)
        return Plan.from_controls(self.root_t + float(self.cost[self.parent[k]]),
                                  e.q[0], e.v[0], np.diff(e.t), e.a)

    def relax_domains(self, rejected: int, drawn: int, factor: float) -> None:
        """Adaptive dynamic domains: when most of a batch's ``drawn`` samples were
        ``rejected`` (in no node's domain), every shrunk domain grows by ``factor``. A node
        blocked once stays reachable: without this, a root blocked on its first extension,
        with a radius far below the DIMT to almost every sample, never grows again."""
        if drawn and 2 * rejected > drawn:
            d = self.domain[:self.size]
            d[np.isfinite(d)] *= factor

    def solution(self, node: int) -> Plan:
        """τ* from the root to ``node`` (the windows of the DIMT paths along the chain), kept
        as :attr:`best`."""
        chain = []
        while node > 0:
            chain.append(node)
            node = int(self.parent[node])
        chain.reverse()
        plans: dict[int, Plan] = {}
        durations, acc = [], []
        for k in chain:
            i = int(self.edge_path[k])
            if i not in plans:
                plans[i] = self.paths[i].plan(self.root_t)
            s_a, s_b = self.edge_s[k]
            t0 = plans[i].t0
            e = plans[i].window(t0 + s_a, t0 + s_b)
            durations.append(np.diff(e.t))
            acc.append(e.a)
        self.best = Plan.from_controls(self.root_t, self.q[0], self.v[0],
                                       np.concatenate(durations), np.concatenate(acc))
        return self.best

    def segments(self, dims: tuple[int, int] | None = None) -> np.ndarray:
        """Tree edges as straight segments parent → child in the ``dims`` (default ``xy``)
        plane. Shape ``(size − 1, 2, 2)``."""
        n = self.size
        if n <= 1:
            return np.zeros((0, 2, 2))
        dims = self.xy if dims is None else dims
        child = self.q[1:n][:, list(dims)]
        parent = self.q[self.parent[1:n]][:, list(dims)]
        return np.stack([parent, child], 1)

    def edge_sample(self, limit: int = 1500) -> np.ndarray:
        """At most ``limit`` edges (x, y) of the last tree that had any, for reports.

        The current tree's :meth:`segments` (every k-th edge when more), or, when it is still
        bare (just re-rooted, or every extension pruned), a sample of the previous tree that
        had edges, kept when it was dropped. Shape ``(k, 2, 2)``, ``k <= limit``.
        """
        seg = self.segments()
        if len(seg) == 0:
            seg = self._last_edges
        if len(seg) <= limit:
            return seg
        return seg[np.linspace(0, len(seg) - 1, max(limit, 0)).astype(int)]
