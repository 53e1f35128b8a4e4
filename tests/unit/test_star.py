"""Fourier stars at scale: the certified polygon test (:mod:`core.model.star_hits`) against a
dense exact reference, the analytic radius bounds against sampling, and the star mission
(``configs/star.toml``) flown in process and as a distributed run; and the exact ellipse test
unchanged, bit for bit.

The reference: the star's boundary sampled densely (its points lie on the true boundary, so
their distance to an obstacle is never below the true one) and the exact polar containment of
each obstacle's vertices or centre. A configuration the reference shows within the margin must
be reported as colliding; one the reference shows clear by more than the stated over-inflation
(:meth:`CollisionChecker.star_tolerance`) plus the reference's own sample gap must not be.
"""

from __future__ import annotations

import hashlib
import itertools
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from core.model.collision import CHORD_ERROR, CollisionChecker
from core.model.geometry import circle, polygon
from core.model.shapes import TWO_PI, Ellipse, EllipseFixedArea, FourierStar
from tests.helpers.obstacles import obstacle_radius, probe_points, random_obstacle

MARGIN = 1.0
FAR = (-1e4, -1e4, 1e4, 1e4)


def settings_(n: int):
    return settings(derandomize=True, deadline=None, max_examples=n)


def random_star(rng: np.random.Generator) -> tuple[FourierStar, np.ndarray, np.ndarray]:
    """A star of 1–4 harmonics, 1–8 of its coefficients varying over a box (g > 0 on it)."""
    h = int(rng.integers(1, 5))
    m = 2 * h + 1
    c0 = rng.uniform(4.0, 15.0)
    coeffs = np.r_[c0, rng.uniform(-0.3, 0.3, 2 * h) * c0 / h]
    vary = rng.choice(m, int(rng.integers(1, min(m, 8) + 1)), replace=False)
    half = rng.uniform(0.0, 0.1, len(vary)) * c0 / h
    shape = FourierStar(coeffs=tuple(coeffs), vary=tuple(int(i) for i in vary))
    return shape, coeffs[vary] - half, coeffs[vary] + half


def star_q(rng, lo, hi, centre) -> np.ndarray:
    qc = rng.uniform(lo, hi)
    if rng.uniform() < 0.3:  # a corner of the box
        qc = np.where(rng.uniform(size=len(lo)) < 0.5, lo, hi)
    return np.r_[qc, centre, rng.uniform(-math.pi, math.pi)]


def checker_of(shape, lo, hi, obstacles, bounds=FAR) -> CollisionChecker:
    q_min = np.r_[lo, -1e3, -1e3, -10.0]
    q_max = np.r_[hi, 1e3, 1e3, 10.0]
    return CollisionChecker(shape, obstacles, bounds, MARGIN, q_min, q_max)


def dense_reference(shape, q, obstacles, bounds, n: int = 1 << 12):
    """(least distance of the dense boundary to obstacles and walls, its sample gap, whether an
    obstacle's vertex or centre lies inside the exact shape)."""
    pts = shape.boundary(q, n)
    gap = float(np.max(np.linalg.norm(np.roll(pts, -1, 0) - pts, axis=1)))
    xmin, ymin, xmax, ymax = bounds
    d = float(np.min([pts[:, 0] - xmin, xmax - pts[:, 0], pts[:, 1] - ymin, ymax - pts[:, 1]]))
    inside = False
    for o in obstacles:
        d = min(d, float(np.min(o.distance(pts))))
        inside |= bool(np.any(shape.contains(probe_points(o), q)))
    return d, gap, inside


# ------------------------------------------------------------- the certified collision test


@settings_(30)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_certified_check_never_misses_and_over_inflates_at_most_as_stated(seed: int,
                                                                          walls: bool) -> None:
    rng = np.random.default_rng(seed)
    shape, lo, hi = random_star(rng)
    obstacles = [random_obstacle(rng, i, rng.uniform(0, 60, 2)) for i in range(3)]
    bounds = (-30.0, -30.0, 90.0, 90.0) if walls else FAR
    checker = checker_of(shape, lo, hi, obstacles, bounds)
    qs = []
    for _ in range(25):
        o = obstacles[int(rng.integers(len(obstacles)))]
        oc, orad = obstacle_radius(o)
        ang, dist = rng.uniform(0, TWO_PI), rng.uniform(0.0, orad + 2.0 * float(hi.max()) + 10)
        qs.append(star_q(rng, lo, hi, oc + dist * np.array([math.cos(ang), math.sin(ang)])))
    qs = np.array(qs)
    got = checker.collides(qs)
    tol = checker.star_tolerance(qs)
    assert np.all(tol > 0) and np.all(tol <= 2 * CHORD_ERROR * MARGIN * (1 + 1e-9))
    hits = misses = 0
    for q, hit, t in zip(qs, got, tol, strict=True):
        d, gap, inside = dense_reference(shape, q, obstacles, bounds)
        if inside or d < MARGIN:
            assert hit, ("false 'free'", shape, q.tolist(), d)
            hits += 1
        elif d - gap > MARGIN + t:
            assert not hit, ("over-inflated beyond 2ε", shape, q.tolist(), d, t)
            misses += 1
    assert hits + misses >= 10  # most configurations are decided by the reference


@settings_(30)
@given(st.integers(0, 2**32 - 1))
def test_the_polygon_stays_within_the_certified_chord_error(seed: int) -> None:
    """Every dense boundary point lies within ``ε`` of the chord of its ``K``-gon interval."""
    rng = np.random.default_rng(seed)
    shape, lo, hi = random_star(rng)
    checker = checker_of(shape, lo, hi, [])
    k = checker.star_k
    for _ in range(5):
        q = star_q(rng, lo, hi, rng.uniform(-50, 50, 2))
        eps = 0.5 * float(checker.star_tolerance(q))
        ends = shape.boundary(q, phi=np.arange(k + 1) * (TWO_PI / k))  # (k + 1, 2)
        s = np.linspace(0.0, 1.0, 65)
        fine = shape.boundary(q, phi=(np.arange(k)[:, None] + s[None]) * (TWO_PI / k))
        a, b = ends[:-1, None], ends[1:, None]
        u = np.clip(np.sum((fine - a) * (b - a), -1) / np.sum((b - a) ** 2, -1), 0, 1)
        off = np.linalg.norm(fine - (a + u[..., None] * (b - a)), axis=-1)
        assert off.max() <= eps, (shape, q.tolist(), off.max(), eps)
        assert off.max() > 0.05 * eps or off.max() < 1e-9  # ε is not vacuous


def test_a_circle_star_collides_at_the_margin_and_not_beyond_the_tolerance() -> None:
    """``g = 10`` (one coefficient): the exact answer is ``|C − o| < 10 + m + r``."""
    shape = FourierStar(coeffs=(10.0,), vary=(0,))
    lo, hi = np.array([10.0]), np.array([10.0])
    ch = checker_of(shape, lo, hi, [circle(0, 0.0, 0.0, 2.0)])
    tol = float(ch.star_tolerance(np.array([10.0, 0.0, 0.0, 0.0])))
    assert 0 < tol <= 2 * CHORD_ERROR * MARGIN
    for ang in np.linspace(0.0, TWO_PI, 37):
        u = np.array([math.cos(ang), math.sin(ang)])
        for dist, want in ((13.0 - 1e-6, True), (13.0 + tol + 1e-6, False), (0.0, True)):
            q = np.r_[10.0, dist * u, 0.3]
            assert bool(ch.collides(q)) == want, (ang, dist)
    # an obstacle wholly inside, the shape wholly inside a room, a wall, a degenerate box
    room = polygon(0, [[-50, -50], [50, -50], [50, 50], [-50, 50]])
    for obs in (polygon(0, [[-1, -1], [1, -1], [1, 1], [-1, 1]]), room):
        assert bool(checker_of(shape, lo, hi, [obs]).collides(np.array([10.0, 0.0, 0.0, 0.0])))
    walled = checker_of(shape, lo, hi, [], (-20.0, -20.0, 20.0, 20.0))
    np.testing.assert_array_equal(
        walled.collides(np.array([[10.0, 8.9, 0, 0], [10.0, 9.1, 0, 0], [10.0, 0, -9.1, 1]])),
        [False, True, True])
    out = checker_of(shape, lo, hi, []).collides(np.array([11.0, 0.0, 0.0, 0.0]))
    assert bool(out)  # q_C outside [q_min, q_max]


def test_no_certified_star_shape_collides() -> None:
    """Where ``g`` may reach 0 the configuration is refused (no proper star shape)."""
    shape = FourierStar(coeffs=(1.0, 0.0, 0.0, 0.0, 0.0), vary=(3,))
    ch = checker_of(shape, np.array([-1.5]), np.array([1.5]), [])
    assert not ch._star_valid  # the box holds shapes with g <= 0
    np.testing.assert_array_equal(
        ch.collides(np.array([[0.5, 0, 0, 0], [1.2, 0, 0, 0], [-1.2, 0, 0, 0]])),
        [False, True, True])


def test_the_ellipse_path_is_unchanged_bit_for_bit() -> None:
    """The exact ellipse test gives, on the paper's known obstacles and 20,000 configurations
    (5% beyond the bounds too), the very bits it gave before the star test was added
    (digests recorded at commit 9b11ec4)."""
    obstacles = [polygon(0, [[0, 60], [62, 60], [62, 62], [0, 62]]),
                 polygon(1, [[60, 0], [62, 0], [62, 18.5], [60, 18.5]]),
                 polygon(2, [[95, 125], [125, 95], [129, 99], [99, 129]]),
                 polygon(3, [[40, 110], [70, 110], [70, 140], [40, 140]]),
                 circle(4, 100.0, 40.0, 10.0), circle(5, 150.0, 125.0, 9.0)]
    cases = ((EllipseFixedArea(area_value=math.pi * 196.0), [7.0, 0, 0, -1.6],
              [28.0, 200, 200, 1.6], 14549, "bfc348a9f749a797"),
             (Ellipse(), [3.0, 3.0, 0, 0, -1.6], [20.0, 20.0, 200, 200, 1.6], 13502,
              "09c5f4be9656e8ce"))
    for shape, lo, hi, count, digest in cases:
        ch = CollisionChecker(shape, obstacles, (0.0, 0.0, 200.0, 200.0), 1.0, lo, hi)
        lo, hi = np.array(lo), np.array(hi)
        qs = np.random.default_rng(0).uniform(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo),
                                              (20000, len(lo)))
        hit = ch.collides(qs)
        assert int(hit.sum()) == count
        assert hashlib.sha256(np.packbits(hit).tobytes()).hexdigest()[:16] == digest


# ------------------------------------------------------------------- the radius bounds


@settings_(40)
@given(st.integers(0, 2**32 - 1))
def test_radius_bounds_are_sound_and_tight_against_sampling(seed: int) -> None:
    rng = np.random.default_rng(seed)
    shape, lo, hi = random_star(rng)
    rho_max, dg_max = shape.radius_bounds(lo, hi)
    rho_min = shape.radius_lower_bound(lo, hi)
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))))
    qc = np.concatenate([corners, rng.uniform(lo, hi, (200, len(lo)))])
    phi = np.linspace(0.0, TWO_PI, 2048, endpoint=False)
    g = shape.g(phi[None], qc[:, None])
    assert g.max() <= rho_max and g.min() >= rho_min
    dq = np.abs(shape.dg_dqc(phi[None], qc[:, None]))
    assert np.all(dq.max(axis=(0, 1)) <= dg_max)
    # not vacuous: at each φ the extremes over the box are at its corners
    assert rho_max - g.max() <= 1e-2 * rho_max and g.min() - rho_min <= 1e-2 * rho_max
    np.testing.assert_allclose(dq.max(axis=(0, 1)), dg_max, atol=1e-5)
    assert shape.acceleration_bound(lo, hi) > 0


def test_an_eight_coefficient_star_sets_up_without_a_grid() -> None:
    """9^8 box corners at 361 directions would be 15 GB; the analytic bounds need none."""
    shape = FourierStar(coeffs=(8.0, 0.5, -0.2, 1.0, 0.3, 0.2, 0.1, 0.1, 0.0),
                        vary=tuple(range(8)))
    lo = np.array(shape.coeffs[:8]) - 0.2
    ch = checker_of(shape, lo, lo + 0.4, [circle(0, 30.0, 0.0, 2.0)])
    corners = np.array(list(itertools.product(*zip(lo, lo + 0.4, strict=True))))
    g = shape.g(np.linspace(0.0, TWO_PI, 1024)[None], corners[:, None])  # the box's extremes
    assert g.max() <= ch.rho_max <= 1.01 * g.max() and 0.99 * g.min() <= ch._rho_min <= g.min()
    assert 0.0 < ch._rho_min < 8.0 and 8 <= ch.star_k <= 256
    q = np.r_[shape.coeffs[:8], 0.0, 0.0, 0.0]
    assert not bool(ch.collides(q)) and bool(ch.collides(np.r_[q[:8], 22.0, 0.0, 0.0]))


# ------------------------------------------------------------------- the star mission




