"""Ring quantities on the shape boundary shared by the controller and the referee (Eq. 10–11).

With robots ordered counter-clockwise around the ring (``i+1`` ahead of ``i``), the consensus
term of Eq. 10 is ``φ̄_i − φ_i``, the gap between robot ``i`` and the mean angle of its two ring
neighbours taken on the circle. Its wrap-safe form, the same for every robot and valid for
``N = 2`` (``prev == next``)::

    e_φ = ½ [wrap₊(φ_{i+1} − φ_i) − wrap₊(φ_i − φ_{i−1})],   wrap₊ into [0, 2π)

is zero exactly when robot ``i`` sits half-way between its neighbours.
"""

from __future__ import annotations

import numpy as np

from world.shapes import TWO_PI


def wrap_pos(x: np.ndarray) -> np.ndarray:
    """wrap₊: angles into ``[0, 2π)``."""
    return np.mod(x, TWO_PI)


def wrap_pi(x: np.ndarray) -> np.ndarray:
    """Angles into ``[−π, π)``."""
    return np.mod(np.asarray(x) + np.pi, TWO_PI) - np.pi


def phi_error(phi_prev: np.ndarray, phi: np.ndarray, phi_next: np.ndarray) -> np.ndarray:
    """``e_φ = φ̄_i − φ_i`` (Eq. 11) in the wrap-safe form above."""
    return 0.5 * (wrap_pos(phi_next - phi) - wrap_pos(phi - phi_prev))


def radius_errors(rho: np.ndarray, rho_star: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``e_ρ = ½(ρ_i − ρ*)²`` and ``e_δρ = (ρ_i − ρ*)/ρ*`` (Eq. 11)."""
    d = np.asarray(rho) - np.asarray(rho_star)
    return 0.5 * d * d, d / rho_star
