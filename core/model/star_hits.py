"""The certified star-vs-obstacles test, compiled: ``dist(S(q), obstacles ∪ walls) < m``.

:meth:`core.model.collision.CollisionChecker.collides` calls it for Fourier stars
(:class:`core.model.shapes.FourierStar`). The boundary ``Φ(φ) = C + R(θ) g(φ) [cos φ, sin φ]``
is replaced by the ``K``-gon of its samples at ``φ_i = 2πi/K``, and the gap between the two is
*certified*: on ``[φ_i, φ_i + h]`` (``h = 2π/K``) a boundary point lies within
``ε = h²/8 · sup|p''|`` of the chord, where

    ``|p''| = |(g'' − g) u + 2 g' u⊥| <= √((|c₀| + Σ (k²+1) A_k)² + 4 (Σ k A_k)²)``

(the error (the error of linear interpolation of ``p(φ) = g(φ) u(φ)``; ``A_k = √(α_k² + β_k²)`` the
amplitude of harmonic ``k``), and every chord point within ``ε`` of the boundary. So the
test is the polygon's, with the margin grown to ``m + ε``: it never says "free" where the
true shape comes within ``m`` (sound), and it over-inflates by at most ``2ε``
(:func:`chord_errors`; the checker picks ``K`` so that ``ε`` is a tenth of the margin).

Per configuration, stopping at the first hit: the ``q`` box and a certified ``g > 0``
(``min g(φ_i) > h²/8 · Σ k² A_k``); a broad phase on the disc of radius
``c₀ + Σ A_k + m + ε`` around ``C`` (most configurations of an open map stop here, without
sampling the boundary); then the ``K`` sampled points against the walls (``± (m + ε)``), the
chords against every polygon edge and circle in reach (segment distances), one vertex of each
polygon and each circle's centre inside the exact shape (``ρ <= g(φ)``, an obstacle wholly
inside), and the centre inside a polygon big enough to hold the shape (even-odd crossings).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from core.model.geometry import in_some_polygon
from core.model.jit import R1, R2, helper, njit

I1 = numba.types.Array(numba.int64, 1, "A", readonly=True)


@helper
def _coefficients(q, i, base, vary, c) -> None:
    """``c``: the full Fourier coefficients ``[c₀, α₁, β₁, ...]`` of configuration ``q[i]``."""
    for j in range(base.shape[0]):
        c[j] = base[j]
    for j in range(vary.shape[0]):
        c[vary[j]] = q[i, j]


@helper
def _sums(c) -> tuple[float, float, float, float]:
    """``(c₀ + Σ A_k, Σ k A_k, Σ k² A_k, |c₀| + Σ (k²+1) A_k)`` of coefficients ``c``."""
    reach, d1, d2, dd = c[0], 0.0, 0.0, abs(c[0])
    m = c.shape[0]
    for k in range(1, (m + 1) // 2 + 1):
        if 2 * k - 1 >= m:
            break
        beta = c[2 * k] if 2 * k < m else 0.0
        amp = math.hypot(c[2 * k - 1], beta)
        reach += amp
        d1 += k * amp
        d2 += k * k * amp
        dd += (k * k + 1) * amp
    return reach, d1, d2, dd


@helper
def _chord_error(c, hfac) -> float:
    """``ε``: how far the boundary of coefficients ``c`` strays from its ``K``-gon
    (``hfac = h²/8``), padded by a relative 1e-12 for rounding."""
    _, d1, _, dd = _sums(c)
    return hfac * math.sqrt(dd * dd + 4.0 * d1 * d1) * (1.0 + 1e-12) + 1e-12


@helper
def _g_at(c, cphi, sphi) -> float:
    """``g(φ)`` at ``(cos φ, sin φ)``, the harmonics by the angle-addition recurrence."""
    m = c.shape[0]
    g = c[0]
    ck, sk = 1.0, 0.0
    for k in range(1, (m + 1) // 2 + 1):
        if 2 * k - 1 >= m:
            break
        ck, sk = ck * cphi - sk * sphi, sk * cphi + ck * sphi
        g += c[2 * k - 1] * ck
        if 2 * k < m:
            g += c[2 * k] * sk
    return g


@helper
def _point_segment_d2(px, py, ax, ay, dx, dy) -> float:
    """Squared distance from ``p`` to the segment ``a + s d, s ∈ [0, 1]``."""
    rx, ry = px - ax, py - ay
    dd = dx * dx + dy * dy
    s = (rx * dx + ry * dy) / dd if dd > 0.0 else 0.0
    s = min(max(s, 0.0), 1.0)
    ex, ey = rx - s * dx, ry - s * dy
    return ex * ex + ey * ey


@helper
def _segment_segment_d2(ax, ay, ux, uy, bx, by, vx, vy) -> float:
    """Squared distance between the segments ``a + s u`` and ``b + t v`` (0 if they cross)."""
    den = ux * vy - uy * vx
    wx, wy = bx - ax, by - ay
    if den != 0.0:
        s = (wx * vy - wy * vx) / den
        t = (wx * uy - wy * ux) / den
        if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0:
            return 0.0
    best = _point_segment_d2(ax, ay, bx, by, vx, vy)
    best = min(best, _point_segment_d2(ax + ux, ay + uy, bx, by, vx, vy))
    best = min(best, _point_segment_d2(bx, by, ax, ay, ux, uy))
    return min(best, _point_segment_d2(bx + vx, by + vy, ax, ay, ux, uy))


@helper
def _hits_one(c, cx, cy, th, m, hfac, valid, cos_t, sin_t, basis, bounds, edges, probes, big,
              big_owner, n_big, circles, px, py) -> bool:
    """Configuration (coefficients ``c``, centre, heading) comes within ``m`` of something,
    or is no certified star shape (``True`` either way)."""
    reach_g, _, d2, _ = _sums(c)
    eps = _chord_error(c, hfac)
    t = m + eps
    reach = reach_g + t
    # the broad phase: is anything within reach of C?
    near_wall = (cx - reach < bounds[0] or cx + reach > bounds[2] or cy - reach < bounds[1]
                 or cy + reach > bounds[3])
    near = near_wall
    for e in range(edges.shape[0]):
        if near:
            break
        d = _point_segment_d2(cx, cy, edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3])
        near = d < reach * reach
    for k in range(circles.shape[0]):
        if near:
            break
        near = math.hypot(circles[k, 0] - cx, circles[k, 1] - cy) < reach + circles[k, 2]
    ct, st = math.cos(th), math.sin(th)
    if n_big and in_some_polygon(cx, cy, big, big_owner, n_big):
        return True  # the whole shape inside a (big) polygon: its centre is
    if not near and valid:
        return False
    # the K-gon (also certifies g > 0: g'' is bounded by Σ k² A_k)
    n = basis.shape[0]
    g_floor = hfac * d2 * (1.0 + 1e-12) + 1e-12
    xmin, xmax, ymin, ymax = math.inf, -math.inf, math.inf, -math.inf
    for i in range(n):
        g = 0.0
        for j in range(c.shape[0]):
            g += c[j] * basis[i, j]
        if not g > g_floor:
            return True
        if not near:
            continue
        bx, by = g * cos_t[i], g * sin_t[i]
        x, y = cx + ct * bx - st * by, cy + st * bx + ct * by
        px[i], py[i] = x, y
        xmin, xmax, ymin, ymax = min(xmin, x), max(xmax, x), min(ymin, y), max(ymax, y)
    if not near:
        return False
    if near_wall and (xmin - t < bounds[0] or xmax + t > bounds[2] or ymin - t < bounds[1]
                      or ymax + t > bounds[3]):
        return True
    t2 = t * t
    for e in range(edges.shape[0]):
        ex, ey, dx, dy = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        if _point_segment_d2(cx, cy, ex, ey, dx, dy) >= reach * reach:
            continue
        lox, hix = min(ex, ex + dx) - t, max(ex, ex + dx) + t
        loy, hiy = min(ey, ey + dy) - t, max(ey, ey + dy) + t
        for i in range(n):
            j = i + 1 if i + 1 < n else 0
            ax, ay, bx, by = px[i], py[i], px[j], py[j]
            if (max(ax, bx) < lox or min(ax, bx) > hix or max(ay, by) < loy
                    or min(ay, by) > hiy):
                continue
            if _segment_segment_d2(ax, ay, bx - ax, by - ay, ex, ey, dx, dy) < t2:
                return True
    for k in range(circles.shape[0]):
        ox, oy, r = circles[k, 0], circles[k, 1], circles[k, 2]
        if math.hypot(ox - cx, oy - cy) >= reach + r:
            continue
        tr = t + r
        for i in range(n):
            j = i + 1 if i + 1 < n else 0
            if _point_segment_d2(ox, oy, px[i], py[i], px[j] - px[i], py[j] - py[i]) < tr * tr:
                return True
    for k in range(probes.shape[0]):  # an obstacle wholly inside the shape
        dx, dy = probes[k, 0] - cx, probes[k, 1] - cy
        rho = math.hypot(dx, dy)
        if rho >= reach_g:
            continue
        if rho == 0.0:
            return True
        bx, by = (ct * dx + st * dy) / rho, (ct * dy - st * dx) / rho
        if rho <= _g_at(c, bx, by):
            return True
    return False


@njit(numba.void(R2, R1, R1, R1, I1, numba.float64, numba.float64, numba.boolean, R1, R1, R2,
                 R1, R2, R2, R2, I1, numba.int64, R2, numba.boolean[:]))
def star_hits(q, q_min, q_max, base, vary, m, hfac, valid, cos_t, sin_t, basis, bounds, edges,
              probes, big, big_owner, n_big, circles, out):
    """``out[i]``: configuration ``q[i] = [q_C, x, y, θ]`` leaves the bounds
    ``[q_min, q_max]``, is no certified star shape, or comes within ``m`` of an obstacle or a
    wall.

    ``base`` the Fourier coefficients, ``vary`` the indices ``q_C`` replaces; the ``K``
    sample directions ``(cos φ_i, sin φ_i)`` and ``basis (K, len(base))`` the Fourier basis at
    them; ``hfac = h²/8``; ``valid``: every ``q_C`` of the box gives ``g > 0`` (certified, so
    a configuration with nothing in reach needs no samples); ``bounds = (x_min, y_min,
    x_max, y_max)``; ``edges (E, 4)`` polygon edges as ``(x0, y0, dx, dy)``; ``probes (P, 2)``
    one vertex of each polygon and each circle's centre; ``big (B, 4)`` the edges of the
    ``n_big`` polygons big enough to contain the shape, ``big_owner`` their polygon;
    ``circles (C, 3)`` as ``(x, y, r)``.
    """
    nc = vary.shape[0]
    c = np.empty(base.shape[0])
    px, py = np.empty(basis.shape[0]), np.empty(basis.shape[0])
    for i in range(q.shape[0]):
        inside = True
        for d in range(q.shape[1]):
            inside = inside and q_min[d] <= q[i, d] <= q_max[d]
        if not inside:
            out[i] = True
            continue
        _coefficients(q, i, base, vary, c)
        out[i] = _hits_one(c, q[i, nc], q[i, nc + 1], q[i, nc + 2], m, hfac, valid, cos_t,
                           sin_t, basis, bounds, edges, probes, big, big_owner, n_big, circles,
                           px, py)


@njit(numba.void(R2, R1, I1, numba.float64, numba.float64[:]))
def chord_errors(q, base, vary, hfac, out):
    """``out[i]``: ``ε`` of configuration ``q[i]`` (how far its boundary strays from the
    ``K``-gon of its samples, ``hfac = h²/8``, ``h = 2π/K``)."""
    c = np.empty(base.shape[0])
    for i in range(q.shape[0]):
        _coefficients(q, i, base, vary, c)
        out[i] = _chord_error(c, hfac)
