"""Localization noise (Section V: "mean error 3 m, max 7.5 m, normal").

Model: i.i.d. ``N(0, σ²)`` per axis, so the error magnitude is Rayleigh with mean
``σ·sqrt(π/2)``; ``σ = mean_error / sqrt(π/2)`` (≈ 2.39 m for 3 m). Draws whose magnitude exceeds
``max_error`` are redrawn (a truncated distribution: for 3 m / 7.5 m about 0.7% are redrawn, so
the mean stays within 1% of ``mean_error``).
"""

from __future__ import annotations

import math

import numpy as np


class LocalizationNoise:
    def __init__(self, mean_error: float, max_error: float, rng: np.random.Generator) -> None:
        self.sigma = mean_error / math.sqrt(math.pi / 2.0) if mean_error > 0 else 0.0
        self.cap = max_error
        self.rng = rng

    def sample(self, count: int) -> np.ndarray:
        """Offsets ``(count, 2)`` to add to true positions."""
        if self.sigma == 0.0:
            return np.zeros((count, 2))
        out = self.rng.normal(0.0, self.sigma, (count, 2))
        for _ in range(64):
            bad = np.hypot(out[:, 0], out[:, 1]) > self.cap
            if not np.any(bad):
                break
            out[bad] = self.rng.normal(0.0, self.sigma, (int(bad.sum()), 2))
        return out
