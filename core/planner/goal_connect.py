"""The goal sample once a tree has a solution: connect the most promising nodes to ``x_f``.

Once an extension reached ``x_f``, the goal is a node of the tree: every later goal sample
finds that node as its DIMT-nearest at time 0 and the extension has nothing to steer, so a
plain DIMT-RRT yields at most one solution through the goal sample (issue 22). Here a goal
sample drawn after the first solution instead tries the nodes of least
``f = cost(v) + DIMT(v, x_f)`` (cost-to-come plus the exact, admissible cost-to-go) that could
still beat the best plan, each by its direct DIMT segment to ``x_f``, accepted by a tree edge's
test (:func:`core.planner.shortcut.segment_free`). A node is tried once (the tree's knowledge
does not change under it: new obstacles re-root the tree), so later goal samples reach nodes
added since. The solution is the node's chain from the root followed by that segment; the goal
itself is not added as a node, so the tree never stalls on it.

``DIMT(v, x_f)`` of every node is computed once (the nodes only ever append until the tree
is re-rooted) in one compiled call for the nodes added since the last goal sample.
"""

from __future__ import annotations

import numpy as np

from core.model.collision import CollisionChecker
from core.model.trajectory import Plan
from core.planner import dimt
from core.planner.rrt_settings import RRTStats
from core.planner.shortcut import MIN_GAIN, Segment, coarse_free, segment_free, segments
from core.planner.tree import Tree

#: Nodes tried per goal sample at most (the least ``f`` first).
TRIES = 16


class GoalConnect:
    """Goal connections of one tree under ``v_max, a_max`` toward ``x_f = (goal_q, 0)``."""

    def __init__(self, tree: Tree, v_max: np.ndarray, a_max: np.ndarray, goal_q: np.ndarray,
                 step: float, tolerance: float, stats: RRTStats) -> None:
        self.tree, self.v_max, self.a_max, self.step = tree, v_max, a_max, step
        self.goal_q, self.goal_v = goal_q, np.zeros_like(goal_q)
        self.tolerance, self.stats = tolerance, stats
        self.h = np.zeros(tree.cap)  # DIMT(v, x_f) of the first ``known`` nodes
        self.tried = np.zeros(tree.cap, dtype=bool)
        self.known = 0

    def forget(self) -> None:
        """The tree was re-rooted or dropped: nothing known of its nodes."""
        self.known = 0

    def cost_to_go(self) -> np.ndarray:
        """``DIMT(v, x_f)`` of every node of the tree (computed for the new ones)."""
        tree, n = self.tree, self.tree.size
        if n < self.known:
            self.known = 0  # (the tree was re-rooted without a word: start over)
        if n > self.known:
            k = slice(self.known, n)
            self.h[k] = dimt.sync_time(tree.q[k], tree.v[k], self.goal_q, self.goal_v,
                                       self.v_max, self.a_max)
            self.tried[k] = False
            self.known = n
        return self.h[:n]

    def cheapest_at_goal(self) -> int:
        """The node at ``x_f`` of least cost (-1: none)."""
        h = self.cost_to_go()
        at = np.flatnonzero(h <= self.tolerance)
        return int(at[np.argmin(self.tree.cost[at])]) if len(at) else -1

    def attempt(self, checker: CollisionChecker, limit: float) -> Plan | None:
        """Try the untried nodes of least ``f`` below ``limit`` (up to :data:`TRIES`) by their
        direct segment to ``x_f``; the first free one's plan, if any."""
        tree = self.tree
        h = self.cost_to_go()
        n = len(h)
        f = tree.cost[:n] + h
        at_goal = h <= self.tolerance
        open_ = np.flatnonzero(~self.tried[:n] & ~at_goal & (f < limit - MIN_GAIN))
        if len(open_) == 0:
            return None
        order = open_[np.argsort(f[open_], kind="stable")[:TRIES]]
        self.tried[order] = True
        self.stats.goal_tries += len(order)
        q0, v0 = tree.q[order], tree.v[order]
        goal_q = np.broadcast_to(self.goal_q, q0.shape)
        goal_v = np.broadcast_to(self.goal_v, q0.shape)
        T, dur, acc = segments(q0, v0, goal_q, goal_v, self.v_max, self.a_max)
        ok = coarse_free(checker, q0, v0, T, dur, acc) & (T > 0)  # (all in one call)
        for i in np.flatnonzero(ok).tolist():
            node = int(order[i])
            seg = Segment(q0[i], v0[i], self.goal_q, self.goal_v, float(T[i]), dur[i], acc[i])
            if not segment_free(checker, seg, self.step, self.a_max, coarse=False):
                continue
            prior = tree.best
            head = tree.solution(node) if node > 0 else Plan.rest(tree.root_t, tree.q[0])
            tree.best = prior
            plan = head.then(seg.plan(head.tf)) if head.duration > 0 else seg.plan(tree.root_t)
            if plan.duration < limit - MIN_GAIN:
                self.stats.goal_joins += 1
                return plan
        return None
