"""The shape adapts to the passage: for a sampled position, the shape parameters and heading
that leave the most clearance.

A sampled configuration ``q = (q_C, C, θ)`` keeps its position ``C``; its ``(q_C, θ)`` is the
best of ``candidates`` (the sampled one first, then uniform draws over the ``q_C`` and ``θ``
ranges) by clearance, as the collision checker measures it: the number of clearance levels
``m, m + r_1, ..., m + r_L`` at which the shape is free, the levels ``r_j = ρ_min·2^(j−L)``
(``ρ_min``, the least radius of the shape over its ``q_C`` box: the clearances that decide
whether a shape fits a passage are below it). Ties keep the earlier candidate, so in open space
(every candidate free at every level) the sample is the one drawn; near a wall the shape turns
its short side to it, and in a gap narrower than the start shape it elongates along the gap.
A position where no candidate is free is no sample.

The candidates are drawn from the sampler's random stream, so the tree stays deterministic per
seed; each level is one vectorized collision call over the candidates still free.
"""

from __future__ import annotations

import numpy as np

from core.model.collision import CollisionChecker

AXIS_DIRECTIONS = 16  # body directions searched for a shape's long axis (half a turn)


class ShapeChooser:
    """Chooses ``(q_C, θ)`` by clearance for sampled positions, against one checker."""

    def __init__(self, checker: CollisionChecker, candidates: int, levels: int) -> None:
        n_c = checker.shape.n_c
        self.checker = checker
        self.candidates = max(1, int(candidates))
        self.dims = np.r_[np.arange(n_c), n_c + 2]  # q_C and θ: what the choice may change
        scale = checker.rho_min
        extras = [scale * 2.0 ** (j - levels) for j in range(1, levels + 1)] if scale > 0 else []
        self.ladder = [checker, *(checker.inflated(r) for r in extras)]

    @property
    def active(self) -> bool:
        """Whether there is a choice to make (more than one candidate)."""
        return self.candidates > 1

    def levels(self, qs: np.ndarray) -> np.ndarray:
        """How many clearance levels each configuration ``qs (N, n)`` is free at (0: it
        collides)."""
        score = np.zeros(len(qs), np.int64)
        alive = np.arange(len(qs))
        for ch in self.ladder:
            if not len(alive):
                break
            alive = alive[~ch.collides(qs[alive])]
            score[alive] += 1
        return score

    def choose(self, qs: np.ndarray, rng: np.random.Generator
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, free, tight)``: per row of ``qs (N, n)`` the clearest candidate at its
        position, whether it is free, and whether it is free but short of the top level (near
        an obstacle: in a passage)."""
        qs = np.asarray(qs, float)
        n, k = len(qs), self.candidates
        if n == 0 or k == 1:
            free = ~self.checker.collides(qs) if n else np.zeros(0, bool)
            return qs, free, np.zeros(n, bool)
        lo, hi = self.checker.q_min[self.dims], self.checker.q_max[self.dims]
        cand = np.repeat(qs[:, None, :], k, axis=1)
        cand[:, 1:, self.dims] = rng.uniform(lo, hi, size=(n, k - 1, len(self.dims)))
        score = self.levels(cand.reshape(n * k, -1)).reshape(n, k)
        best = np.argmax(score, axis=1)  # the first of the best: the drawn one on ties
        top = score[np.arange(n), best]
        return cand[np.arange(n), best], top > 0, (top > 0) & (top < len(self.ladder))

    def along(self, qs: np.ndarray) -> np.ndarray:
        """The configurations ``qs (N, n)`` moved forward and back along their long axis by
        their longest radius (``(2N, n)``): where a shape that fits a passage comes from and
        goes to, with the same shape (in a gap or a corridor the long axis points through)."""
        qs = np.asarray(qs, float)
        shape = self.checker.shape
        qc, _, theta = shape.split(qs)
        phi = np.linspace(0.0, np.pi, AXIS_DIRECTIONS, endpoint=False)
        rho = shape.g(phi[None, :], qc[:, None, :])  # (N, AXIS_DIRECTIONS)
        j = np.argmax(rho, axis=1)
        d = rho[np.arange(len(qs)), j]
        ang = theta + phi[j]
        step = d[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        out = np.concatenate([qs, qs])
        c = shape.n_c
        out[: len(qs), c:c + 2] += step
        out[len(qs):, c:c + 2] -= step
        return out
