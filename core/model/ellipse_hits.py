"""The exact ellipse-vs-obstacles test, compiled: ``dist(E(q), obstacles ∪ walls) < m``.

:meth:`core.model.collision.CollisionChecker.collides` calls it for ellipses. Per configuration
(semi-axes ``a, b``, centre ``C``, heading ``θ``), in this order, stopping at the first hit:

* walls: the support function, ``C_x ± h_x`` with ``h_x = √(a²cos²θ + b²sin²θ) + m`` (and
  ``h_y``) against the bounds;
* polygon edges within ``max(a, b) + m`` of ``C`` (broad phase), in the body frame
  ``R(θ)ᵀ(p − C)``: ``E ⊕ disc(m)`` lies between ``E(a+m, b+m)`` and ``E(a+λm, b+λm)``,
  ``λ = (a+b)/(2√(ab))``; each is decided exactly by the affine map onto the unit disc (the
  edge's distance to the origin ``< 1``); an edge meeting only the outer one is within ``m``
  iff a tangent point parallel to it or an endpoint is (:func:`core.model.geometry.tangent_gap`,
  :func:`core.model.geometry.point_ellipse_distance_outside`);
* the centre inside a polygon big enough to hold the whole shape (even-odd crossings);
* circles ``(o, r)``: the same bracket for ``E ⊕ disc(m + r)`` around the centre ``o``, the
  exact point–ellipse distance in between.

One loop per configuration instead of two dozen numpy calls per batch: a few hundred
nanoseconds per configuration and obstacle, whatever the batch size.
"""

from __future__ import annotations

import math

import numba

from core.model.geometry import in_some_polygon, point_ellipse_distance_outside, tangent_gap
from core.model.jit import R1, R2, helper, njit


@helper
def _meets_unit(ux: float, uy: float, vx: float, vy: float, ai: float, bi: float) -> bool:
    """Does the body-frame segment ``u + s v, s ∈ [0, 1]`` enter the open ellipse ``(ai, bi)``?

    Under ``diag(1/ai, 1/bi)`` (the affine map onto the unit disc): its distance to the
    origin is ``< 1``.
    """
    px, py, qx, qy = ux / ai, uy / bi, vx / ai, vy / bi
    qq = qx * qx + qy * qy
    s = -(px * qx + py * qy) / (qq if qq > 0 else 1.0)
    s = min(max(s, 0.0), 1.0)
    px += s * qx
    py += s * qy
    return px * px + py * py < 1.0


@helper
def _edge_hits(ux, uy, vx, vy, a, b, m, mo) -> bool:
    """The body-frame edge ``[u, u + v]`` comes within ``m`` of ``E(a, b)`` (``mo = λm``)."""
    if _meets_unit(ux, uy, vx, vy, a + m, b + m):
        return True
    if not _meets_unit(ux, uy, vx, vy, a + mo, b + mo):
        return False
    # between the brackets: it misses E(a+m, b+m), hence E; nearest at a tangent foot or an end
    x1, y1 = ux + vx, uy + vy
    if tangent_gap(ux, uy, x1, y1, a, b) < m:
        return True
    for x, y in ((ux, uy), (x1, y1)):
        if ((x / (a + mo)) ** 2 + (y / (b + mo)) ** 2 < 1.0
                and point_ellipse_distance_outside(x, y, a, b) < m):
            return True
    return False


@helper
def _hits_one(a, b, cx, cy, th, m, bounds, edges, inv_len2, big, big_owner, n_big,
              circles) -> bool:
    ct, st = math.cos(th), math.sin(th)
    hx = math.hypot(a * ct, b * st) + m
    hy = math.hypot(a * st, b * ct) + m
    if (cx - hx < bounds[0] or cx + hx > bounds[2] or cy - hy < bounds[1]
            or cy + hy > bounds[3]):
        return True
    lam = (a + b) / (2.0 * math.sqrt(a * b))
    reach = max(a, b) + m
    mo = m * lam
    for e in range(edges.shape[0]):
        rx, ry = edges[e, 0] - cx, edges[e, 1] - cy  # e0 − C
        dx, dy = edges[e, 2], edges[e, 3]
        s = min(max(-(rx * dx + ry * dy) * inv_len2[e], 0.0), 1.0)
        gx, gy = rx + s * dx, ry + s * dy
        if gx * gx + gy * gy >= reach * reach:
            continue
        ux, uy = ct * rx + st * ry, ct * ry - st * rx
        vx, vy = ct * dx + st * dy, ct * dy - st * dx
        if _edge_hits(ux, uy, vx, vy, a, b, m, mo):
            return True
    if n_big and in_some_polygon(cx, cy, big, big_owner, n_big):
        return True  # the whole shape inside a (big) polygon: its centre is
    for k in range(circles.shape[0]):
        ox, oy, r = circles[k, 0] - cx, circles[k, 1] - cy, circles[k, 2]
        if math.hypot(ox, oy) >= reach + r:
            continue
        x, y = ct * ox + st * oy, -st * ox + ct * oy
        mr = m + r
        if (x / (a + mr)) ** 2 + (y / (b + mr)) ** 2 < 1.0:
            return True
        lo = lam * mr
        if ((x / (a + lo)) ** 2 + (y / (b + lo)) ** 2 < 1.0
                and point_ellipse_distance_outside(x, y, a, b) < mr):
            return True
    return False


@njit(numba.void(R2, R1, R1, numba.int64, R1, R1, numba.float64, R1, R2, R1, R2,
                 numba.types.Array(numba.int64, 1, "A", readonly=True), numba.int64, R2,
                 numba.boolean[:]))
def ellipse_hits(q, q_min, q_max, nc, a, b, m, bounds, edges, inv_len2, big, big_owner, n_big,
                 circles, out):
    """``out[i]``: configuration ``q[i] = [q_C, x, y, θ]`` (semi-axes ``a[i], b[i]``) leaves
    the bounds ``[q_min, q_max]``, is no proper ellipse (``a, b <= 0``), or comes within
    ``m`` of an obstacle or a wall.

    ``bounds = (x_min, y_min, x_max, y_max)``; ``edges (E, 4)`` polygon edges as
    ``(x0, y0, dx, dy)`` with ``inv_len2 = 1/|d|²``; ``big (B, 4)`` the edges of the
    ``n_big`` polygons big enough to contain the shape, ``big_owner`` their polygon;
    ``circles (C, 3)`` as ``(x, y, r)``.
    """
    for i in range(q.shape[0]):
        inside = a[i] > 0.0 and b[i] > 0.0
        for d in range(q.shape[1]):
            inside = inside and q_min[d] <= q[i, d] <= q_max[d]
        out[i] = not inside or _hits_one(a[i], b[i], q[i, nc], q[i, nc + 1], q[i, nc + 2], m,
                                         bounds, edges, inv_len2, big, big_owner, n_big,
                                         circles)
