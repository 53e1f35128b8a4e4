"""State sampling for the DIMT-RRT (line 4 of Algorithm 1): ``x_rand`` from ``Q_free × V``.

The goal ``x_f`` with probability ``goal_bias``; else a free configuration from a batch drawn
and collision-checked at once (uniform rejection sampling, a share of it replaced by bridge-test
midpoints that land in narrow passages), with a velocity uniform in a band around rest. Each
sampled position takes the clearest of a few shapes (:mod:`core.planner.shape_choice`), and a
sample in a passage also gives its moves along its long axis. The
first batch of a random stream is kept and reused when the same stream restarts against the
same obstacles, so a restarted round grows exactly the tree it would have without paying that
batch twice. Samples outside every node's dynamic domain are rejected later, by the nearest
search (:mod:`core.planner.nearest`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from core.model.collision import CollisionChecker
from core.planner.rrt_settings import RRTSettings, RRTStats
from core.planner.shape_choice import ShapeChooser


class Sampler:
    """``x_rand`` for one tree: its random stream, the pool of free configurations, the memo."""

    def __init__(self, checker: CollisionChecker, v_max: np.ndarray, goal_q: np.ndarray,
                 settings: RRTSettings, stats: RRTStats, seed: int | Sequence[int]) -> None:
        self.checker = checker
        self.chooser = ShapeChooser(checker, settings.shape_candidates, settings.clearance_levels)
        self.v_max = v_max
        self.goal_q = goal_q
        self.goal_v = np.zeros_like(goal_q)
        self.settings = settings
        self.stats = stats
        self.pool: list[np.ndarray] = []  # free configurations still to hand out (last first)
        # (stream, checker, stream state after it, pool): the first refill of the last stream
        self._first_refill: tuple[dict, CollisionChecker, dict, np.ndarray] | None = None
        self.reseed(seed)

    def reseed(self, seed: int | Sequence[int]) -> None:
        """A fresh random stream; the pool of the old one is dropped."""
        self.rng = np.random.default_rng(seed)
        self._stream0 = self.rng.bit_generator.state  # (which stream: its state when seeded)
        self._fresh = True  # no refill yet from this random stream
        self.pool = []

    def set_checker(self, checker: CollisionChecker) -> None:
        """New obstacle knowledge: the pooled configurations may collide now."""
        self.checker = checker
        self.chooser = ShapeChooser(checker, self.settings.shape_candidates,
                                    self.settings.clearance_levels)
        self.pool = []

    def sample(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """``x_rand``: the goal with probability goal_bias, else a free configuration."""
        if self.rng.random() < self.settings.goal_bias:
            return self.goal_q, self.goal_v, True
        if not self.pool:
            self.refill()
        q = self.pool.pop()
        v = self.rng.uniform(-self.v_max, self.v_max) * self.settings.velocity_scale
        return q, v, False

    def refill(self) -> None:
        """Rejection-sample a batch of free configurations with one vectorized check.

        A fraction ``bridge_bias`` of the batch comes from the bridge test (Hsu et al. 2003):
        free midpoints of two colliding configurations a short distance apart. They are still
        samples of ``Q_free``, concentrated in its narrow passages (a fence exit, say), where
        uniform samples almost never land.

        The first refill of a random stream always starts at the same point of it (after the
        goal-bias draws that precede the first non-goal sample). So when a round restarts on
        a new ``τ`` with the same seed and checker (a plan adopted, an e-stop), that batch and
        the stream's state after it are taken from the last time instead of drawn and checked
        again: the same tree, for every robot at once.
        """
        first, self._fresh = self._fresh, False
        memo = self._first_refill
        if first and memo is not None and memo[0] == self._stream0 and memo[1] is self.checker:
            self.rng.bit_generator.state = memo[2]
            self.pool = list(memo[3].copy())
            self.stats.refills_reused += 1
            return
        self.stats.refills += 1
        st, ch = self.settings, self.checker
        lo, hi = ch.q_min, ch.q_max
        qs, ok, tight = self.chooser.choose(self.rng.uniform(lo, hi, size=(st.pool, len(lo))),
                                            self.rng)
        free = qs[ok]
        if len(free) == 0:  # nearly no free space: fall back to raw samples
            free = qs
        want = int(round(st.bridge_bias * len(free)))
        if want:
            spread = st.bridge_spread * (hi - lo)
            q1 = self.rng.uniform(lo, hi, size=(st.bridge_draws * st.pool, len(lo)))
            q2 = q1 + self.rng.normal(0.0, 1.0, q1.shape) * spread
            mid = 0.5 * (q1 + q2)
            # q2 only where q1 collides, the midpoint only where both do (same bridges as
            # checking all three: a third fewer checks on a cluttered map)
            pair = np.flatnonzero(ch.collides(q1))
            pair = pair[ch.collides(q2[pair])] if len(pair) else pair
            mid, ok, tight_mid = self.chooser.choose(mid[pair], self.rng)
            used = ok & (np.cumsum(ok) <= want)
            bridges, tight_mid = mid[used], tight_mid[used]
            order = self.rng.permutation(len(free))
            free = np.concatenate([free[: len(free) - len(bridges)], bridges])[order]
        if self.settings.along_axis and self.chooser.active:
            near = qs[tight]
            if want:
                near = np.concatenate([near, bridges[tight_mid]])
            moved = self.chooser.along(near)
            free = np.concatenate([free, moved[~ch.collides(moved)]])
            free = free[self.rng.permutation(len(free))]
        pool = free[::-1]
        self.pool = list(pool)
        if first:
            self._first_refill = (self._stream0, ch, self.rng.bit_generator.state, pool.copy())
