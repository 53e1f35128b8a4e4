"""One robot's planning rounds (Algorithm 2, lines 8–11 and 21), pure and deterministic.

A :class:`RoundPlanner` owns a robot's DIMT-RRT tree and its obstacle knowledge ``O``. Round
``r`` starts at the boundary ``t_r``:

- if ``τ`` reaches the goal, the tree is re-rooted at ``τ.next_node(t_r + round + lead)``
  (:func:`core.planner.planning.start_round`), so a ``τ*`` found from there can be spliced in at the
  root time ``t_root``, after the round's end plus the time a plan needs to reach every robot;
- if ``τ`` stops short of the goal (an emergency stop), the tree is rooted at its final rest
  state and kept across rounds until a way to the goal is found: a plan from rest can start at
  any time, so ``τ*`` is shifted to start when it is committed (``τ`` held at rest until then).

The tree then grows ``planner.iterations_per_round`` iterations, a tick's share at a time (in
``lockstep``; in ``realtime`` for wall time). A round is restarted (re-rooted, full budget,
the same seed) when ``τ`` or ``O`` changes mid-round, and every round's random stream is
seeded by ``(seed, round)``: the tree at a round's end depends only on its root, ``O``, the
seed and the budget, never on when a message arrived. :meth:`RoundPlanner.finish` returns the
improvement ``τ_new = τ`` until ``t_switch``, then ``τ*`` (or ``τ`` itself), refined by
shortcuts (:mod:`core.planner.shortcut`), if it is free of every known obstacle and lowers
``cost(τ)``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from core.model.config import Scenario
from core.model.geometry import Obstacle
from core.model.mission import plan_cost
from core.model.trajectory import Plan
from core.planner.knowledge import Knowledge
from core.planner.planning import (
    MIN_IMPROVEMENT,
    refine_tries,
    rrt_settings,
    start_round,
    take_improvement,
)
from core.planner.rrt import DimtRRT

ITERATION_S = 2e-3  # s: the first guess of an iteration's wall time (then measured)
MAX_CALL = 16  # realtime: iterations asked of the tree in one call at most (its batch size)
SHORTCUT_STREAM = 3  # a round's shortcut tries draw from the stream (seed, round, this)


@dataclass(frozen=True)
class Candidate:
    """An improvement ``τ_new`` found in a round, grown on the committed plan ``base``."""

    round: int
    base: object  # the id of the plan it improves (a PlanId; opaque here)
    plan: Plan
    t_switch: float
    cost: float


class RoundPlanner:
    """The tree and knowledge of one robot, grown round by round on the committed ``τ``."""

    def __init__(self, scen: Scenario, seed: int, knowledge: Knowledge | None = None) -> None:
        sc = scen.shape
        self.scen = scen
        self.shape_cfg = sc
        self.seed = seed
        self.knowledge = knowledge or Knowledge(scen)
        self.tree = self._new_tree(seed)
        self.round_s = scen.planner.round
        self.budget = scen.planner.iterations_per_round
        ticks = max(1, round(self.round_s / scen.world.dt))
        self.chunk = max(1, math.ceil(self.budget / ticks))  # iterations per tick
        self.rnd = -1
        self.t_round = 0.0
        self.t_root: float | None = None  # None: nothing to grow this round
        self.persistent = False  # rooted at the rest state that ends an e-stop
        self.base: object = None
        self.left = 0  # iterations left in this round
        self.iterations = 0
        self._bound = math.inf
        self._iteration_s = ITERATION_S  # realtime: wall time per iteration, measured

    def warm_up(self, iterations: int = 16) -> int:
        """Grow a scratch tree from the start ``x_0`` for ``iterations`` (its own random
        stream; my tree, seed and budget are untouched), so the compiled kernels' first calls
        and the first rejection-sampling batch are paid before the mission, not by every robot
        in the mission's first tick window (docs/measured.md, "CPU per tick"). Returns the
        iterations grown."""
        sc = self.shape_cfg
        scratch = self._new_tree([self.seed, 2**32 - 1])
        scratch.reset(0.0, sc.start, np.zeros_like(sc.start))
        scratch.grow(iterations)
        return scratch.stats.iterations

    def _new_tree(self, seed: int | list[int]) -> DimtRRT:
        """A DIMT-RRT tree of the scenario's shape against my current knowledge ``O``."""
        sc = self.shape_cfg
        return DimtRRT(self.knowledge.checker, sc.v_max, sc.a_max, sc.goal,
                       rrt_settings(self.scen), seed=seed)

    def cost(self, plan: Plan) -> float:
        """cost(τ) (infinite when τ stops short of the goal)."""
        return plan_cost(plan, self.shape_cfg)

    # ------------------------------------------------------------------ rounds

    def start(self, plan: Plan, base: object, t_round: float, rnd: int, lead: float) -> None:
        """Start (or restart) round ``rnd``, begun at ``t_round``, on the committed ``τ``.

        A fresh tree every round (seeded by ``(seed, rnd)``), except the persistent tree after
        an e-stop, which is kept while its root (the rest state ending ``τ``) stays the same.
        """
        self.base = base
        if math.isfinite(self.cost(plan)):
            self.persistent = False
            self.tree.clear()
            self.tree.reseed([self.seed, rnd])
            self.t_root = start_round(self.tree, plan, t_round, self.round_s, lead)
            self._bound = plan.tf - self.t_root if self.t_root is not None else 0.0
            self.left = self.budget if self.t_root is not None else 0
        else:
            q_end, _ = plan.end_state()
            if self.tree.size >= self.scen.planner.max_nodes:  # full: it grows no more, so
                self.tree.clear()  # the search restarts (a fresh tree, this round's seed)
            fresh = self.tree.reset(plan.tf, q_end, np.zeros_like(q_end))
            if fresh or not self.persistent:
                self.tree.reseed([self.seed, rnd])
            if fresh or not self.persistent or rnd != self.rnd:
                self.left = self.budget
            self.persistent = True
            self.t_root = plan.tf
            self._bound = math.inf
        self.rnd, self.t_round = rnd, t_round

    def learn(self, seen: Iterable[Obstacle]) -> list[Obstacle]:
        """Add what is new in ``seen`` to ``O``; the tree is dropped (it may cross them)."""
        fresh = self.knowledge.learn(seen)
        if fresh:
            self.tree.set_checker(self.knowledge.checker)  # re-rooted at the same root
            if self.rnd >= 0:  # (before the first round there is no round to restart)
                self.tree.reseed([self.seed, self.rnd])
                self.left = self.budget if self.t_root is not None else 0
        return fresh

    def forget(self, ids: Iterable[int]) -> list[int]:
        """Drop obstacles ``ids`` from ``O`` (found absent); the round restarts as on learning."""
        gone = self.knowledge.forget(ids)
        if gone:
            self.tree.set_checker(self.knowledge.checker)
            if self.rnd >= 0:
                self.tree.reseed([self.seed, self.rnd])
                self.left = self.budget if self.t_root is not None else 0
        return gone

    def grow_chunk(self) -> int:
        """One tick's share of the round's budget (``chunk`` iterations, fewer at the end).

        The budget is always grown in the same sequence of calls (``chunk``, ``chunk``, ...,
        the rest), whatever tick a restart fell on, so the tree does not depend on timing.
        """
        return self.grow(min(self.chunk, self.left))

    def grow_rest(self) -> int:
        """Grow what is left of the round's budget (at its end), chunk by chunk."""
        done = 0
        while self.left > 0 and self.t_root is not None:
            got = self.grow_chunk()
            if got <= 0:
                break
            done += got
        return done

    def grow(self, iterations: int) -> int:
        """Grow the tree by ``iterations`` of the round's budget (fewer if less is left)."""
        if self.t_root is None:
            return 0
        iterations = min(iterations, self.left)
        if iterations <= 0:
            return 0
        return self._grow(iterations)

    def grow_for(self, deadline: float, clock: Callable[[], float] = time.monotonic, *,
                 until: float = math.inf, wall: Callable[[], float] = time.monotonic) -> int:
        """Realtime: grow until ``deadline`` (on ``clock``: the thread's CPU time for a CPU
        budget), and no later than ``until`` on the ``wall`` clock, whatever the round's
        budget says.

        The tree checks a deadline only between batches of samples (``RRTSettings.batch``),
        so one
        call could overrun it by a whole batch (tens of ms on a loaded machine). Each call here
        asks for as many iterations as fit in the time left at the measured time per
        iteration (at least one), so the growth ends within about one iteration of
        ``deadline``.
        """
        done = 0
        while self.t_root is not None:
            now = clock()
            left = deadline - now
            if left <= 0 or wall() >= until:
                break
            k = max(1, min(MAX_CALL, int(left / self._iteration_s)))
            got = self._grow(k)
            if got <= 0:
                break
            done += got
            per = (clock() - now) / got
            self._iteration_s += 0.25 * (per - self._iteration_s)  # a running mean
        return done

    def _grow(self, iterations: int) -> int:
        before = self.tree.stats.iterations
        self.tree.grow(iterations, bound=self._bound)
        done = self.tree.stats.iterations - before
        self.left -= done
        self.iterations += done
        return done

    def finish(self, plan: Plan, t: float, lead: float) -> Candidate | None:
        """End the round at ``t``: ``τ_new`` if the tree or a shortcut improves on ``τ``, else
        None.

        The tree's ``τ*`` spliced into ``τ`` (or ``τ`` itself when the tree found nothing) is
        refined by shortcuts after the switch (:meth:`core.planner.rrt.DimtRRT.refine`:
        ``shortcut_share`` tries per iteration grown this round, from the round's own random
        stream): a round whose tree found nothing still bids a local improvement of ``τ``.

        ``lead``: a plan committed now reaches every robot by ``t + lead``; a persistent
        tree's ``τ*`` (from rest) is shifted to start no earlier than that.
        """
        best = self.tree.best
        if self.t_root is None:
            return None
        tries = refine_tries(self.tree.settings, self.budget - self.left)
        rng = np.random.default_rng([*np.atleast_1d(self.seed).tolist(), max(self.rnd, 0),
                                     SHORTCUT_STREAM])
        if self.persistent:
            if best is None:
                return None
            best = self.tree.refine(best, best.t0, tries, rng)
            t_switch = max(best.t0, t + lead)
            new = plan.held(t_switch).then(best.shifted(t_switch - best.t0))
        else:
            t_switch = self.t_root
            base = take_improvement(self.tree, plan, t_switch) or plan
            new = self.tree.refine(base, t_switch, tries, rng)
        cost = self.cost(new)
        if not cost < self.cost(plan) - MIN_IMPROVEMENT:
            return None
        if not self.knowledge.checker.plan_free(new, t_from=t_switch):
            return None
        return Candidate(self.rnd, self.base, new, t_switch, cost)


def blocked(knowledge: Knowledge, plan: Plan, t: float) -> float | None:
    """The first time from ``t`` at which ``τ`` hits a known obstacle (with the margin)."""
    return knowledge.checker.first_collision(plan, t_from=t)


def estop_switch(t: float, t_hit: float, lead: float, dt: float) -> float:
    """When to start braking: ``t + lead`` (every robot has the plan by then), but no later
    than one tick before the predicted collision at ``t_hit``; never before the next tick."""
    return max(t + dt, min(t + lead, t_hit - dt))
