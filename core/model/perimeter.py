"""Ring quantities on the shape boundary shared by the controller and the referee (Eq. 10–11).

With robots ordered counter-clockwise around the ring (``i+1`` ahead of ``i``), the consensus
term of Eq. 10 is ``φ̄_i − φ_i``, the gap between robot ``i`` and the mean angle of its two ring
neighbours taken on the circle. Its wrap-safe form, the same for every robot and valid for
``N = 2`` (``prev == next``)::

    e_φ = ½ [wrap(φ_{i+1} − φ_i) − wrap(φ_i − φ_{i−1})]

is zero exactly when robot ``i`` sits half-way between its neighbours. ``wrap`` takes a gap
into ``[−δ, 2π − δ)`` with the slack ``δ = π/N`` for a ring of ``N >= 3`` robots (``wrap₊``
into ``[0, 2π)`` for ``N <= 2``, where ``prev == next``). Gaps ``ψ_i`` obey
``ψ̇ = −(K_φ/2) L ψ`` and their sum is ``2π`` times the ring's winding number: with plain
``wrap₊`` a neighbour that noise puts a little ahead of its successor turns a gap of ``−ε``
into ``2π − ε`` and the ring settles wound twice round the shape (17 of 20 seeds of
``configs/small.toml`` did, with the paper's noise); the slack keeps such a gap negative, so
the consensus sorts the pair back and the winding stays 1.
"""

from __future__ import annotations

import numpy as np

from core.model.shapes import TWO_PI


def wrap_pos(x: np.ndarray) -> np.ndarray:
    """wrap₊: angles into ``[0, 2π)``."""
    return np.mod(x, TWO_PI)


def wrap_pi(x: np.ndarray) -> np.ndarray:
    """Angles into ``[−π, π)``."""
    return np.mod(np.asarray(x) + np.pi, TWO_PI) - np.pi


def ring_slack(n: int | None) -> float:
    """``δ = π/N`` for a ring of ``N >= 3`` robots, else 0 (see the module docstring)."""
    return float(np.pi / n) if n is not None and n >= 3 else 0.0


def wrap_gap(x: np.ndarray, n: int | None = None) -> np.ndarray:
    """A ring gap into ``[−δ, 2π − δ)``, ``δ = ring_slack(n)``."""
    d = ring_slack(n)
    return np.mod(np.asarray(x) + d, TWO_PI) - d


def phi_error(phi_prev: np.ndarray, phi: np.ndarray, phi_next: np.ndarray,
              n: int | None = None) -> np.ndarray:
    """``e_φ = φ̄_i − φ_i`` (Eq. 11) in the wrap-safe form above, for a ring of ``n`` robots."""
    return 0.5 * (wrap_gap(phi_next - phi, n) - wrap_gap(phi - phi_prev, n))


def winding(phi_ring: np.ndarray) -> int:
    """How many times the ring (angles in ring order) winds round the shape (1 when sound)."""
    phi_ring = np.asarray(phi_ring, float)
    if len(phi_ring) < 2:
        return 1
    gaps = wrap_gap(np.concatenate((phi_ring[1:], phi_ring[:1])) - phi_ring, len(phi_ring))
    return int(round(float(np.sum(gaps)) / TWO_PI))


def radius_errors(rho: np.ndarray, rho_star: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``e_ρ = ½(ρ_i − ρ*)²`` and ``e_δρ = (ρ_i − ρ*)/ρ*`` (Eq. 11)."""
    d = np.asarray(rho) - np.asarray(rho_star)
    return 0.5 * d * d, d / rho_star
