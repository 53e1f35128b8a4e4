"""The ring controller (Eq. 8–10): unit properties and convergence rates measured from metrics."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from core.model.config import parse
from core.model.shapes import Ellipse, EllipseFixedArea
from core.model.trajectory import Plan
from core.team.controller import Gains, command, control
from ringfence.sim import Simulation

GAINS = Gains(omega=0.2, k_rho=1.0, k_phi=1.0, v_max=50.0)


def test_on_boundary_evenly_spaced_moves_tangentially_at_omega():
    sh = Ellipse()
    q = np.array([10.0, 10.0, 3.0, -2.0, 0.7])  # a circle of radius 10 at (3, -2)
    n = 5
    phi = np.arange(n) * 2 * math.pi / n
    p = np.stack([10 * np.cos(phi + 0.7), 10 * np.sin(phi + 0.7)], -1) + [3.0, -2.0]
    cmd = control(sh, p, np.roll(phi, 1), np.roll(phi, -1), q, np.zeros(5), GAINS)
    np.testing.assert_allclose(cmd.e_phi, 0.0, atol=1e-12)
    np.testing.assert_allclose(cmd.e_drho, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(cmd.w, axis=1), 10 * 0.2, rtol=1e-12)
    radial = np.sum(cmd.w * (p - [3.0, -2.0]), axis=1)
    np.testing.assert_allclose(radial, 0.0, atol=1e-9)


def test_feedforward_follows_translation_rotation_and_deformation():
    """A robot on the boundary at its neighbours' mean keeps its body coordinates (ρ = g, φ)."""
    sh = EllipseFixedArea(area_value=300.0)
    q = np.array([12.0, 5.0, 6.0, 0.3])
    qd = np.array([0.4, 1.5, -0.7, 0.05])
    phi = np.array([0.4, 2.0, 4.1])
    rho = sh.g(phi, q[:1])
    p = sh.boundary(q, phi=phi)
    g = Gains(omega=0.0, k_rho=1.0, k_phi=1.0, v_max=1e9)
    cmd = control(sh, p, phi - 0.5, phi + 0.5, q, qd, g)
    h = 1e-6  # where the boundary point at fixed φ moves under q̇
    expect = (sh.boundary(q + h * qd, phi=phi) - sh.boundary(q - h * qd, phi=phi)) / (2 * h)
    np.testing.assert_allclose(cmd.w, expect, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(cmd.rho, rho, rtol=1e-12)


def test_neighbour_mean_is_taken_on_the_circle():
    sh = Ellipse()
    q = np.array([5.0, 5.0, 0.0, 0.0, 0.0])
    # robot at 6.2 rad, neighbours at 5.9 (behind) and 0.2 (ahead, across 2π): mean is 6.333
    phi_i = 6.2
    p = np.array([[5 * math.cos(phi_i), 5 * math.sin(phi_i)]])
    cmd = control(sh, p, [5.9], [0.2], q, np.zeros(5), GAINS)
    mean = (5.9 + 0.2 + 2 * math.pi) / 2
    assert cmd.e_phi[0] == pytest.approx(mean - phi_i, abs=1e-9)
    # N = 2: the only neighbour is both prev and next: e_φ is half the gap difference
    cmd2 = control(sh, p, [1.0], [1.0], q, np.zeros(5), GAINS)
    gap_ahead = (1.0 - phi_i) % (2 * math.pi)
    gap_behind = (phi_i - 1.0) % (2 * math.pi)
    assert cmd2.e_phi[0] == pytest.approx(0.5 * (gap_ahead - gap_behind), abs=1e-9)


def test_speed_is_saturated_keeping_direction():
    sh = Ellipse()
    q = np.array([5.0, 5.0, 0.0, 0.0, 0.0])
    g = Gains(omega=0.2, k_rho=1.0, k_phi=1.0, v_max=0.5)
    p = np.array([[40.0, 0.0]])
    cmd = control(sh, p, [0.0], [0.0], q, np.zeros(5), g)
    assert np.linalg.norm(cmd.w[0]) == pytest.approx(0.5)
    assert cmd.saturated[0]
    assert cmd.w[0, 0] < 0  # heading back toward the boundary


def _scenario(robots: int, *, noise: bool = False, k_phi: float = 1.0) -> dict:
    with open("configs/paper.toml", "rb") as f:
        data = tomllib.load(f)
    data["team"]["robots"] = robots
    data["team"]["k_phi"] = k_phi
    if not noise:
        data["noise"] = {"mean_error": 0.0, "max_error": 0.0}
    data["faults"] = []
    return data


def _run_static(data: dict, seconds: float, seed: int = 3) -> np.ndarray:
    """Robots on the resting start shape; returns metrics rows as an array."""
    scen = parse(data, "test")
    sim = Simulation(scen, seed=seed, noise=scen.noise.mean_error > 0,
                     plan=Plan.rest(0.0, scen.shape.start))
    sim.next_round = math.inf  # no planning: the shape rests
    while sim.t < seconds:
        sim.step()
    return np.array(sim.rows)


def _rate(t: np.ndarray, err: np.ndarray, lo: float, hi: float) -> float:
    """Exponential decay rate of err(t), a least-squares fit of log err on [lo, hi]."""
    m = (t >= lo) & (t <= hi) & (err > 1e-10)
    slope = np.polyfit(t[m], np.log(err[m]), 1)[0]
    return -slope


@pytest.mark.parametrize("n", [3, 5, 8])
def test_convergence_rates_match_theory(n):
    """No noise: |ρ − ρ*| decays at K_ρ; the spacing error at K_φ (1 − cos(2π/N)).

    Both measured from the metrics (``e_rho`` = ½(ρ−ρ*)², ``e_phi``) and compared within 10%.
    The discrete controller at ``dt`` has the exact rates ``−ln(1 − k·dt)/dt``.
    """
    data = _scenario(n)
    dt, k_rho, k_phi = data["world"]["dt"], data["team"]["k_rho"], data["team"]["k_phi"]
    lam = k_phi * (1 - math.cos(2 * math.pi / n))
    horizon = min(60.0, 14.0 / lam)
    rows = _run_static(data, horizon)
    ts = np.unique(rows[:, 0])
    by_t = rows[:, 0].searchsorted(ts)
    # worst robot per tick
    radial = np.maximum.reduceat(np.sqrt(2 * rows[:, 2]), by_t)
    spacing = np.maximum.reduceat(np.abs(rows[:, 4]), by_t)
    r_rate = _rate(ts, radial, 0.5, 3.5)  # before the O(dt²) chord drift of held commands
    s_rate = _rate(ts, spacing, 0.3 * horizon, 0.9 * horizon)
    r_expect = -math.log(1 - k_rho * dt) / dt
    s_expect = -math.log(1 - lam * dt) / dt
    assert r_rate == pytest.approx(r_expect, rel=0.10), (r_rate, r_expect)
    assert s_rate == pytest.approx(s_expect, rel=0.10), (s_rate, s_expect)
    assert spacing[-1] < 1e-3 * spacing[0]


def test_with_paper_noise_errors_fall_to_noise_level_within_20s():
    """N = 5 with the paper's noise: after 20 s the true errors sit at the noise floor.

    A first-order loop with gain k and step dt driven by white position noise σ keeps a
    stationary spread of σ·sqrt(k·dt/(2 − k·dt)); we allow 3x that floor (relative to ρ* for
    e_δρ, in angle for e_φ) and require the start to be far above it.
    """
    data = _scenario(5, noise=True)
    rows = _run_static(data, 40.0, seed=11)
    scen = parse(data, "test")
    dt = scen.world.dt
    sigma = scen.noise.sigma
    rho = scen.shape.start[0]
    floor_rho = sigma * math.sqrt(scen.team.k_rho * dt / (2 - scen.team.k_rho * dt)) / rho
    floor_phi = (sigma / rho) * math.sqrt(scen.team.k_phi * dt / (2 - scen.team.k_phi * dt))
    t = rows[:, 0]
    late = t >= 20.0
    early = t < 1.0
    drho_late = np.sqrt(np.mean(rows[late, 3] ** 2))
    phi_late = np.sqrt(np.mean(rows[late, 4] ** 2))
    assert drho_late < 3 * floor_rho, (drho_late, floor_rho)
    assert phi_late < 3 * floor_phi, (phi_late, floor_phi)
    assert np.sqrt(np.mean(rows[early, 3] ** 2)) > 3 * drho_late
    assert np.sqrt(np.mean(rows[early, 4] ** 2)) > 3 * phi_late


@pytest.mark.parametrize("shape", [EllipseFixedArea(area_value=math.pi * 64.0), Ellipse()],
                         ids=["fixed_area", "ellipse"])
def test_scalar_command_equals_control(shape):
    """A robot's scalar :func:`command` gives :func:`control`'s velocity: the same operations
    in the same order (at most a few ulps apart where numpy's vector kernels round differently,
    as control on one robot and on five already do), saturated or not."""
    rng = np.random.default_rng(7)
    nc = shape.n_c
    for _ in range(500):
        q = np.r_[rng.uniform(5, 14, nc), rng.uniform(0, 100, 2), rng.uniform(-1.5, 1.5)]
        qd = rng.normal(0, 1, nc + 3)
        p = q[nc:nc + 2] + rng.normal(0, 10, 2)
        gains = Gains(0.2, 1.0, 1.0, float(rng.choice([20.0, 2.0])))
        n = int(rng.choice([2, 5, 30]))
        a_prev, a_next = rng.uniform(-7, 7, 2)
        want = control(shape, p, a_prev, a_next, q, qd, gains, n=n).w
        one = command(shape, p, a_prev, a_next, q, qd, gains, n=n)
        got = one.w
        assert got.shape == (2,)
        full = control(shape, p, a_prev, a_next, q, qd, gains, n=n)
        np.testing.assert_allclose([one.e_rho, one.e_drho, one.e_phi],
                                   [full.e_rho, full.e_drho, full.e_phi], rtol=1e-9,
                                   atol=1e-12)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
