"""The decentralized perimeter controller (Section IV, Eq. 6–11).

For robot ``i`` at (estimated) position ``p_i`` with body-frame polar coordinates ``(ρ_i, φ_i)``
on a shape in state ``(q, q̇)`` taken from the committed plan ``τ``::

    w_i = Ṙ(θ) ρ_i u(φ_i) + R(θ) ρ̇_i u(φ_i) + R(θ) ρ_i u⊥(φ_i) φ̇_i + Ċ          (Eq. 8)
    ρ̇_i = ρ̇*(φ_i, q_C) + K_ρ (ρ*(φ_i, q_C) − ρ_i)                              (Eq. 9)
    φ̇_i = ω + K_φ (φ̄_i − φ_i)                                                  (Eq. 10)
    ρ̇* = ∂g/∂φ · φ̇_i + ∂g/∂q_C · q̇_C

with ``u = [cos φ, sin φ]``, ``u⊥ = [−sin φ, cos φ]``, ``Ṙ(θ) u = θ̇ R(θ) u⊥`` and ``φ̄_i`` the
mean angle of the two ring neighbours taken on the circle (:func:`core.model.perimeter.phi_error`).
The command is saturated at the robot's speed limit (direction kept).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from core.model.config import Scenario
from core.model.perimeter import phi_error, radius_errors, ring_slack
from core.model.shapes import TWO_PI, Ellipse, EllipseFixedArea, Shape, rotation

_atan2, _power = np.arctan2, np.power  # numpy's (they differ from libm's in the last bit)


@dataclass(frozen=True)
class Gains:
    """ω (rad/s, positive = counter-clockwise), K_ρ, K_φ (1/s) and the robot speed limit (m/s)."""

    omega: float
    k_rho: float
    k_phi: float
    v_max: float


@dataclass(frozen=True)
class Command:
    """Controller output for one or more robots (arrays over robots)."""

    w: np.ndarray  # (..., 2) velocity command
    rho: np.ndarray
    phi: np.ndarray
    rho_star: np.ndarray
    e_rho: np.ndarray  # ½(ρ − ρ*)²
    e_drho: np.ndarray  # (ρ − ρ*)/ρ*
    e_phi: np.ndarray  # φ̄ − φ
    saturated: np.ndarray


def control(shape: Shape, p, phi_prev, phi_next, q, qd, gains: Gains,
            n: int | None = None) -> Command:
    """Velocity ``w_i`` of Eq. 8 for robots at ``p (..., 2)`` with neighbour angles given.

    ``n``: the number of robots on the ring (sets the gap slack of
    :func:`core.model.perimeter.phi_error`); None for plain ``wrap₊``.
    """
    p = np.asarray(p, float)
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    qc, _, th = shape.split(q)
    qcd, cd, thd = shape.split(qd)
    rho, phi = shape.to_body(p, q)
    e_phi = phi_error(np.asarray(phi_prev, float), phi, np.asarray(phi_next, float), n)
    phid = gains.omega + gains.k_phi * e_phi  # Eq. 10
    rho_star = shape.g(phi, qc)
    rho_star_dot = shape.dg_dphi(phi, qc) * phid + np.sum(shape.dg_dqc(phi, qc) * qcd, -1)
    rhod = rho_star_dot + gains.k_rho * (rho_star - rho)  # Eq. 9
    u = np.stack([np.cos(phi), np.sin(phi)], -1)
    u_perp = np.stack([-np.sin(phi), np.cos(phi)], -1)
    body = rhod[..., None] * u + (rho * (thd + phid))[..., None] * u_perp
    w = np.einsum("ij,...j->...i", rotation(th), body) + cd  # Eq. 8
    speed = np.linalg.norm(w, axis=-1)
    sat = speed > gains.v_max
    w = np.where(sat[..., None], w * (gains.v_max / np.maximum(speed, 1e-12))[..., None], w)
    e_rho, e_drho = radius_errors(rho, rho_star)
    return Command(w=w, rho=rho, phi=phi, rho_star=rho_star, e_rho=e_rho, e_drho=e_drho,
                   e_phi=e_phi, saturated=sat)


class OneCommand(NamedTuple):
    """One robot's velocity ``w (2,)`` and its errors (Eq. 11) as :func:`command` gives them."""

    w: np.ndarray
    e_rho: float
    e_drho: float
    e_phi: float


def command(shape: Shape, p, phi_prev: float, phi_next: float, q, qd, gains: Gains,
            n: int | None = None) -> OneCommand:
    """The velocity ``w (2,)`` of :func:`control` for one robot at ``p (2,)``, with its errors.

    For ellipses it is computed in scalar Python, operation for operation as :func:`control`
    does it on arrays (the same IEEE operations in the same order, so the same numbers), at a
    fraction of numpy's per-call overhead: a robot runs it once per tick. Other shapes use
    :func:`control`.
    """
    if type(shape) not in (Ellipse, EllipseFixedArea):
        c = control(shape, p, phi_prev, phi_next, q, qd, gains, n=n)
        return OneCommand(c.w, float(c.e_rho), float(c.e_drho), float(c.e_phi))
    q = [float(x) for x in q]
    qd = [float(x) for x in qd]
    nc = shape.n_c
    if nc == 1:  # EllipseFixedArea: q_C = [a], b = A / (π a), ∂(a, b)/∂a = (1, −b/a)
        a = q[0]
        b = shape.area_value / (math.pi * a)
        jb = -b / a
    else:
        a, b = q[0], q[1]
    cx, cy, th = q[nc], q[nc + 1], q[nc + 2]
    cdx, cdy, thd = qd[nc], qd[nc + 1], qd[nc + 2]
    # Shape.to_body
    dx, dy = float(p[0]) - cx, float(p[1]) - cy
    ct, st = math.cos(th), math.sin(th)
    bx = ct * dx + st * dy
    by = -st * dx + ct * dy
    rho = float(np.hypot(bx, by))
    phi = float(_atan2(by, bx)) % TWO_PI
    # core.model.perimeter.phi_error
    sl = ring_slack(n)
    e_phi = 0.5 * (((float(phi_next) - phi + sl) % TWO_PI - sl)
                   - ((phi - float(phi_prev) + sl) % TWO_PI - sl))
    phid = gains.omega + gains.k_phi * e_phi  # Eq. 10
    # Ellipse.g, dg_dphi, dg_dqc
    c, s = math.cos(phi), math.sin(phi)
    bc, as_ = b * c, a * s
    d = bc * bc + as_ * as_
    d15 = float(_power(d, 1.5))
    rho_star = a * b / math.sqrt(d)
    dg_dphi = -a * b * s * c * (a * a - b * b) / d15
    jab_a = float(_power(b, 3.0)) * c * c / d15
    jab_b = float(_power(a, 3.0)) * s * s / d15
    if nc == 1:
        dq = (jab_a * 1.0 + jab_b * jb) * qd[0]
    else:
        dq = (jab_a * 1.0 + jab_b * 0.0) * qd[0] + (jab_a * 0.0 + jab_b * 1.0) * qd[1]
    rho_star_dot = dg_dphi * phid + dq
    rhod = rho_star_dot + gains.k_rho * (rho_star - rho)  # Eq. 9
    ux, uy = c, s
    px, py = -s, c
    tang = rho * (thd + phid)
    body_x = rhod * ux + tang * px
    body_y = rhod * uy + tang * py
    wx = ct * body_x + -st * body_y + cdx  # Eq. 8
    wy = st * body_x + ct * body_y + cdy
    speed = math.sqrt(wx * wx + wy * wy)
    if speed > gains.v_max:
        k = gains.v_max / max(speed, 1e-12)
        wx, wy = wx * k, wy * k
    d_rho = rho - rho_star
    return OneCommand(np.array([wx, wy]), 0.5 * d_rho * d_rho, d_rho / rho_star, e_phi)


def gains_of(scen: Scenario) -> Gains:
    """Controller gains ω, K_ρ, K_φ and the robot speed limit of the scenario's team."""
    t = scen.team
    return Gains(omega=t.omega, k_rho=t.k_rho, k_phi=t.k_phi, v_max=t.v_max)
