"""Tests of core.model.collision and core.model.geometry against dense brute force.

Brute force here means: sample the region densely, evaluate ``Obstacle.distance`` (signed,
1-Lipschitz) at the samples, and only draw conclusions that the sample spacing makes certain;
configurations within that spacing of tangency are counted as ambiguous and skipped.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.model.collision import CLEARANCE_SAMPLES, CollisionChecker
from core.model.geometry import (
    Obstacle,
    circle,
    point_ellipse_distance,
    point_ellipse_distance_outside,
    point_segment_distance,
    points_in_polygon,
    points_in_polygons,
    polygon,
    segment_ellipse_distance,
    segments_intersect,
)
from core.model.shapes import TWO_PI, Ellipse, EllipseFixedArea, FourierStar
from core.model.trajectory import Plan
from tests.helpers.obstacles import (
    POLYGONS,
    obstacle_radius,
    probe_points,
    random_obstacle,
)

MARGIN = 1.0
FAR = (-1e4, -1e4, 1e4, 1e4)  # world bounds that never matter
AREA = math.pi * 14.0**2
ELLIPSE = Ellipse()
FIXED = EllipseFixedArea(area_value=AREA)
STAR = FourierStar(coeffs=(10.0, 1.0, -0.5, 0.8, 0.3, 0.0, 0.4), vary=(0, 1, 4))

E_QMIN = np.array([1.0, 1.0, -500.0, -500.0, -10.0])
E_QMAX = np.array([15.0, 15.0, 500.0, 500.0, 10.0])
F_QMIN = np.array([7.0, -500.0, -500.0, -10.0])
F_QMAX = np.array([28.0, 500.0, 500.0, 10.0])
S_QMIN = np.array([8.0, -1.5, -1.5, -500.0, -500.0, -10.0])
S_QMAX = np.array([12.0, 1.5, 1.5, 500.0, 500.0, 10.0])


def settings_(n: int):
    return settings(derandomize=True, deadline=None, max_examples=n)


# ----------------------------------------------------------------------------- helpers










def ellipse_samples(A: float, B: float, c, th: float, n_bnd: int = 6000):
    """World-frame samples of the ellipse region (A, B): boundary and a polar interior grid."""
    t = np.linspace(0.0, TWO_PI, n_bnd, endpoint=False)
    r = np.linspace(0.0, 1.0, 25)[1:-1, None]
    ti = np.linspace(0.0, TWO_PI, 180, endpoint=False)[None]
    body = np.concatenate([np.c_[A * np.cos(t), B * np.sin(t)],
                           np.c_[(A * r * np.cos(ti)).ravel(), (B * r * np.sin(ti)).ravel()],
                           [[0.0, 0.0]]])
    ct, st_ = math.cos(th), math.sin(th)
    world = np.c_[ct * body[:, 0] - st_ * body[:, 1], st_ * body[:, 0] + ct * body[:, 1]] + c
    spacing = max(A, B) * TWO_PI / n_bnd  # an upper bound of the boundary sample gap
    return world, n_bnd, spacing


def in_ellipse(p: np.ndarray, A: float, B: float, c, th: float) -> np.ndarray:
    d = p - c
    bx = math.cos(th) * d[:, 0] + math.sin(th) * d[:, 1]
    by = -math.sin(th) * d[:, 0] + math.cos(th) * d[:, 1]
    return (bx / A) ** 2 + (by / B) ** 2 <= 1.0


def brute_minkowski(a, b, c, th, obstacles, bounds, m=MARGIN) -> bool | None:
    """Is an obstacle or a world wall closer than ``m`` to the ellipse region (a, b)?

    The exact meaning of the safety margin (``E ⊕ disc(m)`` overlaps it). Decided from dense
    samples of the ellipse; None when within two sample gaps of the threshold.
    """
    pts, n_bnd, spacing = ellipse_samples(a, b, c, th)
    eps = 2.0 * spacing
    xmin, ymin, xmax, ymax = bounds
    bnd = pts[:n_bnd]
    wall = float(np.min([bnd[:, 0] - xmin, xmax - bnd[:, 0], bnd[:, 1] - ymin,
                         ymax - bnd[:, 1]]))
    dist = [wall]
    for o in obstacles:
        if np.any(in_ellipse(probe_points(o), a, b, c, th)):
            return True
        dist.append(float(np.min(o.distance(pts))))
    d = min(dist)
    if d < m - eps:
        return True
    if d > m + eps:
        return False
    return None


def configs_near(rng, obstacles, count, shape_q):
    """Configurations whose centres are scattered around the obstacles."""
    out = []
    for _ in range(count):
        o = obstacles[int(rng.integers(len(obstacles)))]
        oc, orad = obstacle_radius(o)
        ang = rng.uniform(0, TWO_PI)
        dist = rng.uniform(0.0, orad + 25.0)
        out.append(shape_q(rng, oc + dist * np.array([math.cos(ang), math.sin(ang)])))
    return np.array(out)


def ellipse_q(rng, c):
    return [rng.uniform(1.0, 15.0), rng.uniform(1.0, 15.0), *c, rng.uniform(-math.pi, math.pi)]


def fixed_q(rng, c):
    return [rng.uniform(7.0, 28.0), *c, rng.uniform(-math.pi, math.pi)]


def star_q(rng, c):
    return [rng.uniform(8.0, 12.0), rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), *c,
            rng.uniform(-math.pi, math.pi)]


#: shape, bounds on q and a configuration maker near a point, per kind of test shape
SHAPES = {"ellipse": (ELLIPSE, E_QMIN, E_QMAX, ellipse_q),
          "fixed": (FIXED, F_QMIN, F_QMAX, fixed_q),
          "star": (STAR, S_QMIN, S_QMAX, star_q)}


# ------------------------------------------------------------- ellipses vs brute force


def check_ellipse_against_brute_force(seed: int, kind: str, obstacle_kinds) -> None:
    rng = np.random.default_rng(seed)
    shape, qmin, qmax, make_q = SHAPES[kind]
    obstacles = [random_obstacle(rng, i, rng.uniform(0, 60, 2), obstacle_kinds)
                 for i in range(int(rng.integers(1, 5)))]
    checker = CollisionChecker(shape, obstacles, FAR, MARGIN, qmin, qmax)
    qs = configs_near(rng, obstacles, 30, make_q)
    got = checker.collides(qs)
    assert got.shape == (30,)
    counts = {True: 0, False: 0, None: 0}
    for q, hit in zip(qs, got, strict=True):
        a, b = shape.axes(q[: shape.n_c])
        want = brute_minkowski(float(a), float(b), q[-3:-1], q[-1], obstacles, FAR)
        counts[want] = counts.get(want, 0) + 1
        if want in (True, False):
            assert bool(hit) == want, (q.tolist(), [o.to_wire() for o in obstacles])
    assert counts[None] <= 3, counts  # near-tangency is rare
    # single-configuration calls give the same answers as the batch
    for q, hit in zip(qs[:3], got[:3], strict=True):
        assert bool(checker.collides(q)) == bool(hit)


@pytest.mark.parametrize("kind", sorted(SHAPES))
def test_a_checker_with_more_obstacles_is_a_fresh_one(kind: str) -> None:
    """``with_obstacles`` (a robot learnt obstacles) carries the shape's radius bounds over
    instead of computing them again: the checker answers as one built from scratch."""
    rng = np.random.default_rng(3)
    shape, qmin, qmax, make_q = SHAPES[kind]
    first = [random_obstacle(rng, 0, rng.uniform(0, 60, 2), POLYGONS)]
    more = [*first, random_obstacle(rng, 1, rng.uniform(0, 60, 2), POLYGONS),
            random_obstacle(rng, 2, rng.uniform(0, 60, 2), ("circle",))]
    grown = CollisionChecker(shape, first, FAR, MARGIN, qmin, qmax).with_obstacles(more)
    fresh = CollisionChecker(shape, more, FAR, MARGIN, qmin, qmax)
    assert grown.obstacles == fresh.obstacles and grown.rho_max == fresh.rho_max
    np.testing.assert_array_equal(grown.dg_max, fresh.dg_max)
    qs = configs_near(rng, more, 60, make_q)
    np.testing.assert_array_equal(grown.collides(qs), fresh.collides(qs))


@settings_(10)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["ellipse", "fixed"]))
def test_ellipse_collides_matches_brute_force_polygons(seed: int, kind: str) -> None:
    check_ellipse_against_brute_force(seed, kind, POLYGONS)


@settings_(10)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["ellipse", "fixed"]))
def test_ellipse_collides_matches_brute_force_circles(seed: int, kind: str) -> None:
    check_ellipse_against_brute_force(seed, kind, ("circle",))


def test_circle_overlapping_inflated_ellipse_off_axis_is_reported() -> None:
    """A case found by the property test: overlap depth 1.2 cm, reported free."""
    q = np.array([23.81186095, -13.74234384, 13.95745274, -0.22542323])
    c, r = np.array([12.75027980238942, 14.21042600684159]), 3.877629676054883
    a, b = FIXED.axes(q[:1])
    d = c - q[1:3]
    ct, st_ = math.cos(q[3]), math.sin(q[3])
    body = np.array([ct * d[0] + st_ * d[1], -st_ * d[0] + ct * d[1]])
    gap = brute_point_ellipse(body, float(a) + MARGIN, float(b) + MARGIN)
    assert gap == pytest.approx(3.86517, abs=1e-5) and gap < r - 0.01  # clearly overlapping
    ch = CollisionChecker(FIXED, [circle(0, *c, r)], FAR, MARGIN, F_QMIN, F_QMAX)
    assert bool(ch.collides(q))


def test_ellipse_brute_force_agreement_covers_both_outcomes() -> None:
    """The random search above sees plenty of hits and misses (not a vacuous comparison)."""
    rng = np.random.default_rng(12345)
    obstacles = [random_obstacle(rng, i, rng.uniform(0, 60, 2), POLYGONS) for i in range(4)]
    checker = CollisionChecker(ELLIPSE, obstacles, FAR, MARGIN, E_QMIN, E_QMAX)
    qs = configs_near(rng, obstacles, 120, ellipse_q)
    got = checker.collides(qs)
    want = [brute_minkowski(q[0], q[1], q[2:4], q[4], obstacles, FAR) for q in qs]
    known = np.array([w is not None for w in want])
    assert known.sum() >= 115
    assert np.array_equal(got[known], np.array([bool(w) for w in want])[known])
    assert 20 <= int(got.sum()) <= 100


@settings_(40)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["ellipse", "fixed"]))
def test_ellipse_world_walls_match_brute_force(seed: int, kind: str) -> None:
    rng = np.random.default_rng(seed)
    shape, qmin, qmax, make_q = SHAPES[kind]
    bounds = (0.0, 0.0, 100.0, 60.0)
    checker = CollisionChecker(shape, [], bounds, MARGIN, qmin, qmax)
    qs = np.array([make_q(rng, rng.uniform([-5, -5], [105, 65])) for _ in range(10)])
    got = checker.collides(qs)
    for q, hit in zip(qs, got, strict=True):
        a, b = shape.axes(q[: shape.n_c])
        want = brute_minkowski(float(a), float(b), q[-3:-1], q[-1], [], bounds)
        if want is not None:
            assert bool(hit) == want, q.tolist()


def test_ellipse_containment_cases() -> None:
    q = np.array([6.0, 3.0, 50.0, 50.0, 0.4])
    small_square = polygon(0, [[49, 49], [51, 49], [51, 51], [49, 51]])
    room = polygon(1, [[0, 0], [100, 0], [100, 100], [0, 100]])  # the shape sits inside it
    tiny_circle = circle(2, 50.5, 49.5, 0.2)
    big_circle = circle(3, 50.0, 50.0, 30.0)
    for obs in (small_square, room, tiny_circle, big_circle):
        ch = CollisionChecker(ELLIPSE, [obs], FAR, MARGIN, E_QMIN, E_QMAX)
        assert bool(ch.collides(q)), obs.kind
    ch = CollisionChecker(ELLIPSE, [], FAR, MARGIN, E_QMIN, E_QMAX)
    assert not bool(ch.collides(q))


def test_ellipse_exactness_at_the_inflated_boundary() -> None:
    """The test is exact for the (a+m, b+m) ellipse: a circle just inside/outside it."""
    a, b, th = 8.0, 3.0, 0.7
    q = np.array([a, b, 10.0, 20.0, th])
    u = np.array([math.cos(th), math.sin(th)])
    v = np.array([-math.sin(th), math.cos(th)])
    for axis, semi in ((u, a + MARGIN), (v, b + MARGIN)):
        r = 0.5
        for gap, want in ((1e-6, False), (-1e-6, True)):
            c = q[2:4] + (semi + r + gap) * axis
            ch = CollisionChecker(ELLIPSE, [circle(0, *c, r)], FAR, MARGIN, E_QMIN, E_QMAX)
            assert bool(ch.collides(q)) == want, (axis, gap)
        # a segment tangent to the inflated ellipse at its vertex, nudged in/out
        for gap, want in ((1e-6, False), (-1e-6, True)):
            p0 = q[2:4] + (semi + gap) * axis
            w = np.array([-axis[1], axis[0]])
            poly = polygon(0, [p0 - 5 * w, p0 + 5 * w, p0 + 5 * w + 3 * axis,
                               p0 - 5 * w + 3 * axis])
            ch = CollisionChecker(ELLIPSE, [poly], FAR, MARGIN, E_QMIN, E_QMAX)
            assert bool(ch.collides(q)) == want, (axis, gap)


def test_out_of_configuration_bounds_or_invalid_shape_collides() -> None:
    ch = CollisionChecker(ELLIPSE, [], FAR, MARGIN, E_QMIN, E_QMAX)
    qs = np.array([[5.0, 5.0, 0.0, 0.0, 0.0],     # free
                   [16.0, 5.0, 0.0, 0.0, 0.0],    # a > q_max
                   [5.0, 5.0, 0.0, 0.0, 11.0],    # θ > q_max
                   [5.0, 5.0, -501.0, 0.0, 0.0]])  # x < q_min
    np.testing.assert_array_equal(ch.collides(qs), [False, True, True, True])
    lo = E_QMIN.copy()
    lo[:2] = -1.0
    ch = CollisionChecker(ELLIPSE, [], FAR, MARGIN, lo, E_QMAX)
    assert bool(ch.collides(np.array([-0.5, 5.0, 0.0, 0.0, 0.0])))  # a < 0 is no ellipse


# ------------------------------------------------- conservativeness of the (a+m, b+m) ellipse


def offset_excess(a: float, b: float, m: float) -> float:
    """max over the offset curve at distance m of (x/(a+m))² + (y/(b+m))² (<= 1 if contained)."""
    t = np.linspace(0.0, TWO_PI, 20001)
    x, y = a * np.cos(t), b * np.sin(t)
    nx, ny = b * np.cos(t), a * np.sin(t)  # outward normal
    nn = np.hypot(nx, ny)
    ox, oy = x + m * nx / nn, y + m * ny / nn
    return float(np.max((ox / (a + m)) ** 2 + (oy / (b + m)) ** 2))


def test_offset_curve_of_a_circle_is_the_inflated_circle() -> None:
    assert offset_excess(5.0, 5.0, 1.0) == pytest.approx(1.0, abs=1e-12)


def test_offset_curve_lies_between_the_two_bounding_ellipses() -> None:
    """E(a+m, b+m) ⊆ E ⊕ disc(m) ⊆ E(a+λm, b+λm), λ = (a+b)/(2√(ab)) (the exact test's bracket).

    The first ellipse is not a superset (that was a bug): the offset curve pokes out of it.
    """
    for a in (1.0, 7.0, 14.0, 28.0):
        for b in (1.0, 7.0, 14.0, 28.0):
            for m in (0.1, 1.0, 3.0):
                t = np.linspace(0.0, TWO_PI, 4001)
                p = np.stack([a * np.cos(t), b * np.sin(t)], -1)
                n = np.stack([b * np.cos(t), a * np.sin(t)], -1)
                off = p + m * n / np.linalg.norm(n, axis=1, keepdims=True)
                lam = (a + b) / (2 * math.sqrt(a * b))
                assert np.all((off[:, 0] / (a + lam * m)) ** 2 + (off[:, 1] / (b + lam * m)) ** 2
                              <= 1.0 + 1e-9)
                # every point of E(a+m, b+m) is within m of E
                inner = np.stack([(a + m) * np.cos(t), (b + m) * np.sin(t)], -1)
                assert np.all(point_ellipse_distance(inner, a, b) <= m + 1e-9)
    assert offset_excess(28.0, 7.0, 1.0) > 1.0  # (a+m, b+m) alone would not be conservative


def test_obstacle_within_margin_of_thin_ellipse_is_reported() -> None:
    a, b = 28.0, 7.0
    q = np.array([a, 100.0, 100.0, 0.0])
    t = math.radians(26.0)  # where the (a+m, b+m) ellipse falls furthest inside the offset
    p = np.array([a * math.cos(t), b * math.sin(t)])
    n = np.array([b * math.cos(t), a * math.sin(t)])
    n /= np.linalg.norm(n)
    centre = q[1:3] + p + 0.9 * n  # a 2 cm square 0.89 m from the ellipse (inside m = 1)
    square = polygon(0, [centre + 0.01 * np.array(v) for v in
                         ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    d = min(float(point_ellipse_distance(v - q[1:3], a, b)) for v in square.vertices)
    assert 0.88 < d < 0.9
    ch = CollisionChecker(FIXED, [square], FAR, MARGIN, F_QMIN, F_QMAX)
    assert bool(ch.collides(q))


# ------------------------------------------------------------------- star shapes


def star_brute(q, o: Obstacle, n_bnd: int = 4096):
    """(distance from the true star shape to o by dense boundary samples, sample spacing,
    whether a probe point of o (vertex or centre) lies inside the shape)."""
    pts = STAR.boundary(q, n_bnd)
    gaps = np.linalg.norm(np.diff(pts, axis=0, append=pts[:1]), axis=1)
    d = float(np.min(o.distance(pts)))
    inside = bool(np.any(STAR.contains(probe_points(o), q)))
    return d, float(gaps.max()), inside


@settings_(10)
@given(st.integers(0, 2**32 - 1))
def test_star_never_false_negative_and_bounded_over_inflation(seed: int) -> None:
    rng = np.random.default_rng(seed)
    obstacles = [random_obstacle(rng, 0, rng.uniform(0, 60, 2))]
    checker = CollisionChecker(STAR, obstacles, FAR, MARGIN, S_QMIN, S_QMAX)
    qs = configs_near(rng, obstacles, 30, star_q)
    got = checker.collides(qs)
    tol = checker.star_tolerance(qs)
    assert tol.shape == (30,)
    o = obstacles[0]
    oc, orad = obstacle_radius(o)
    g_max = checker.rho_max
    for q, hit, h2 in zip(qs, got, tol, strict=True):
        if np.linalg.norm(q[3:5] - oc) - g_max - orad > MARGIN + h2 + 0.1:
            assert not hit  # bounding discs clearly apart
            continue
        d, spacing, probe_inside = star_brute(q, o)
        if probe_inside or d < MARGIN - 1e-9:
            assert hit, ("false negative", q.tolist(), o.to_wire(), d)
        elif d > MARGIN + h2 + spacing:
            assert not hit, ("over-inflated beyond h/2", q.tolist(), o.to_wire(), d, h2)


def test_star_containment_and_walls() -> None:
    q = np.array([10.0, 0.5, 0.0, 50.0, 50.0, 0.2])
    room = polygon(0, [[0, 0], [100, 0], [100, 100], [0, 100]])  # the star sits inside it
    square = polygon(1, [[49, 49], [51, 49], [51, 51], [49, 51]])  # inside the star
    for obs in (room, square):
        ch = CollisionChecker(STAR, [obs], FAR, MARGIN, S_QMIN, S_QMAX)
        assert bool(ch.collides(q))
    assert not bool(CollisionChecker(STAR, [], FAR, MARGIN, S_QMIN, S_QMAX).collides(q))
    bounds = (0.0, 0.0, 100.0, 100.0)
    ch = CollisionChecker(STAR, [], bounds, MARGIN, S_QMIN, S_QMAX)
    qs = np.array([q, [*q[:3], 5.0, 50.0, 0.2], [*q[:3], 50.0, 95.0, 0.2]])
    np.testing.assert_array_equal(ch.collides(qs), [False, True, True])


def test_star_with_a_circle_wholly_inside_collides() -> None:
    q = np.array([10.0, 0.5, 0.0, 50.0, 50.0, 0.2])
    ch = CollisionChecker(STAR, [circle(0, 50.0, 50.0, 1.0)], FAR, MARGIN, S_QMIN, S_QMAX)
    assert bool(ch.collides(q))


# ------------------------------------------------------------ point–ellipse distance


def brute_point_ellipse(p: np.ndarray, a: float, b: float) -> float:
    """Unsigned distance from p to the ellipse curve: a dense pass, then zooming in."""
    t = np.linspace(0.0, TWO_PI, 20000, endpoint=False)
    half = TWO_PI / 20000
    for _ in range(4):
        d = np.hypot(a * np.cos(t) - p[0], b * np.sin(t) - p[1])
        t0 = t[int(np.argmin(d))]
        t = np.linspace(t0 - 2 * half, t0 + 2 * half, 1001)
        half = 4 * half / 1000
    return float(np.min(np.hypot(a * np.cos(t) - p[0], b * np.sin(t) - p[1])))


@settings_(100)
@given(st.floats(0.2, 30.0), st.floats(0.2, 30.0), st.floats(0.0, TWO_PI),
       st.floats(1.0001, 4.0))
def test_point_ellipse_distance_exact_outside(a: float, b: float, ang: float,
                                              s: float) -> None:
    p = np.array([s * a * math.cos(ang), s * b * math.sin(ang)])
    d = float(point_ellipse_distance(p, a, b))
    want = brute_point_ellipse(p, a, b)
    assert d > 0
    assert d == pytest.approx(want, rel=1e-8, abs=1e-9)


@settings_(100)
@given(st.floats(0.5, 30.0), st.floats(0.5, 30.0), st.floats(0.01, 1.55),
       st.floats(0.02, 0.98), st.integers(0, 3))
def test_point_ellipse_distance_inside_off_axis(a: float, b: float, ang: float, s: float,
                                                quadrant: int) -> None:
    ang = ang + quadrant * math.pi / 2
    p = np.array([s * a * math.cos(ang), s * b * math.sin(ang)])
    d = float(point_ellipse_distance(p, a, b))
    want = brute_point_ellipse(p, a, b)
    assert d < 0
    assert -d == pytest.approx(want, rel=1e-6, abs=1e-8)


def test_point_ellipse_distance_on_axes_and_vectorized() -> None:
    a, b = 5.0, 2.0
    # on the axes inside the depth is an upper bound (horizontal/vertical distance)
    for p in ([0.0, 0.0], [3.0, 0.0], [4.9, 0.0], [0.0, 1.0], [0.0, 1.9]):
        d = -float(point_ellipse_distance(np.array(p), a, b))
        true = brute_point_ellipse(np.array(p), a, b)
        assert true - 1e-9 <= d <= min(a - abs(p[0]) if p[1] == 0 else np.inf,
                                        b - abs(p[1]) if p[0] == 0 else np.inf) + 1e-12
    # on the curve: zero; outside on the axes: exact
    assert abs(float(point_ellipse_distance(np.array([5.0, 0.0]), a, b))) < 1e-12
    assert float(point_ellipse_distance(np.array([7.0, 0.0]), a, b)) == pytest.approx(2.0)
    assert float(point_ellipse_distance(np.array([0.0, -3.0]), a, b)) == pytest.approx(1.0)
    # vectorized over points and axes
    rng = np.random.default_rng(3)
    pts = rng.uniform(-10, 10, (4, 6, 2))
    aa, bb = rng.uniform(1, 8, (4, 6)), rng.uniform(1, 8, (4, 6))
    got = point_ellipse_distance(pts, aa, bb)
    assert got.shape == (4, 6)
    for i in range(4):
        for j in range(6):
            assert got[i, j] == pytest.approx(
                float(point_ellipse_distance(pts[i, j], aa[i, j], bb[i, j])), rel=1e-12)


def test_segment_ellipse_distance_is_exact() -> None:
    """Closed form (endpoints, tangent points) against dense sampling along each segment.

    Every candidate is a true point-to-point distance, so the result never exceeds the dense
    minimum; the dense minimum exceeds the true one by at most half the sample spacing (the
    distance is 1-Lipschitz along the segment). Segments that meet the ellipse give 0.
    """
    rng = np.random.default_rng(11)
    k = 1000
    a, b = rng.uniform(0.5, 20.0, k), rng.uniform(0.5, 20.0, k)
    p0, p1 = rng.uniform(-40.0, 40.0, (k, 2)), rng.uniform(-40.0, 40.0, (k, 2))
    p1[:10] = p0[:10]  # degenerate segments: points
    got = segment_ellipse_distance(p0, p1, a, b)
    s = np.linspace(0.0, 1.0, 4001)
    pts = p0[:, None] + s[None, :, None] * (p1 - p0)[:, None]
    dense = np.maximum(point_ellipse_distance(pts, a[:, None], b[:, None]).min(1), 0.0)
    half_gap = 0.5 * np.hypot(*(p1 - p0).T) / 4000
    assert np.all(got <= dense + 1e-9)
    assert np.all(dense - got <= half_gap + 1e-9)
    assert np.any(got == 0.0) and np.any(got > 1.0)


# ----------------------------------------------------------------- planar primitives


def test_obstacle_signed_distance_and_polygon_tests() -> None:
    sq = polygon(0, [[0, 0], [4, 0], [4, 4], [0, 4]])
    p = np.array([[2.0, 2.0], [5.0, 2.0], [5.0, 5.0], [1.0, 2.0]])
    np.testing.assert_allclose(sq.distance(p), [-2.0, 1.0, math.sqrt(2), -1.0])
    c = circle(1, 0.0, 0.0, 2.0)
    np.testing.assert_allclose(c.distance(np.array([[0.0, 0.0], [3.0, 4.0]])), [-2.0, 3.0])
    np.testing.assert_array_equal(points_in_polygon(p, sq.vertices), [True, False, False, True])
    # concave (L-shaped) polygon: the notch is outside
    ell = polygon(2, [[0, 0], [4, 0], [4, 1], [1, 1], [1, 4], [0, 4]])
    np.testing.assert_array_equal(points_in_polygon(np.array([[0.5, 3.0], [3.0, 3.0]]),
                                                    ell.vertices), [True, False])
    edges = np.concatenate([sq.edges(), ell.edges()])
    owner = np.r_[np.zeros(4, int), np.ones(6, int)]
    got = points_in_polygons(np.array([[0.5, 3.0], [3.0, 3.0], [9.0, 9.0]]), edges, owner, 2)
    np.testing.assert_array_equal(got, [[True, True], [True, False], [False, False]])
    assert float(point_segment_distance(np.array([0.0, 1.0]), np.array([-1.0, 0.0]),
                                        np.array([1.0, 0.0]))) == pytest.approx(1.0)
    assert float(point_segment_distance(np.array([3.0, 0.0]), np.array([-1.0, 0.0]),
                                        np.array([1.0, 0.0]))) == pytest.approx(2.0)
    z = np.zeros(2)
    assert segments_intersect(z, np.array([2.0, 2.0]), np.array([0.0, 2.0]), np.array([2.0, 0]))
    assert not segments_intersect(z, np.array([1.0, 0.0]), np.array([0.0, 1.0]),
                                  np.array([1.0, 1.0]))


# ----------------------------------------------------------------------- clearance


@settings_(10)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["ellipse", "star"]))
def test_clearance_matches_brute_force_within_sample_gap(seed: int, kind: str) -> None:
    rng = np.random.default_rng(seed)
    shape, qmin, qmax, make_q = SHAPES[kind]
    bounds = (-20.0, -20.0, 100.0, 100.0)
    obstacles = [random_obstacle(rng, i, rng.uniform(0, 60, 2)) for i in range(3)]
    checker = CollisionChecker(shape, obstacles, bounds, MARGIN, qmin, qmax)
    for q in configs_near(rng, obstacles, 6, make_q):
        got = checker.clearance(q)
        coarse = shape.boundary(q, CLEARANCE_SAMPLES)
        h = float(np.max(np.linalg.norm(np.roll(coarse, -1, 0) - coarse, axis=1)))
        dense = shape.boundary(q, 1 << 14)
        fine = float(np.max(np.linalg.norm(np.roll(dense, -1, 0) - dense, axis=1)))
        walls = float(np.min([dense[:, 0] - bounds[0], bounds[2] - dense[:, 0],
                              dense[:, 1] - bounds[1], bounds[3] - dense[:, 1]]))
        dists = []
        for o in obstacles:
            oc, orad = obstacle_radius(o)
            if np.linalg.norm(oc - q[-3:-1]) - orad - checker.rho_max > walls:
                continue  # cannot be the nearest (a lower bound of its distance is larger)
            dists.append(float(np.min(o.distance(dense))))
        probe_in = any(np.any(shape.contains(probe_points(o), q)) for o in obstacles)
        want = min([walls, *dists])
        if not probe_in and want > fine:  # clearly no overlap: the sampled distance
            assert want - fine / 2 - 1e-9 <= got <= want + h / 2 + 1e-9, (q.tolist(), got, want)
        elif probe_in or want < -h:  # clearly overlapping
            assert got < 0, (q.tolist(), got, want)


@settings_(25)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["ellipse", "fixed"]))
def test_ellipse_clearance_is_exact_and_never_optimistic(seed: int, kind: str) -> None:
    """The exact path for ellipses: never above the true clearance (a dense boundary sampling
    can only overestimate it), never below it by more than the dense sample gap, and taken
    whenever the shape is clear; overlaps fall back to sampling (negative)."""
    rng = np.random.default_rng(seed)
    shape, qmin, qmax, make_q = SHAPES[kind]
    bounds = (-20.0, -20.0, 100.0, 100.0)
    obstacles = [random_obstacle(rng, i, rng.uniform(0, 60, 2)) for i in range(4)]
    checker = CollisionChecker(shape, obstacles, bounds, MARGIN, qmin, qmax)
    for q in configs_near(rng, obstacles, 12, make_q):
        got = checker.clearance(q)
        exact = checker._ellipse_clearance(q, checker.obstacles)
        dense = shape.boundary(q, 1 << 14)
        fine = float(np.max(np.linalg.norm(np.roll(dense, -1, 0) - dense, axis=1)))
        want = min([float(np.min([dense[:, 0] - bounds[0], bounds[2] - dense[:, 0],
                                  dense[:, 1] - bounds[1], bounds[3] - dense[:, 1]])),
                    *(float(np.min(o.distance(dense))) for o in obstacles)])
        probe_in = any(np.any(shape.contains(probe_points(o), q)) for o in obstacles)
        if exact is not None:
            assert got == exact
            assert want - fine / 2 - 1e-9 <= got <= want + 1e-9, (q.tolist(), got, want)
        if not probe_in and want > fine:  # clearly clear: the exact path must be taken
            assert exact is not None, q.tolist()
        elif probe_in or want < -fine:  # clearly overlapping
            assert exact is None and got < 0, (q.tolist(), got, want)


@settings_(20)
@given(st.integers(0, 2**32 - 1))
def test_point_ellipse_distance_outside_matches_vectorized(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(0.5, 20.0, 2)
    p = rng.uniform(-60.0, 60.0, (50, 2))
    p = np.vstack([p, [[a + 1.0, 0.0], [0.0, -b - 2.0], [a * 1.0001, 0.0]]])  # on the axes
    outside = (p[:, 0] / a) ** 2 + (p[:, 1] / b) ** 2 > 1.0
    want = point_ellipse_distance(p[outside], a, b)
    got = [point_ellipse_distance_outside(x, y, a, b) for x, y in p[outside]]
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


def test_clearance_simple_values() -> None:
    bounds = (0.0, 0.0, 100.0, 100.0)
    ch = CollisionChecker(ELLIPSE, [circle(0, 70.0, 50.0, 5.0)], bounds, MARGIN, E_QMIN,
                          E_QMAX)
    # circle of radius 10 at (50, 50): 5 to the disc, 40 to the walls
    assert ch.clearance(np.array([10.0, 10.0, 50.0, 50.0, 0.0])) == pytest.approx(5.0, abs=1e-6)
    assert ch.clearance(np.array([10.0, 10.0, 50.0, 50.0, 0.0]), obstacles=[]) == \
        pytest.approx(40.0, abs=1e-6)
    assert ch._ellipse_clearance(np.array([10.0, 10.0, 50.0, 50.0, 0.0]), ch.obstacles) == \
        pytest.approx(5.0, abs=1e-9)  # the exact path
    # overlapping: negative
    assert ch.clearance(np.array([10.0, 10.0, 60.0, 50.0, 0.0])) < 0
    # a square: nearest to an edge's inside (tangent line), then to a vertex
    sq = CollisionChecker(ELLIPSE, [polygon(0, [[70, 40], [80, 40], [80, 60], [70, 60]])],
                          bounds, MARGIN, E_QMIN, E_QMAX)
    assert sq.clearance(np.array([10.0, 5.0, 50.0, 50.0, 0.0])) == pytest.approx(10.0, abs=1e-9)
    assert sq.clearance(np.array([10.0, 5.0, 50.0, 50.0, math.pi / 2])) == \
        pytest.approx(15.0, abs=1e-9)
    want = float(point_ellipse_distance(np.array([20.0, 15.0]), 10.0, 5.0))  # vertex (70, 65)
    sq2 = CollisionChecker(ELLIPSE, [polygon(0, [[70, 65], [80, 65], [80, 75], [70, 75]])],
                           bounds, MARGIN, E_QMIN, E_QMAX)
    assert sq2.clearance(np.array([10.0, 5.0, 50.0, 50.0, 0.0])) == pytest.approx(want, abs=1e-9)


# ---------------------------------------------------------------------------- sweeps


def thin_wall_world(shape, qmin, qmax):
    wall = polygon(0, [[100.0, 20.0], [100.4, 20.0], [100.4, 180.0], [100.0, 180.0]])
    assert 0.4 < MARGIN
    return CollisionChecker(shape, [wall], (0.0, 0.0, 200.0, 200.0), MARGIN, qmin, qmax)


@pytest.mark.parametrize("kind", ["fixed", "star"])
@pytest.mark.parametrize("speed", [20.0, 150.0, 2000.0])
def test_fast_sweep_across_thin_wall_is_caught(kind: str, speed: float) -> None:
    if kind == "fixed":
        shape, qmin, qmax = FIXED, F_QMIN, F_QMAX
        q0, q1 = np.array([14.0, 50.0, 100.0, 0.0]), np.array([14.0, 150.0, 100.0, 0.0])
    else:
        shape, qmin, qmax = STAR, S_QMIN, S_QMAX
        q0 = np.array([10.0, 0.0, 0.0, 50.0, 100.0, 0.0])
        q1 = np.array([10.0, 0.0, 0.0, 150.0, 100.0, 0.0])
    checker = thin_wall_world(shape, qmin, qmax)
    v = (q1 - q0) * speed / 100.0
    plan = Plan.from_controls(0.0, q0, v, [100.0 / speed], np.zeros((1, len(q0))))
    np.testing.assert_allclose(plan.end_state()[0], q1, atol=1e-9)
    # the start and end configurations (the only breakpoints) are free
    assert not np.any(checker.collides(np.stack([q0, q1])))
    t_hit = checker.first_collision(plan)
    assert t_hit is not None
    assert not checker.plan_free(plan)
    # it is a check time where the inflated shape collides, and the true shape has not yet
    # reached the wall (its right-most point is at x0 + r(t))
    assert bool(checker.collides(plan.state(t_hit)[0]))
    reach = float(np.max(shape.boundary(q0, 4096)[:, 0])) - q0[-3]
    t_touch = (100.0 - reach - q0[-3]) / v[-3]
    assert t_hit <= t_touch + 1e-9
    # and every earlier check time is free
    times = checker.sweep_times(plan)
    early = times[times < t_hit]
    assert not np.any(checker.collides(plan.state(early)[0]))
    # checking only after the wall is passed finds nothing
    back = q0[-3] - float(np.min(shape.boundary(q0, 4096)[:, 0]))
    t_past = (100.4 + back + MARGIN + 0.5 - q0[-3]) / v[-3]
    assert checker.first_collision(plan, t_from=t_past) is None


@functools.cache
def free_checker(kind: str) -> CollisionChecker:
    shape, qmin, qmax = (FIXED, F_QMIN, F_QMAX) if kind == "fixed" else (STAR, S_QMIN, S_QMAX)
    return CollisionChecker(shape, [], FAR, MARGIN, qmin, qmax)


def random_plan(rng, q0, n_seg: int, v_scale, a_scale) -> Plan:
    d = rng.uniform(0.05, 2.0, n_seg)
    acc = rng.uniform(-1, 1, (n_seg, len(q0))) * a_scale
    v0 = rng.uniform(-1, 1, len(q0)) * v_scale
    return Plan.from_controls(rng.uniform(-5, 5), q0, v0, d, acc)


@settings_(40)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["fixed", "star"]),
       st.one_of(st.none(), st.floats(-1.0, 1.0)))
def test_sweep_times_spacing_and_breakpoints(seed: int, kind: str, t_frac) -> None:
    rng = np.random.default_rng(seed)
    if kind == "fixed":
        q0 = np.array([14.0, 50.0, 50.0, 0.0])
        vs, acs = np.array([1.0, 5.0, 5.0, 0.2]), np.array([0.5, 2.0, 2.0, 0.1])
    else:
        q0 = np.array([10.0, 0.0, 0.0, 50.0, 50.0, 0.0])
        vs, acs = np.array([0.5, 0.3, 0.3, 5.0, 5.0, 0.2]), np.array([0.2, 0.1, 0.1, 2, 2, 0.1])
    checker = free_checker(kind)
    plan = random_plan(rng, q0, int(rng.integers(1, 8)), vs, acs)
    t_from = None if t_frac is None else plan.t0 + t_frac * 1.2 * plan.duration
    times = checker.sweep_times(plan, t_from)
    steps = checker.sweep_step(plan.segment_velocity_bounds())
    assert steps.shape == (plan.m,)
    start = plan.t0 if t_from is None else min(max(plan.t0, t_from), plan.tf)
    assert times[0] == pytest.approx(start)
    assert times[-1] == plan.tf
    assert np.all(np.diff(times) > 0)
    # every breakpoint after the start is a check time
    for tb in plan.t[plan.t > start]:
        assert np.min(np.abs(times - tb)) < 1e-9
    # consecutive check times inside a segment are at most δt apart
    seg = np.clip(np.searchsorted(plan.t, times[:-1], side="right") - 1, 0, plan.m - 1)
    assert np.all(np.diff(times) <= steps[seg] * (1 + 1e-12) + 1e-12)


@settings_(30)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["fixed", "star"]))
def test_sweep_step_bounds_how_far_any_point_of_the_region_moves(seed: int, kind: str) -> None:
    """Between two checks ``δt`` apart no point (r, φ) of the region moves more than m."""
    rng = np.random.default_rng(seed)
    if kind == "fixed":
        shape, qmin, qmax = FIXED, F_QMIN, F_QMAX
        q0, vs = np.array([14.0, 0.0, 0.0, 0.0]), np.array([1.5, 3.0, 3.0, 0.15])
    else:
        shape, qmin, qmax = STAR, S_QMIN, S_QMAX
        q0, vs = np.array([10.0, 0.0, 0.0, 0.0, 0.0, 0.0]), np.array([0.4, 0.3, 0.3, 3, 3, 0.15])
    checker = free_checker(kind)
    plan = Plan.from_controls(0.0, q0, rng.uniform(-1, 1, len(q0)) * vs, [2.0],
                              np.zeros((1, len(q0))))
    q_lo, q_hi = plan.position_range()
    assert np.all(q_lo[: shape.n_c] >= qmin[: shape.n_c])
    assert np.all(q_hi[: shape.n_c] <= qmax[: shape.n_c])
    dt = float(checker.sweep_step(plan.segment_velocity_bounds())[0])
    t = np.linspace(0.0, 2.0 - dt, 40)
    qa, qb = plan.state(t)[0], plan.state(t + dt)[0]
    r = np.linspace(0.0, 1.0, 5)[:, None]
    phi = np.linspace(0.0, TWO_PI, 181)
    pa = qa[:, None, None, -3:-1] + r[None, ..., None] * (shape.boundary(qa, phi=phi)
                                                         - qa[:, None, -3:-1])[:, None]
    pb = qb[:, None, None, -3:-1] + r[None, ..., None] * (shape.boundary(qb, phi=phi)
                                                         - qb[:, None, -3:-1])[:, None]
    moved = np.linalg.norm(pb - pa, axis=-1).max()
    assert moved <= MARGIN * (1 + 1e-9)
    assert moved >= 0.1 * MARGIN  # the bound is not absurdly loose
