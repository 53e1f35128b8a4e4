"""Star-shaped parametric regions (Definition 1–2, Eq. 1–3 of the paper).

A shape has configuration ``q = [q_C, x, y, θ]``: the body parameters ``q_C`` (``n_c`` of them)
followed by the pose of the body frame (centre ``C = (x, y)`` and rotation ``θ``). In the body
frame the boundary is the polar curve ``ρ = g(φ, q_C)`` (Eq. 2), and a boundary point in the
world frame is ``Φ(φ, q) = C + R(θ) g(φ, q_C) [cos φ, sin φ]`` (Eq. 6 with ``ρ* = g``).

Every function broadcasts: ``phi`` of shape ``(...)`` with ``q_C`` of shape ``(..., n_c)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

TWO_PI = 2.0 * math.pi
#: φ samples of the certified radius envelope of a Fourier star (:meth:`FourierStar._envelope`)
ENVELOPE_SAMPLES = 4096


def rotation(theta: np.ndarray) -> np.ndarray:
    """R(θ) as an array of shape ``(..., 2, 2)``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


@dataclass(frozen=True)
class Shape:
    """Base class: a star-shaped region described by its polar radius function ``g``."""

    kind: str = field(init=False, default="")
    n_c: int = field(init=False, default=0)

    @property
    def n(self) -> int:
        """Dimension of ``q = [q_C, x, y, θ]``."""
        return self.n_c + 3

    # --- the polar radius g and its analytic derivatives (to be provided by subclasses) ---
    def g(self, phi: np.ndarray, qc: np.ndarray) -> np.ndarray:
        """ρ = g(φ, q_C), Eq. 2."""
        raise NotImplementedError

    def dg_dphi(self, phi: np.ndarray, qc: np.ndarray) -> np.ndarray:
        """∂g/∂φ."""
        raise NotImplementedError

    def dg_dqc(self, phi: np.ndarray, qc: np.ndarray) -> np.ndarray:
        """∂g/∂q_C, shape ``(..., n_c)``."""
        raise NotImplementedError

    def area(self, qc: np.ndarray) -> np.ndarray:
        """Area of the region, ``½ ∮ g(φ)² dφ``."""
        raise NotImplementedError

    def valid_qc(self, qc: np.ndarray) -> np.ndarray:
        """True where ``q_C`` describes a proper star shape (g > 0 everywhere)."""
        phi = np.linspace(0.0, TWO_PI, 257)[:-1]
        qc = np.asarray(qc, float)
        return np.all(self.g(phi, qc[..., None, :]) > 0.0, axis=-1)

    # --- generic geometry ---
    def split(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``q`` -> ``(q_C, C, θ)``."""
        q = np.asarray(q, float)
        return q[..., : self.n_c], q[..., self.n_c : self.n_c + 2], q[..., self.n_c + 2]

    def boundary(self, q: np.ndarray, k: int = 128, phi: np.ndarray | None = None) -> np.ndarray:
        """World-frame boundary points ``Φ(φ, q)``, shape ``(..., k, 2)`` (φ uniform in [0, 2π))."""
        qc, c, th = self.split(q)
        if phi is None:
            phi = np.linspace(0.0, TWO_PI, k, endpoint=False)
        rho = self.g(phi, qc[..., None, :])
        u = np.stack([np.cos(phi), np.sin(phi)], -1) * rho[..., None]
        return np.einsum("...ij,...kj->...ki", rotation(th), u) + c[..., None, :]

    def to_body(self, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points ``p (..., 2)`` -> body-frame polar ``(ρ, φ)`` with φ in [0, 2π)."""
        _, c, th = self.split(q)
        d = np.asarray(p, float) - c
        ct, st = np.cos(th), np.sin(th)
        bx = ct * d[..., 0] + st * d[..., 1]
        by = -st * d[..., 0] + ct * d[..., 1]
        return np.hypot(bx, by), np.mod(np.arctan2(by, bx), TWO_PI)

    def contains(self, p: np.ndarray, q: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """True where ``p`` lies inside the region with its radius grown by ``margin``."""
        qc, _, _ = self.split(q)
        rho, phi = self.to_body(p, q)
        return rho <= self.g(phi, qc) + margin

    def radius_bounds(self, qc_lo: np.ndarray, qc_hi: np.ndarray) -> tuple[float, np.ndarray]:
        """Upper bounds of ``g`` and of ``|∂g/∂q_C|`` over the box ``[qc_lo, qc_hi]``.

        Evaluated on a grid of the box (corners included) and of φ, then padded by 5%; used to
        bound how fast a boundary point can move (sweep resolution).
        """
        lo, hi = np.asarray(qc_lo, float), np.asarray(qc_hi, float)
        axes = [np.linspace(lo[i], hi[i], 9) for i in range(self.n_c)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, self.n_c)
        phi = np.linspace(0.0, TWO_PI, 361)
        g = self.g(phi[None, :], grid[:, None, :])
        dq = np.abs(self.dg_dqc(phi[None, :], grid[:, None, :]))
        return 1.05 * float(g.max()), 1.05 * dq.reshape(-1, self.n_c).max(axis=0)


    def radius_lower_bound(self, qc_lo: np.ndarray, qc_hi: np.ndarray) -> float:
        """A lower bound of ``g`` over the box (the grid minimum, less 5%)."""
        lo, hi = np.asarray(qc_lo, float), np.asarray(qc_hi, float)
        axes = [np.linspace(lo[i], hi[i], 9) for i in range(self.n_c)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, self.n_c)
        phi = np.linspace(0.0, TWO_PI, 361)
        return 0.95 * float(self.g(phi[None, :], grid[:, None, :]).min())


def _ellipse_terms(phi: np.ndarray, a: np.ndarray, b: np.ndarray):
    c, s = np.cos(phi), np.sin(phi)
    d = (b * c) ** 2 + (a * s) ** 2
    return c, s, d


@dataclass(frozen=True)
class Ellipse(Shape):
    """Ellipse with semi-axes ``q_C = [a, b]`` (Eq. 1, 3).

    ``g = ab / sqrt((b cos φ)² + (a sin φ)²)``.
    """

    kind: str = field(init=False, default="ellipse")
    n_c: int = field(init=False, default=2)

    def axes(self, qc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        qc = np.asarray(qc, float)
        return qc[..., 0], qc[..., 1]

    def axes_jacobian(self, qc: np.ndarray) -> np.ndarray:
        """``∂(a, b)/∂q_C``, shape ``(..., 2, n_c)``."""
        qc = np.asarray(qc, float)
        return np.broadcast_to(np.eye(2), qc.shape[:-1] + (2, 2))

    def g(self, phi, qc):
        a, b = self.axes(qc)
        _, _, d = _ellipse_terms(phi, a, b)
        return a * b / np.sqrt(d)

    def dg_dphi(self, phi, qc):
        a, b = self.axes(qc)
        c, s, d = _ellipse_terms(phi, a, b)
        return -a * b * s * c * (a * a - b * b) / d**1.5

    def _dg_dab(self, phi, qc):
        a, b = self.axes(qc)
        c, s, d = _ellipse_terms(phi, a, b)
        return np.stack([b**3 * c * c / d**1.5, a**3 * s * s / d**1.5], -1)

    def dg_dqc(self, phi, qc):
        jab = self._dg_dab(phi, qc)
        jac = self.axes_jacobian(qc)
        return np.einsum("...i,...ij->...j", jab, jac)

    def area(self, qc):
        a, b = self.axes(qc)
        return math.pi * a * b

    def valid_qc(self, qc):
        a, b = self.axes(qc)
        return (a > 0) & (b > 0)


@dataclass(frozen=True)
class EllipseFixedArea(Ellipse):
    """The paper's experiment: area ``A`` fixed, ``q_C = [a]`` and ``b = A / (π a)``."""

    area_value: float = 1.0
    kind: str = field(init=False, default="ellipse_fixed_area")
    n_c: int = field(init=False, default=1)

    def axes(self, qc):
        a = np.asarray(qc, float)[..., 0]
        return a, self.area_value / (math.pi * a)

    def axes_jacobian(self, qc):
        a, b = self.axes(qc)
        return np.stack([np.ones_like(a), -b / a], -1)[..., None]

    def area(self, qc):
        a = np.asarray(qc, float)[..., 0]
        return np.full_like(a, self.area_value)


@dataclass(frozen=True)
class FourierStar(Shape):
    """General star shape: ``g(φ) = c₀ + Σ_k (α_k cos kφ + β_k sin kφ)``.

    ``coeffs = [c₀, α₁, β₁, α₂, β₂, ...]`` are the base coefficients; those at the indices
    ``vary`` are replaced by ``q_C`` (so ``n_c = len(vary)``). The paper's "crooked egg" is such a
    series with a few low harmonics.
    """

    coeffs: tuple[float, ...] = (1.0,)
    vary: tuple[int, ...] = (0,)
    kind: str = field(init=False, default="star")

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_c", len(self.vary))

    def _coeffs(self, qc: np.ndarray) -> np.ndarray:
        qc = np.asarray(qc, float)
        base = np.broadcast_to(np.asarray(self.coeffs, float), qc.shape[:-1] + (len(self.coeffs),))
        full = base.copy()
        full[..., list(self.vary)] = qc
        return full

    def _basis(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fourier basis ``[1, cos φ, sin φ, cos 2φ, ...]`` and its φ-derivative, (..., m)."""
        m = len(self.coeffs)
        k = (np.arange(m) + 1) // 2
        is_cos = (np.arange(m) % 2 == 1) | (np.arange(m) == 0)
        ang = np.asarray(phi, float)[..., None] * k
        basis = np.where(is_cos, np.cos(ang), np.sin(ang))
        dbasis = np.where(is_cos, -k * np.sin(ang), k * np.cos(ang))
        return basis, dbasis

    def g(self, phi, qc):
        basis, _ = self._basis(phi)
        return np.sum(basis * self._coeffs(qc), -1)

    def dg_dphi(self, phi, qc):
        _, dbasis = self._basis(phi)
        return np.sum(dbasis * self._coeffs(qc), -1)

    def dg_dqc(self, phi, qc):
        basis, _ = self._basis(phi)
        qc = np.asarray(qc, float)
        shape = np.broadcast_shapes(basis.shape[:-1], qc.shape[:-1])
        return np.broadcast_to(basis[..., list(self.vary)], shape + (self.n_c,))

    def area(self, qc):
        c = self._coeffs(qc)
        return math.pi * c[..., 0] ** 2 + 0.5 * math.pi * np.sum(c[..., 1:] ** 2, -1)

    # --- certified bounds over a box of q_C (analytic: no grid of q_C) ---
    def _box(self, qc_lo, qc_hi) -> tuple[np.ndarray, np.ndarray]:
        """The coefficients' midpoints and half-widths over the box ``[qc_lo, qc_hi]``."""
        lo, hi = self._coeffs(np.asarray(qc_lo, float)), self._coeffs(np.asarray(qc_hi, float))
        return 0.5 * (lo + hi), 0.5 * np.abs(hi - lo)

    def _envelope(self, qc_lo, qc_hi, sign: float) -> float:
        """``max`` (``sign = 1``) or ``min`` (``-1``) of ``g`` over φ and the box, certified.

        ``g`` is affine in the coefficients, so at each φ its extreme over the box is
        ``Σ_j mid_j b_j(φ) ± rad_j |b_j(φ)|``, exactly; that envelope is Lipschitz in φ with
        ``L = Σ_j k_j (|mid_j| + rad_j)``, so its extreme over φ is within ``L h/2`` of the one
        on a grid of spacing ``h``.
        """
        mid, rad = self._box(qc_lo, qc_hi)
        phi = np.linspace(0.0, TWO_PI, ENVELOPE_SAMPLES, endpoint=False)
        basis, _ = self._basis(phi)
        env = basis @ mid + sign * (np.abs(basis) @ rad)
        lip = float(np.sum(self.harmonic_order() * (np.abs(mid) + rad)))
        slack = lip * 0.5 * TWO_PI / ENVELOPE_SAMPLES
        return float(env.max() + slack) if sign > 0 else float(env.min() - slack)

    def harmonic_order(self) -> np.ndarray:
        """``k`` of each coefficient ``[c₀, α₁, β₁, α₂, ...]``: ``[0, 1, 1, 2, ...]``."""
        return (np.arange(len(self.coeffs)) + 1) // 2

    def radius_bounds(self, qc_lo, qc_hi):
        """``(ρ_max, max|∂g/∂q_C|)`` over the box, certified (:meth:`_envelope`; ``∂g/∂q_Cj``
        is a basis function, ``|cos kφ|, |sin kφ| <= 1`` with equality somewhere)."""
        return self._envelope(qc_lo, qc_hi, 1.0), np.ones(self.n_c)

    def radius_lower_bound(self, qc_lo, qc_hi) -> float:
        """``ρ_min``: a certified lower bound of ``g`` over the box (:meth:`_envelope`)."""
        return self._envelope(qc_lo, qc_hi, -1.0)

    def acceleration_bound(self, qc_lo, qc_hi) -> float:
        """An upper bound of ``|d²p/dφ²|`` over the box, ``p(φ) = g(φ) [cos φ, sin φ]``:
        ``|(g'' − g) u + 2 g' u⊥| <= √((|c₀| + Σ (k²+1) A_k)² + 4 (Σ k A_k)²)`` with ``A_k`` the
        largest amplitude ``√(α_k² + β_k²)`` of harmonic ``k`` over the box (the bound the
        compiled test evaluates per configuration, :mod:`core.model.star_hits`)."""
        mid, rad = self._box(qc_lo, qc_hi)
        top = np.abs(mid) + rad
        k = self.harmonic_order()
        amp = np.sqrt(np.bincount(k, top * top))
        kk = np.arange(len(amp))
        first = top[0] + float(np.sum((kk[1:] ** 2 + 1) * amp[1:]))
        return float(math.hypot(first, 2.0 * float(np.sum(kk * amp))))


def make_shape(kind: str, *, area: float | None = None, coeffs=None, vary=None) -> Shape:
    """Factory used by the scenario loader."""
    if kind == "ellipse":
        return Ellipse()
    if kind == "ellipse_fixed_area":
        if area is None or not area > 0:
            raise ValueError("ellipse_fixed_area needs a positive area")
        return EllipseFixedArea(area_value=float(area))
    if kind == "star":
        if not coeffs or not vary:
            raise ValueError("star needs non-empty 'fourier' coefficients and 'vary' indices")
        return FourierStar(coeffs=tuple(float(c) for c in coeffs), vary=tuple(int(i) for i in vary))
    raise ValueError(f"unknown shape kind {kind!r} (ellipse, ellipse_fixed_area, star)")
