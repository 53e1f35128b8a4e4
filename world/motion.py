"""Holonomic robot kinematics ``ṗ_i = w_i`` (Eq. 7), integrated with RK4.

The world holds each robot's latest velocity command over a step (zero-order hold, as a real
robot's command is), clamped to the robot speed limit; RK4 is then exact, but is kept general
so a position-dependent field can be integrated the same way.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def clamp_speed(w: np.ndarray, v_max: float) -> np.ndarray:
    """Scale velocities ``(..., 2)`` down to ``|w| <= v_max`` (direction kept); NaN -> 0."""
    w = np.where(np.isfinite(w), w, 0.0)
    s = np.linalg.norm(w, axis=-1, keepdims=True)
    return np.where(s > v_max, w * (v_max / np.maximum(s, 1e-12)), w)


def rk4_step(p: np.ndarray, t: float, dt: float,
             field: Callable[[np.ndarray, float], np.ndarray]) -> np.ndarray:
    """One classical Runge–Kutta step of ``ṗ = field(p, t)``."""
    k1 = field(p, t)
    k2 = field(p + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = field(p + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = field(p + dt * k3, t + dt)
    return p + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)


def step_robots(p: np.ndarray, w: np.ndarray, dt: float, v_max: float) -> np.ndarray:
    """Advance true positions one tick under the held (clamped) commands."""
    w = clamp_speed(np.asarray(w, float), v_max)
    return rk4_step(p, 0.0, dt, lambda _p, _t: w)
