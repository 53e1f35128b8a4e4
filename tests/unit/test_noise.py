"""Tests of world.noise.LocalizationNoise (Section V: mean 3 m, max 7.5 m, normal)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from world.noise import LocalizationNoise

N = 200_000


def magnitudes(mean: float, cap: float, seed: int = 0, count: int = N) -> np.ndarray:
    s = LocalizationNoise(mean, cap, np.random.default_rng(seed)).sample(count)
    assert s.shape == (count, 2)
    return np.hypot(s[:, 0], s[:, 1])


def test_paper_noise_mean_and_cap() -> None:
    r = magnitudes(3.0, 7.5)
    assert r.max() <= 7.5
    assert abs(r.mean() - 3.0) <= 0.02 * 3.0
    # the truncation (~0.7% of draws above 7.5 m redrawn) pulls the mean down by about 1.3%
    assert 2.94 < r.mean() < 3.0


def test_per_axis_is_centred_and_isotropic() -> None:
    s = LocalizationNoise(3.0, 7.5, np.random.default_rng(1)).sample(N)
    sigma = 3.0 / math.sqrt(math.pi / 2)
    assert np.all(np.abs(s.mean(0)) < 0.02)
    sd = s.std(0)
    assert np.all((0.96 * sigma < sd) & (sd < sigma))  # a little below σ: truncated (~2%)
    assert abs(np.corrcoef(s.T)[0, 1]) < 0.01


def test_sigma_and_redraw_fraction() -> None:
    noise = LocalizationNoise(3.0, 7.5, np.random.default_rng(2))
    assert noise.sigma == pytest.approx(3.0 / math.sqrt(math.pi / 2))
    assert noise.sigma == pytest.approx(2.394, abs=1e-3)
    # untruncated Rayleigh: P(R > 7.5) = exp(-7.5²/(2σ²)) ≈ 0.74%
    raw = np.hypot(*np.random.default_rng(3).normal(0.0, noise.sigma, (2, N)))
    assert np.mean(raw > 7.5) == pytest.approx(math.exp(-7.5**2 / (2 * noise.sigma**2)),
                                               abs=0.001)


@settings(derandomize=True, deadline=None, max_examples=20)
@given(st.floats(0.1, 10.0), st.floats(1.0, 4.0), st.integers(0, 2**32 - 1))
def test_no_draw_above_the_cap(mean: float, ratio: float, seed: int) -> None:
    cap = mean * ratio
    r = magnitudes(mean, cap, seed, count=20_000)
    assert r.max() <= cap


def test_zero_noise_gives_zeros() -> None:
    for cap in (0.0, 7.5):
        s = LocalizationNoise(0.0, cap, np.random.default_rng(0)).sample(1000)
        assert s.shape == (1000, 2)
        assert not np.any(s)
    assert LocalizationNoise(0.0, 0.0, np.random.default_rng(0)).sample(0).shape == (0, 2)


def test_same_seed_same_draws() -> None:
    a = LocalizationNoise(3.0, 7.5, np.random.default_rng(42)).sample(500)
    b = LocalizationNoise(3.0, 7.5, np.random.default_rng(42)).sample(500)
    np.testing.assert_array_equal(a, b)
