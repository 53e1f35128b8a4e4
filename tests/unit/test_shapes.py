"""Tests of core.model.shapes: the polar radius g, its analytic derivatives, areas and frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.model.shapes import (
    TWO_PI,
    Ellipse,
    EllipseFixedArea,
    FourierStar,
    Shape,
    make_shape,
    rotation,
)

SETTINGS = settings(derandomize=True, deadline=None, max_examples=60)

AREA = math.pi * 14.0**2
ELLIPSE = Ellipse()
FIXED = EllipseFixedArea(area_value=AREA)
# c0 + harmonics up to 3; q_C = [c0, α1, β2]; |other coefficients| sum to 1.7, so with
# c0 >= 8, |α1|, |β2| <= 1.5 the radius stays >= 3.3 > 0.
STAR = FourierStar(coeffs=(10.0, 1.0, -0.5, 0.8, 0.3, 0.0, 0.4), vary=(0, 1, 4))

SHAPES = {"ellipse": ELLIPSE, "fixed": FIXED, "star": STAR}


def qc_strategy(name: str):
    f = st.floats
    if name == "ellipse":
        return st.tuples(f(0.5, 30.0), f(0.5, 30.0))
    if name == "fixed":
        return st.tuples(f(3.0, 40.0))
    return st.tuples(f(8.0, 12.0), f(-1.5, 1.5), f(-1.5, 1.5))


def q_strategy(name: str):
    pose = st.tuples(st.floats(-100.0, 100.0), st.floats(-100.0, 100.0),
                     st.floats(-7.0, 7.0))
    return st.tuples(qc_strategy(name), pose).map(lambda t: np.array([*t[0], *t[1]]))


def any_shape_and_qc():
    return st.sampled_from(sorted(SHAPES)).flatmap(
        lambda name: st.tuples(st.just(name), qc_strategy(name).map(np.array)))


def any_shape_and_q():
    return st.sampled_from(sorted(SHAPES)).flatmap(
        lambda name: st.tuples(st.just(name), q_strategy(name)))


PHI = np.linspace(0.0, TWO_PI, 97)  # includes 0 and 2π and the axes (multiples of π/2)


# ------------------------------------------------------------------------- derivatives


@SETTINGS
@given(any_shape_and_qc())
def test_dg_dphi_matches_central_difference(case) -> None:
    name, qc = case
    s = SHAPES[name]
    h = 1e-6
    fd = (s.g(PHI + h, qc) - s.g(PHI - h, qc)) / (2 * h)
    an = s.dg_dphi(PHI, qc)
    scale = 1.0 + np.max(np.abs(s.g(PHI, qc)))
    np.testing.assert_allclose(an, fd, rtol=1e-5, atol=1e-6 * scale)


@SETTINGS
@given(any_shape_and_qc())
def test_dg_dqc_matches_central_difference(case) -> None:
    name, qc = case
    s = SHAPES[name]
    an = s.dg_dqc(PHI, qc)
    assert an.shape == PHI.shape + (s.n_c,)
    for j in range(s.n_c):
        h = 1e-6 * max(1.0, abs(qc[j]))
        e = np.zeros(s.n_c)
        e[j] = h
        fd = (s.g(PHI, qc + e) - s.g(PHI, qc - e)) / (2 * h)
        scale = 1.0 + np.max(np.abs(fd))
        np.testing.assert_allclose(an[:, j], fd, rtol=1e-5, atol=1e-6 * scale)


def test_fixed_area_jacobian_is_the_chain_rule_of_b_equals_area_over_pi_a() -> None:
    a = np.array([3.0, 14.0, 28.0])
    b = AREA / (math.pi * a)
    _, b_impl = FIXED.axes(a[:, None])
    np.testing.assert_allclose(b_impl, b, rtol=1e-15)
    jac = FIXED.axes_jacobian(a[:, None])
    assert jac.shape == (3, 2, 1)
    np.testing.assert_allclose(jac[:, 0, 0], 1.0)
    np.testing.assert_allclose(jac[:, 1, 0], -AREA / (math.pi * a**2), rtol=1e-14)


# ------------------------------------------------------------------------------- areas


def numeric_area(s: Shape, qc: np.ndarray, k: int = 4096) -> float:
    # the trapezoid rule on a periodic uniform grid is spectrally accurate
    phi = np.linspace(0.0, TWO_PI, k, endpoint=False)
    return 0.5 * float(np.sum(s.g(phi, qc) ** 2)) * (TWO_PI / k)


@SETTINGS
@given(any_shape_and_qc())
def test_area_matches_half_integral_of_g_squared(case) -> None:
    name, qc = case
    s = SHAPES[name]
    assert float(s.area(qc)) == pytest.approx(numeric_area(s, qc), rel=1e-9)


@SETTINGS
@given(st.floats(1e-3, 1e3), st.floats(1.0, 2000.0))
def test_fixed_area_kind_keeps_its_area_for_every_a(a: float, area: float) -> None:
    s = EllipseFixedArea(area_value=area)
    qc = np.array([a])
    assert float(s.area(qc)) == area  # exactly, whatever a (even absurd aspect ratios)
    # numerically: aspect ratios up to 25:1 (the trapezoid rule needs resolution at the tips)
    a_ok = float(np.clip(a, 0.2, 5.0)) * math.sqrt(area / math.pi)
    assert numeric_area(s, np.array([a_ok]), k=1 << 14) == pytest.approx(area, rel=1e-9)
    aa, bb = s.axes(qc)
    assert math.pi * float(aa) * float(bb) == pytest.approx(area, rel=1e-14)


def test_circle_radius_and_known_values() -> None:
    np.testing.assert_allclose(ELLIPSE.g(PHI, np.array([3.0, 3.0])), 3.0)
    np.testing.assert_allclose(FIXED.g(PHI, np.array([14.0])), 14.0, rtol=1e-14)
    # ellipse vertices: g(0) = a, g(π/2) = b
    assert float(ELLIPSE.g(0.0, np.array([5.0, 2.0]))) == pytest.approx(5.0)
    assert float(ELLIPSE.g(math.pi / 2, np.array([5.0, 2.0]))) == pytest.approx(2.0)
    # the Fourier series at φ = 0 is the sum of the cosine coefficients
    qc = np.array([10.0, 1.0, 0.3])
    assert float(STAR.g(0.0, qc)) == pytest.approx(10.0 + 1.0 + 0.8 + 0.0)


# ---------------------------------------------------------------------- frames, contains


def wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + math.pi) % TWO_PI - math.pi


@SETTINGS
@given(any_shape_and_q(), st.integers(3, 300))
def test_boundary_points_map_back_to_g_phi(case, k: int) -> None:
    name, q = case
    s = SHAPES[name]
    pts = s.boundary(q, k)
    assert pts.shape == (k, 2)
    phi = np.linspace(0.0, TWO_PI, k, endpoint=False)
    rho, phi_back = s.to_body(pts, q)
    # documented as [0, 2π); np.mod(-1e-17, 2π) rounds to exactly 2π, so allow the closed end
    assert np.all((phi_back >= 0.0) & (phi_back <= TWO_PI))
    np.testing.assert_allclose(rho, s.g(phi, q[: s.n_c]), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(wrap(phi_back - phi), 0.0, atol=1e-9)
    # explicit φ argument: the same formula Φ(φ, q) = C + R(θ) g [cos φ, sin φ]
    phis = np.array([0.1, 2.0, 5.5])
    got = s.boundary(q, phi=phis)
    qc, c, th = q[: s.n_c], q[s.n_c:s.n_c + 2], q[s.n_c + 2]
    g = s.g(phis, qc)
    want = c + (rotation(th) @ np.stack([g * np.cos(phis), g * np.sin(phis)])).T
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)


def test_rotation_is_a_proper_rotation() -> None:
    th = np.array([0.0, 0.3, -2.0, math.pi])
    r = rotation(th)
    assert r.shape == (4, 2, 2)
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(2), r.shape),
                               atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(r), 1.0)
    np.testing.assert_allclose(rotation(0.3) @ [1.0, 0.0], [math.cos(0.3), math.sin(0.3)])


@SETTINGS
@given(any_shape_and_q(), st.integers(0, 2**32 - 1), st.floats(0.0, 3.0))
def test_contains_agrees_with_rho_below_g(case, seed: int, margin: float) -> None:
    name, q = case
    s = SHAPES[name]
    rng = np.random.default_rng(seed)
    qc, c, th = q[: s.n_c], q[s.n_c:s.n_c + 2], q[s.n_c + 2]
    reach = float(np.max(s.g(PHI, qc))) + margin
    p = c + rng.uniform(-1.5 * reach, 1.5 * reach, (400, 2))
    # independent body-frame polar coordinates: rotate by -θ
    d = p - c
    bx = math.cos(th) * d[:, 0] + math.sin(th) * d[:, 1]
    by = -math.sin(th) * d[:, 0] + math.cos(th) * d[:, 1]
    rho, phi = np.hypot(bx, by), np.arctan2(by, bx)
    gap = rho - (s.g(phi, qc) + margin)
    clear = np.abs(gap) > 1e-9 * (1.0 + reach)
    got = s.contains(p, q, margin=margin)
    np.testing.assert_array_equal(got[clear], gap[clear] <= 0.0)
    assert np.any(got) and not np.all(got)  # the sample straddles the boundary
    # the centre is inside, boundary points are inside (closed region)
    assert bool(s.contains(c, q))
    inner = c + 0.999 * (s.boundary(q, 64) - c)
    assert np.all(s.contains(inner, q))


# ----------------------------------------------------------------------------- vectorized


@SETTINGS
@given(st.sampled_from(sorted(SHAPES)), st.integers(0, 2**32 - 1))
def test_vectorized_calls_equal_per_config_loops(name: str, seed: int) -> None:
    s = SHAPES[name]
    rng = np.random.default_rng(seed)
    if name == "ellipse":
        qc = rng.uniform(0.5, 30.0, (2, 3, 2))
    elif name == "fixed":
        qc = rng.uniform(3.0, 40.0, (2, 3, 1))
    else:
        qc = np.stack([rng.uniform(8, 12, (2, 3)), rng.uniform(-1.5, 1.5, (2, 3)),
                       rng.uniform(-1.5, 1.5, (2, 3))], -1)
    pose = np.concatenate([rng.uniform(-50, 50, (2, 3, 2)), rng.uniform(-4, 4, (2, 3, 1))], -1)
    q = np.concatenate([qc, pose], -1)  # (2, 3, n)
    assert q.shape[-1] == s.n
    phi = rng.uniform(0, TWO_PI, (2, 3, 5))
    pts = rng.uniform(-80, 80, (2, 3, 7, 2))

    g = s.g(phi, qc[..., None, :])
    dphi = s.dg_dphi(phi, qc[..., None, :])
    dqc = s.dg_dqc(phi, qc[..., None, :])
    area = s.area(qc)
    valid = s.valid_qc(qc)
    bnd = s.boundary(q, 16)
    rho, ang = s.to_body(pts, q[..., None, :])
    inside = s.contains(pts, q[..., None, :], margin=0.5)
    assert g.shape == dphi.shape == (2, 3, 5)
    assert dqc.shape == (2, 3, 5, s.n_c)
    assert area.shape == valid.shape == (2, 3)
    assert bnd.shape == (2, 3, 16, 2)
    assert rho.shape == ang.shape == inside.shape == (2, 3, 7)
    for i in range(2):
        for j in range(3):
            np.testing.assert_allclose(g[i, j], s.g(phi[i, j], qc[i, j]), rtol=1e-14)
            np.testing.assert_allclose(dphi[i, j], s.dg_dphi(phi[i, j], qc[i, j]),
                                       rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(dqc[i, j], s.dg_dqc(phi[i, j], qc[i, j]), rtol=1e-14)
            assert float(area[i, j]) == pytest.approx(float(s.area(qc[i, j])), rel=1e-15)
            assert bool(valid[i, j]) == bool(s.valid_qc(qc[i, j]))
            np.testing.assert_allclose(bnd[i, j], s.boundary(q[i, j], 16), rtol=1e-14,
                                       atol=1e-12)
            r1, a1 = s.to_body(pts[i, j], q[i, j])
            np.testing.assert_allclose(rho[i, j], r1, rtol=1e-14)
            np.testing.assert_allclose(ang[i, j], a1, rtol=1e-14)
            np.testing.assert_array_equal(inside[i, j], s.contains(pts[i, j], q[i, j], 0.5))


def test_valid_qc() -> None:
    assert ELLIPSE.valid_qc(np.array([1.0, 2.0]))
    assert not ELLIPSE.valid_qc(np.array([0.0, 2.0]))
    assert not ELLIPSE.valid_qc(np.array([1.0, -2.0]))
    assert FIXED.valid_qc(np.array([0.1]))
    assert not FIXED.valid_qc(np.array([-1.0]))
    assert STAR.valid_qc(np.array([10.0, 0.0, 0.0]))
    # c0 = 1 with α1 = 1.5: the radius dips below zero somewhere
    assert not STAR.valid_qc(np.array([1.0, 1.5, 0.0]))
    np.testing.assert_array_equal(
        STAR.valid_qc(np.array([[10.0, 0.0, 0.0], [0.5, 0.0, 0.0]])), [True, False])


def test_dimensions_and_kinds() -> None:
    assert (ELLIPSE.kind, ELLIPSE.n_c, ELLIPSE.n) == ("ellipse", 2, 5)
    assert (FIXED.kind, FIXED.n_c, FIXED.n) == ("ellipse_fixed_area", 1, 4)
    assert (STAR.kind, STAR.n_c, STAR.n) == ("star", 3, 6)
    q = np.array([10.0, 0.5, 0.2, 3.0, 4.0, 0.7])
    qc, c, th = STAR.split(q)
    np.testing.assert_array_equal(qc, [10.0, 0.5, 0.2])
    np.testing.assert_array_equal(c, [3.0, 4.0])
    assert th == 0.7


def test_radius_bounds_bound_g_and_its_qc_derivative() -> None:
    for s, lo, hi in ((ELLIPSE, [2.0, 3.0], [10.0, 12.0]), (FIXED, [7.0], [28.0]),
                      (STAR, [8.0, -1.5, -1.5], [12.0, 1.5, 1.5])):
        lo, hi = np.array(lo), np.array(hi)
        g_max, dg_max = s.radius_bounds(lo, hi)
        g_min = s.radius_lower_bound(lo, hi)
        rng = np.random.default_rng(0)
        qc = rng.uniform(lo, hi, (2000, len(lo)))
        phi = rng.uniform(0, TWO_PI, 2000)
        g = s.g(phi, qc)
        assert g.max() <= g_max and g.min() >= g_min
        assert np.all(np.abs(s.dg_dqc(phi, qc)) <= dg_max)


# ---------------------------------------------------------------------------- make_shape


def test_make_shape_builds_each_kind() -> None:
    assert isinstance(make_shape("ellipse"), Ellipse)
    s = make_shape("ellipse_fixed_area", area=10)
    assert isinstance(s, EllipseFixedArea) and s.area_value == 10.0
    s = make_shape("star", coeffs=[5, 1, 0], vary=[0, 2])
    assert isinstance(s, FourierStar)
    assert s.coeffs == (5.0, 1.0, 0.0) and s.vary == (0, 2) and s.n_c == 2


@pytest.mark.parametrize(("kind", "kwargs", "match"), [
    ("hexagon", {}, "unknown shape kind 'hexagon'"),
    ("", {}, "unknown shape kind"),
    ("ellipse_fixed_area", {}, "positive area"),
    ("ellipse_fixed_area", {"area": 0.0}, "positive area"),
    ("ellipse_fixed_area", {"area": -3.0}, "positive area"),
    ("ellipse_fixed_area", {"area": float("nan")}, "positive area"),
    ("star", {}, "fourier"),
    ("star", {"coeffs": [1.0]}, "vary"),
    ("star", {"coeffs": [], "vary": [0]}, "fourier"),
    ("star", {"coeffs": [1.0], "vary": []}, "vary"),
])
def test_make_shape_errors(kind: str, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_shape(kind, **kwargs)
