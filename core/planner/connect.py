"""Bidirectional search: a goal-rooted tree grown in reversed time, joined exactly by DIMT.

Exact DIMT connects any two states, so a second tree can grow from the goal ``x_f = (q_f, 0)``
and be joined to the start tree wherever an extension of the start tree reaches one of its
states exactly. The goal tree is an ordinary DIMT-RRT tree of the *time-reversed* problem: a
trajectory ``x(t)`` from ``(q_a, v_a)`` to ``(q_b, v_b)`` run backward is a trajectory from
``(q_b, −v_b)`` to ``(q_a, −v_a)`` under the same limits (the double integrator is reversible:
positions the same, velocities negated, accelerations the same, pieces in reverse order), and
the shape sweeps the same configurations either way, so the same collision checks hold. A node
``(q, w)`` of the goal tree at cost ``c`` is a state ``(q, −w)`` from which the goal is reached
in ``c`` (the reversed chain to its root).

The start tree draws a share ``connect_bias`` of its samples from the goal tree's nodes,
reversed (:meth:`GoalTree.target`); when an extension reaches such a state exactly, the start
chain and the reversed goal chain form ``τ*`` (:meth:`GoalTree.join`). The goal tree's own
goal is the start tree's root: if that root is at rest, a goal-tree extension that reaches it
is a whole solution too. Pruning in the goal tree uses the same bound ``cost(τ)``: the
remaining time from ``(q, w)`` to the start at rest is ``DIMT((q, w), (q_0, 0))`` by the same
symmetry. Nothing here is random outside the goal tree's own stream, so a tree still depends
only on its root, knowledge, seed and budget.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from core.model.collision import CollisionChecker
from core.model.trajectory import Plan
from core.planner.extender import Extender
from core.planner.nearest import Nearest
from core.planner.rrt_settings import RRTSettings, RRTStats
from core.planner.sampler import Sampler
from core.planner.tree import Tree


def reversed_controls(plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """The durations and accelerations of ``plan`` run backward in time."""
    return np.diff(plan.t)[::-1], plan.a[::-1]


class GoalTree:
    """The goal-rooted tree of one start tree: its parts, rooted at ``(q_f, 0)``."""

    def __init__(self, checker: CollisionChecker, v_max: np.ndarray, a_max: np.ndarray,
                 goal_q: np.ndarray, settings: RRTSettings, seed: int | Sequence[int]) -> None:
        self.goal_q = goal_q
        self.stats = RRTStats()
        nc = checker.shape.n_c
        self.tree = Tree(len(goal_q), settings.max_nodes, (nc, nc + 1))
        # its goal is the start tree's root, set by root()
        self.sampler = Sampler(checker, v_max, goal_q.copy(), settings, self.stats, seed)
        self.nearest = Nearest(self.tree, v_max, a_max)
        self.extender = Extender(self.tree, self.nearest, checker, v_max, a_max, goal_q.copy(),
                                 settings, self.stats)
        self.reach_root = False  # the start root is at rest: reaching it solves the problem

    def root(self, q_root: np.ndarray, v_root: np.ndarray) -> None:
        """A fresh goal tree whose own goal is the start tree's root ``(q_root, v_root)``."""
        self.tree.root(0.0, self.goal_q, np.zeros_like(self.goal_q))
        self.sampler.goal_q = self.extender.goal_q = np.asarray(q_root, float).copy()
        self.reach_root = not np.any(v_root)

    def set_checker(self, checker: CollisionChecker) -> None:
        self.sampler.set_checker(checker)
        self.extender.checker = checker
        if self.tree.size:
            self.tree.root(0.0, self.goal_q, np.zeros_like(self.goal_q))

    def reseed(self, seed: int | Sequence[int]) -> None:
        self.sampler.reseed(seed)

    def grow(self, k: int, limit: float) -> Plan | None:
        """One batch of ``k`` samples of the goal tree; a reversed goal-tree solution (the
        backward chain reached the start root at rest) as a plan from the root's time 0."""
        found = None
        samples = [self.sampler.sample() for _ in range(k)]
        self.stats.iterations += k
        rejected = self.stats.rejected
        for q, v, known in self.extender.screen(samples):
            best = self.tree.best
            bound = min(limit, best.duration) if best is not None else limit
            plan = self.extender.extend(q, v, bound, known)
            if plan is not None and self.reach_root:
                found = plan
        self.tree.relax_domains(self.stats.rejected - rejected, k,
                                self.extender.settings.domain_growth)
        return found

    def target(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, int] | None:
        """A goal-tree node, as the forward state ``(q, −w)`` to steer to, and its index
        (None while the tree is bare)."""
        n = self.tree.size
        if n <= 1:
            return None
        k = int(rng.integers(1, n))
        return self.tree.q[k].copy(), -self.tree.v[k], k

    def join(self, head: Plan, node: int) -> Plan:
        """``head`` (root to the state of goal-tree ``node``, reversed) followed by the reversed
        chain from ``node`` to the goal: ``τ*`` from the root to ``x_f``."""
        back = self.tree.solution(node)
        self.tree.best = None  # (solution() keeps it as the goal tree's own best)
        d_back, a_back = reversed_controls(back)
        return Plan.from_controls(head.t0, head.q[0], head.v[0],
                                  np.concatenate([np.diff(head.t), d_back]),
                                  np.concatenate([head.a, a_back])).compact()

    def reversed_solution(self, back: Plan, t_root: float, q_root: np.ndarray) -> Plan:
        """A goal-tree solution (goal to the root at rest) run forward from ``t_root``."""
        d, a = reversed_controls(back)
        return Plan.from_controls(t_root, q_root, np.zeros_like(q_root), d, a).compact()
