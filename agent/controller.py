"""The decentralized perimeter controller (Section IV, Eq. 6–11).

For robot ``i`` at (estimated) position ``p_i`` with body-frame polar coordinates ``(ρ_i, φ_i)``
on a shape in state ``(q, q̇)`` taken from the committed plan ``τ``::

    w_i = Ṙ(θ) ρ_i u(φ_i) + R(θ) ρ̇_i u(φ_i) + R(θ) ρ_i u⊥(φ_i) φ̇_i + Ċ          (Eq. 8)
    ρ̇_i = ρ̇*(φ_i, q_C) + K_ρ (ρ*(φ_i, q_C) − ρ_i)                              (Eq. 9)
    φ̇_i = ω + K_φ (φ̄_i − φ_i)                                                  (Eq. 10)
    ρ̇* = ∂g/∂φ · φ̇_i + ∂g/∂q_C · q̇_C

with ``u = [cos φ, sin φ]``, ``u⊥ = [−sin φ, cos φ]``, ``Ṙ(θ) u = θ̇ R(θ) u⊥`` and ``φ̄_i`` the
mean angle of the two ring neighbours taken on the circle (:func:`world.perimeter.phi_error`).
The command is saturated at the robot's speed limit (direction kept).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from world.perimeter import phi_error, radius_errors
from world.shapes import Shape, rotation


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
    :func:`world.perimeter.phi_error`); None for plain ``wrap₊``.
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
