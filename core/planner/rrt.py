"""The modified DIMT-RRT (Algorithm 1 of the paper, after Kunz & Stilman's DIMT-RRT).

Line by line, :meth:`DimtRRT.grow` runs::

    1–3   if new x_init: V ← {x_init}, E ← ∅                       (reset)
    4     sample x_rand from Q_free (rejection) or x_f with probability goal_bias
    5     x_nearest ← argmin_v DIMT(v, x_rand) over the nodes v whose dynamic domain holds
          x_rand, DIMT(v, x_rand) <= r_v (r_v = ∞, or domain·Δt once an extension from v was
          blocked; no such v: the sample is dropped)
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

Split as OMPL splits a planner: line 4 is the :mod:`~core.planner.sampler`, line 5 the
:mod:`~core.planner.nearest` search, lines 6–19 the :mod:`~core.planner.extender`, the nodes
live in the :mod:`~core.planner.tree`, and :mod:`~core.planner.termination` ends a call.
:class:`DimtRRT` composes them and is what the rounds use.

The tree is anytime and resumable: every :meth:`DimtRRT.grow` call continues it with an
iteration budget (deterministic for a seed) or a deadline, and the bound ``cost(τ)`` tightens
with every solution found, so later solutions only improve.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from core.model.collision import CollisionChecker
from core.model.trajectory import Plan
from core.planner.connect import GoalTree
from core.planner.extender import Extender
from core.planner.goal_connect import GoalConnect
from core.planner.nearest import Nearest
from core.planner.rewire import Rewirer
from core.planner.rrt_settings import RRTSettings, RRTStats
from core.planner.sampler import Sampler
from core.planner.shortcut import Shortcutter
from core.planner.termination import Termination
from core.planner.tree import Tree

__all__ = ["DimtRRT", "RRTSettings", "RRTStats"]

RESTART_STREAM = 5  # a full tree's restart k draws from the stream (seed, this, k)


class DimtRRT:
    """One robot's DIMT-RRT tree for the shared shape-planning problem."""

    def __init__(self, checker: CollisionChecker, v_max, a_max, goal_q, settings: RRTSettings,
                 seed: int | Sequence[int] = 0) -> None:
        self.v_max = np.asarray(v_max, float)
        self.a_max = np.asarray(a_max, float)
        self.goal_q = np.asarray(goal_q, float)
        self.settings = settings
        self.stats = RRTStats()
        nc = checker.shape.n_c
        self.tree = Tree(len(self.goal_q), settings.max_nodes, (nc, nc + 1))
        self.sampler = Sampler(checker, self.v_max, self.goal_q, settings, self.stats, seed)
        self.nearest = Nearest(self.tree, self.v_max, self.a_max)
        self.extender = Extender(self.tree, self.nearest, checker, self.v_max, self.a_max,
                                 self.goal_q, settings, self.stats)
        self.rewirer = (Rewirer(self.tree, self.v_max, self.a_max, settings.step, self.stats)
                        if settings.rewire else None)
        self.goal_connect = GoalConnect(self.tree, self.v_max, self.a_max, self.goal_q,
                                        settings.step, settings.goal_tolerance, self.stats)
        self.goal_tree = (GoalTree(checker, self.v_max, self.a_max, self.goal_q, settings,
                                   self._goal_seed(seed)) if settings.bidirectional else None)
        self._turn = 0  # batches grown since the root: odd ones grow the goal tree
        self._seed, self._restarts = np.atleast_1d(seed).tolist(), 0  # (restarts of a stream)

    @staticmethod
    def _goal_seed(seed: int | Sequence[int]) -> list[int]:
        """The goal tree's random stream: its own, derived from the start tree's seed."""
        return [*(np.atleast_1d(seed).tolist()), 1]

    @property
    def checker(self) -> CollisionChecker:
        """The obstacle knowledge the tree is grown against."""
        return self.extender.checker

    @property
    def rng(self) -> np.random.Generator:
        """The sampler's random stream."""
        return self.sampler.rng

    @property
    def size(self) -> int:
        return self.tree.size

    @property
    def best(self) -> Plan | None:
        """The best ``τ*`` found from the current root (None before one)."""
        return self.tree.best

    # ---------- lines 1–3 ----------
    def reset(self, t_root: float, q_root, v_root) -> bool:
        """Re-root the tree at ``x_init = (q_root, v_root)`` at time ``t_root`` if it changed."""
        q_root = np.asarray(q_root, float)
        v_root = np.asarray(v_root, float)
        if self.tree.is_root(t_root, q_root, v_root):
            return False
        self.tree.root(t_root, q_root, v_root)
        self.goal_connect.forget()
        if self.goal_tree is not None:
            self.goal_tree.root(q_root, v_root)
        self._turn = 0
        self.stats.resets += 1
        return True

    def clear(self) -> None:
        """Drop the tree; the next :meth:`reset` roots a new one even at the same root."""
        self.tree.clear()
        self.goal_connect.forget()

    def reseed(self, seed: int | Sequence[int]) -> None:
        """A fresh random stream (a round's tree then depends only on its root and seed)."""
        self.sampler.reseed(seed)
        self._seed, self._restarts = np.atleast_1d(seed).tolist(), 0
        if self.goal_tree is not None:
            self.goal_tree.reseed(self._goal_seed(seed))

    def set_checker(self, checker: CollisionChecker) -> None:
        """New obstacle knowledge: the old tree may cross them, so it is dropped (re-rooted)."""
        self.sampler.set_checker(checker)
        self.extender.checker = checker
        if self.goal_tree is not None:
            self.goal_tree.set_checker(checker)
        tree = self.tree
        if tree.size:
            q, v, t = tree.q[0].copy(), tree.v[0].copy(), tree.root_t
            tree.discard()
            self.reset(t, q, v)

    def refine(self, plan: Plan, t_from: float, tries: int,
               rng: np.random.Generator | None = None) -> Plan:
        """``plan`` shortened by up to ``tries`` exact-DIMT shortcuts after ``t_from``, each
        free against my knowledge by a tree edge's test (:mod:`core.planner.shortcut`); the
        pairs tried come from ``rng`` (default: my sampler's stream)."""
        sc = Shortcutter(self.checker, self.v_max, self.a_max, self.settings.step, self.stats)
        return sc.refine(plan, t_from, tries, self.sampler.rng if rng is None else rng)

    def sample(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """Line 4: ``x_rand`` and whether it is the goal."""
        return self.sampler.sample()

    # ---------- the loop ----------
    def grow(self, iterations: int | None = None, *, bound: float = math.inf,
             deadline: float | None = None,
             clock: Callable[[], float] = time.monotonic) -> Plan | None:
        """Run Algorithm 1 for ``iterations`` samples (or until ``clock()`` reaches
        ``deadline``).

        ``bound`` is ``cost(τ)`` of the committed plan measured from the root. Returns the best
        new ``τ*`` found in this call (starting at the root, ending at rest at ``q_f``), or None.
        """
        if self.tree.size == 0:
            raise RuntimeError("reset() the tree at x_init before growing it")
        st = self.settings
        stop = Termination(iterations, deadline, st.max_nodes, st.batch, clock)
        found: Plan | None = None
        while k := stop.next_batch(min(self.tree.size, st.max_nodes - 1)):
            self._room()  # (a full tree restarts: it is no reason to stop)
            self.stats.iterations += k
            self._turn += 1
            plan = self._goal_batch(k, bound) if self._turn % 2 == 0 else self._batch(k, bound)
            if plan is not None:
                found = plan
        return found

    def _room(self) -> None:
        """Restart the tree if it is full (issue 22, item 3): a full tree grows no more, so
        it is re-rooted at its root on the next stream of its seed, its best ``τ*`` kept as
        the bound of the fresh one, and the search goes on."""
        tree = self.tree
        if tree.size >= self.settings.max_nodes:
            best = tree.best
            q, v, t = tree.q[0].copy(), tree.v[0].copy(), tree.root_t
            self.clear()
            self.reset(t, q, v)
            tree.best = best
            self._restarts += 1
            self.stats.restarts += 1
            self.sampler.reseed([*self._seed, RESTART_STREAM, self._restarts])

    def _limit(self, bound: float) -> float:
        best = self.tree.best
        return min(bound, best.duration) if best is not None else bound

    def _batch(self, k: int, bound: float) -> Plan | None:
        """One batch of the start tree: samples, and (bidirectional) goal-tree targets."""
        found = None
        samples, targets = [], []
        rng, gt = self.sampler.rng, self.goal_tree
        for _ in range(k):
            tgt = gt.target(rng) if gt is not None and rng.random() < self.settings.connect_bias \
                else None
            if tgt is None:
                samples.append(self.sampler.sample())
            else:
                targets.append(tgt)
        if self.tree.best is not None:  # the goal is a node: connect the best nodes instead
            goals = sum(1 for s in samples if s[2])
            samples = [s for s in samples if not s[2]]
            for _ in range(goals):
                plan = self.goal_connect.attempt(self.checker, self._limit(bound))
                if plan is not None:
                    found = self._accept(plan, bound) or found
        rejected = self.stats.rejected
        for q_rand, v_rand, known in self.extender.screen(samples):
            size = self.tree.size
            plan = self.extender.extend(q_rand, v_rand, self._limit(bound), known)
            if (self.rewirer is not None and self.tree.size > size
                    and math.isfinite(self._limit(bound))):  # (a bound: there is one to beat)
                plan = self._rewired(bound) or plan
            if plan is not None:
                found = plan
        self.tree.relax_domains(self.stats.rejected - rejected, len(samples),
                                self.settings.domain_growth)
        for q_t, v_t, node in targets:
            plan = self._connect(q_t, v_t, node, bound)
            if plan is not None:
                found = plan
        return found

    def _rewired(self, bound: float) -> Plan | None:
        """Choose-parent and rewiring for the newest node (:mod:`core.planner.rewire`); the
        solution through the cheapest node at ``x_f`` if that got cheaper than the best."""
        assert self.rewirer is not None
        tree = self.tree
        if not self.rewirer.improve(self.checker, tree.size - 1):
            return None
        node = self.goal_connect.cheapest_at_goal()
        best = tree.best
        if node < 0 or (best is not None and not tree.cost[node] < best.duration - 1e-9):
            return None
        plan = tree.solution(node)
        if best is not None:
            self.stats.solutions += 1
        return plan

    def _connect(self, q_t: np.ndarray, v_t: np.ndarray, node: int, bound: float) -> Plan | None:
        """Extend toward the goal-tree ``node``'s state; ``τ*`` if it was reached exactly and
        the joined plan beats the bound."""
        tree, tol = self.tree, self.settings.goal_tolerance
        before = tree.size
        plan = self.extender.extend(q_t, v_t, self._limit(bound), None)
        if plan is not None or tree.size == before:
            return plan
        last = tree.size - 1
        if not (np.all(np.abs(tree.q[last] - q_t) <= tol)
                and np.all(np.abs(tree.v[last] - v_t) <= tol)):
            return None
        prior = tree.best
        head = tree.solution(last)  # (which keeps it as the best: put the prior one back)
        tree.best = prior
        return self._accept(self.goal_tree.join(head, node), bound)

    def _goal_batch(self, k: int, bound: float) -> Plan | None:
        """One batch of the goal tree; a solution if it reached the start root at rest."""
        gt = self.goal_tree
        if gt is None:
            return self._batch(k, bound)
        back = gt.grow(k, self._limit(bound))
        if back is None:
            return None
        gt.tree.best = None
        return self._accept(gt.reversed_solution(back, self.tree.root_t, self.tree.q[0]), bound)

    def _accept(self, plan: Plan, bound: float) -> Plan | None:
        """``plan`` as the tree's best ``τ*`` if it beats the bound and the best so far."""
        if not plan.duration < self._limit(bound):
            return None
        self.tree.best = plan
        self.stats.solutions += 1
        return plan

    # ---------- export ----------
    def segments(self, dims: tuple[int, int] | None = None) -> np.ndarray:
        """Tree edges as straight segments parent → child in the (x, y) plane.

        Shape ``(size − 1, 2, 2)``.
        """
        return self.tree.segments(dims)

    def edge_sample(self, limit: int = 1500) -> np.ndarray:
        """At most ``limit`` edges (x, y) of the last tree that had any, for reports
        (:meth:`core.planner.tree.Tree.edge_sample`)."""
        return self.tree.edge_sample(limit)
