"""Nearest neighbours of the DIMT-RRT (line 5 of Algorithm 1), by exact DIMT time.

``x_nearest = argmin_v DIMT(v, x_rand)`` over the nodes ``v`` whose dynamic domain holds
``x_rand`` (Yershova et al. 2005: ``DIMT(v, x_rand) <= r_v``; a sample in no node's domain is
rejected). DIMT is not a metric, so no spatial index applies; the search is one compiled pass
over the tree that stops each pair as soon as a partial ``max Tminᵢ`` can no longer win, and a
search for a sample already screened against the first nodes only compares the nodes added
since.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from core.model.jit import R1, R2, njit
from core.planner.dimt import sync_pair
from core.planner.dimt_1d import FloatArray, as_float
from core.planner.tree import Tree

_F1 = numba.float64[:]

#: ``(index, DIMT, n)``: the nearest node ``index`` at ``DIMT`` among the first ``n`` nodes.
Known = tuple[int, float, int]


@njit(numba.void(R2, R2, R1, numba.int64, R2, R2, R1, R1, numba.int64[:], _F1))
def _nearest_rows(q, v, radius, start, qs, vs, vmax, amax, idx, t_out):
    n = q.shape[1]
    lo, hi = np.empty(n), np.empty(n)
    has = np.empty(n, np.bool_)
    for b in range(qs.shape[0]):
        best, k = math.inf, -1
        for i in range(start, q.shape[0]):
            t = sync_pair(q[i], v[i], qs[b], vs[b], vmax, amax, lo, hi, has, radius[i], best)
            if t < best:
                best, k = t, i
        idx[b], t_out[b] = k, best


def nearest(q: FloatArray, v: FloatArray, radius: FloatArray, qs: FloatArray, vs: FloatArray,
            v_max: FloatArray, a_max: FloatArray, start: int = 0
            ) -> tuple[NDArray[np.int64], FloatArray]:
    """Nearest node by DIMT for each query: ``argmin_i sync_time(x_i, x_b)`` over the nodes
    ``i >= start`` of ``q, v (m, n)`` with ``sync_time <= radius[i]`` (the first on ties).

    ``qs, vs (B, n)`` queries -> ``(index (B,), time (B,))``; index -1 and time ``inf``
    where no node qualifies. The same times as :func:`core.planner.dimt.sync_time`, computed
    only as far as they can still win (a partial ``max Tminᵢ`` already above the best so far,
    or above the node's radius, ends that pair).
    """
    qs, vs = np.atleast_2d(as_float(qs)), np.atleast_2d(as_float(vs))
    idx, t = np.empty(len(qs), np.int64), np.empty(len(qs))
    _nearest_rows(q, v, radius, start, qs, vs, as_float(v_max), as_float(a_max), idx, t)
    return idx, t


class Nearest:
    """The nearest search over one tree under fixed limits ``v_max, a_max``."""

    def __init__(self, tree: Tree, v_max: np.ndarray, a_max: np.ndarray) -> None:
        self.tree, self.v_max, self.a_max = tree, v_max, a_max

    def batch(self, qs: np.ndarray, vs: np.ndarray) -> tuple[NDArray[np.int64], FloatArray]:
        """Nearest node and its DIMT for each of the samples ``qs, vs (B, n)`` (-1, inf: in
        no node's domain)."""
        t, n = self.tree, self.tree.size
        return nearest(t.q[:n], t.v[:n], t.domain[:n], qs, vs, self.v_max, self.a_max)

    def node(self, q: np.ndarray, v: np.ndarray, known: Known | None = None) -> int:
        """The nearest node to ``(q, v)`` whose dynamic domain holds it (the first such node
        on ties; -1 if there is none).

        ``known``: the nearest among the first ``n`` nodes, already computed (by
        :meth:`batch`); only nodes added since are compared with it, which gives the same node
        as a search over the whole tree (unless that node's domain shrank since: then the
        whole tree is searched again).
        """
        tree = self.tree
        if known is not None and tree.domain[known[0]] < known[1]:
            known = None  # its domain shrank since (an earlier extension failed from it)
        start = 0 if known is None else known[2]
        n = tree.size
        if start >= n:
            return known[0]
        idx, t = nearest(tree.q[:n], tree.v[:n], tree.domain[:n], q, v, self.v_max, self.a_max,
                         start)
        k, t_k = int(idx[0]), float(t[0])
        if known is not None and known[1] <= t_k:
            return known[0]
        return k
