"""Compiled inner loops of one DIMT-RRT extension (Algorithm 1, lines 7–8).

An extension follows the DIMT path from ``x_nearest`` toward ``x_rand``: per dimension the
three-piece profile of :func:`core.planner.dimt_1d.fixed_time_1d` (accelerate, coast,
decelerate) of the synchronized duration ``T``. For a chunk of new nodes (offsets ``s_k`` along
it, ``Δt`` apart) :func:`chunk_states` gives in one call the nodes' states and every
configuration line 8 must check: the edge sweep from the previous node, at most ``δt`` apart,
and each node's maximum-braking continuation ``β(x_new)`` to rest, ``δt`` apart;
:func:`first_blocked` reads the collision flags of those back as the first node in inevitable
collision.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from core.model.jit import R1, R2, njit
from core.model.trajectory import brake_position
from core.planner.dimt_1d import profile_state_1d

_F2 = numba.float64[:, :]


@njit(numba.types.Tuple((_F2, _F2, _F2, numba.float64[:], numba.int64))(
    R1, R1, R2, R2, numba.float64, R1, numba.float64, R1, R1, R1, numba.float64))
def chunk_states(p0, v0, dur, acc, s_from, s_nodes, dt, a_max, q_end, v_end, t_end):
    """States of a chunk of nodes and the configurations to check for it.

    ``p0, v0 (n,)``, ``dur, acc (n, 3)``: the path; nodes at offsets ``s_nodes (k,)``
    (a node at ``s >= t_end`` lands exactly on ``(q_end, v_end)``, i.e. ``x_rand``); the sweep
    covers ``[s_from, s_k]`` in equal steps of at most ``dt`` (both ends included); braking
    from every node at ``j`` offsets spread over ``[0, max |q̇|/a]`` at most ``dt`` apart.

    Returns ``(q_nodes, v_nodes, checks, s_sweep, j)``: ``checks`` is the sweep's
    ``len(s_sweep)`` configurations, then node 0's ``j`` braking ones, node 1's, ...
    """
    n, k = p0.shape[0], s_nodes.shape[0]
    qn, vn = np.empty((k, n)), np.empty((k, n))
    stop = 0.0
    for i in range(k):
        for d in range(n):
            if s_nodes[i] >= t_end:
                qn[i, d], vn[i, d] = q_end[d], v_end[d]
            else:
                qn[i, d], vn[i, d] = profile_state_1d(p0[d], v0[d], dur[d, 0], dur[d, 1],
                                                      dur[d, 2], acc[d, 0], acc[d, 2],
                                                      s_nodes[i])
            stop = max(stop, abs(vn[i, d]) / a_max[d])
    span = s_nodes[k - 1] - s_from
    count = max(1, int(math.ceil(span / dt))) if span > 0.0 else 0
    ns = count + 1
    j = max(2, int(math.ceil(stop / dt)) + 1) if stop > 0.0 else 0
    checks = np.empty((ns + k * j, n))
    ss = np.empty(ns)
    for i in range(ns):
        s = s_from + span * i / count if count else s_from
        ss[i] = s
        for d in range(n):
            checks[i, d] = profile_state_1d(p0[d], v0[d], dur[d, 0], dur[d, 1], dur[d, 2],
                                            acc[d, 0], acc[d, 2], s)[0]
    for i in range(k):
        for jj in range(j):
            s = stop * jj / (j - 1)
            for d in range(n):
                checks[ns + i * j + jj, d] = brake_position(qn[i, d], vn[i, d], a_max[d], s)
    return qn, vn, checks, ss, j


@njit(numba.int64(numba.types.Array(numba.boolean, 1, "A", readonly=True), R1, R1,
                  numba.int64))
def first_blocked(hits, s_sweep, s_nodes, j):
    """Index of the first node of the chunk in inevitable collision (``k`` if none).

    A node is blocked when the sweep hits at or before it (the edge into it collides) or
    when its braking continuation hits (``hits`` as laid out by :func:`chunk_states`).
    """
    k, ns = s_nodes.shape[0], s_sweep.shape[0]
    first = k
    for i in range(ns):
        if hits[i]:
            first = 0
            while first < k and s_nodes[first] < s_sweep[i]:
                first += 1
            break
    for i in range(min(first, k) if j else 0):
        for jj in range(j):
            if hits[ns + i * j + jj]:
                return i
    return first
