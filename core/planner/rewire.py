"""Choose-parent and rewiring: the DIMT-RRT made a kinodynamic RRT* (issue 22, item 2).

Webb and van den Berg's kinodynamic RRT* needs an exact steering function between any two
states and the cost it gives: DIMT is exactly that for the double integrators here (the
time-optimal trajectory, in closed form), and the cost is time, so a node's cost is its time
from the root and an edge's cost its DIMT time. After an extension adds nodes, its last node
``x_new``

1. **chooses its parent**: among the ``k`` nodes of least ``cost(u) + DIMT(u, x_new)``, the
   first whose direct DIMT segment to ``x_new`` is free (a tree edge's test:
   :func:`core.planner.shortcut.segment_free`) becomes its parent if that is cheaper;
2. **rewires**: each of the ``k`` nodes ``w`` nearest from ``x_new`` in DIMT time that would be
   cheaper through it, ``cost(x_new) + DIMT(x_new, w) < cost(w)``, and is not on ``x_new``'s
   own chain (which would close a cycle), takes ``x_new`` as its parent when that segment is
   free; ``w``'s subtree gets cheaper by the same amount (its edges start from ``w``'s state,
   which does not change).

``k = ⌈e (1 + 1/d) ln n⌉`` for ``n`` nodes of a ``d = 2·dim q`` dimensional state space, the
k-nearest RRT* rule of Karaman and Frazzoli (asymptotic optimality for any ``k`` above it).
The alternatives were AO-RRT (no rewiring: a tree in the state-cost space, re-grown to
converge: it repeats our fresh-tree restarts) and SST (sparse, prunes dominated nodes, but
needs a witness set and drops the exact steering we have); RRT* uses the exact steering at
every connection, so it is the one that gains most from it (docs/planner.md).

It runs once the tree has a bound to beat (a solution, or the committed plan's cost in a
round): before, it would only slow the search for a first plan (``DimtRRT._batch``).

Deterministic: candidates are ranked by stable sorts of exact numbers; nothing random.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from core.model.collision import CollisionChecker
from core.planner import dimt
from core.planner.rrt_settings import RRTStats
from core.planner.shortcut import MIN_GAIN, Segment, coarse_free, segment_free, segments
from core.planner.tree import Path, Tree


def near_count(n: int, dim: int) -> int:
    """``k = ⌈e (1 + 1/d) ln n⌉`` neighbours for ``n`` nodes, ``d = 2·dim`` (state dims)."""
    d = 2 * dim
    return max(1, math.ceil(math.e * (1.0 + 1.0 / d) * math.log(max(n, 2))))


class Rewirer:
    """Choose-parent and rewiring of one tree under ``v_max, a_max`` (``step``: ``Δt``)."""

    def __init__(self, tree: Tree, v_max: np.ndarray, a_max: np.ndarray, step: float,
                 stats: RRTStats) -> None:
        self.tree, self.v_max, self.a_max, self.step, self.stats = tree, v_max, a_max, step, stats

    def improve(self, checker: CollisionChecker, k: int) -> bool:
        """Choose-parent for node ``k`` (the newest node), then rewire through it; whether
        any cost changed."""
        tree = self.tree
        n = tree.size
        if k <= 0 or n < 3:
            return False
        m = near_count(n, tree.q.shape[1])
        q, v = tree.q[k], tree.v[k]
        changed = False
        t_in = dimt.sync_time(tree.q[:n], tree.v[:n], q, v, self.v_max, self.a_max)
        f_in = tree.cost[:n] + t_in
        f_in[k] = math.inf
        f_in[int(tree.parent[k])] = math.inf  # (its parent now: nothing to gain)
        cand = [u for u in self._best(f_in, m) if f_in[u] < tree.cost[k] - MIN_GAIN]
        for u, seg in self._free(checker, cand, into=k):
            tree.reparent(k, u, self._path(checker, u, seg))
            self.stats.parents_chosen += 1
            changed = True
            break  # (the cheapest free one)
        t_out = dimt.sync_time(q, v, tree.q[:n], tree.v[:n], self.v_max, self.a_max)
        gain = tree.cost[:n] - (tree.cost[k] + t_out)
        near = np.where(tree.ancestors(k) | (gain <= MIN_GAIN), math.inf, t_out)
        cand = [w for w in self._best(near, m) if math.isfinite(near[w])]
        for w, seg in self._free(checker, cand, out_of=k):
            if tree.cost[w] - (tree.cost[k] + seg.T) > MIN_GAIN:  # (a subtree rewired
                tree.reparent(w, k, self._path(checker, k, seg))  # before it: cheaper)
                self.stats.rewired += 1
                changed = True
        return changed

    @staticmethod
    def _best(score: np.ndarray, m: int) -> list[int]:
        """The ``m`` indices of least ``score``, least first (ties: the lower index)."""
        if len(score) > m:
            idx = np.argpartition(score, m - 1)[:m]
            idx = idx[np.lexsort((idx, score[idx]))]
        else:
            idx = np.lexsort((np.arange(len(score)), score))
        return [int(i) for i in idx]

    def _free(self, checker: CollisionChecker, nodes: list[int], *, into: int = -1,
              out_of: int = -1) -> Iterator[tuple[int, Segment]]:
        """The free segments from each of ``nodes`` into node ``into`` (or out of node
        ``out_of`` to each), in the order given: all screened at a few configurations in one
        collision call (:func:`core.planner.shortcut.coarse_free`), then each survivor
        checked as a tree edge, lazily."""
        if not nodes:
            return
        tree, idx = self.tree, np.asarray(nodes)
        if into >= 0:
            q0, v0, q1, v1 = tree.q[idx], tree.v[idx], tree.q[into], tree.v[into]
        else:
            q0, v0, q1, v1 = tree.q[out_of], tree.v[out_of], tree.q[idx], tree.v[idx]
        shape = (len(nodes), tree.q.shape[1])
        q0, v0, q1, v1 = (np.broadcast_to(x, shape) for x in (q0, v0, q1, v1))
        T, dur, acc = segments(q0, v0, q1, v1, self.v_max, self.a_max)
        ok = coarse_free(checker, q0, v0, T, dur, acc) & (T > 0)
        self.stats.rewire_checks += len(nodes)
        for i in np.flatnonzero(ok).tolist():
            seg = Segment(q0[i], v0[i], q1[i], v1[i], float(T[i]), dur[i], acc[i])
            if segment_free(checker, seg, self.step, self.a_max, coarse=False):
                yield nodes[i], seg

    def _path(self, checker: CollisionChecker, parent: int, seg: Segment) -> Path:
        """``seg`` as the tree's edge path from node ``parent``."""
        v_peak = np.maximum(np.maximum(np.abs(seg.v0), np.abs(seg.v1)),
                            np.abs(seg.v0 + seg.acc[:, 0] * seg.dur[:, 0]))
        return Path(parent, float(self.tree.cost[parent]), seg.q0.copy(), seg.v0.copy(),
                    seg.dur, seg.acc, seg.T, float(checker.sweep_step(v_peak)), seg.q1.copy(),
                    seg.v1.copy())
