"""Planar primitives: obstacles, segment distances, point-in-polygon, point-to-ellipse distance.

All functions are pure; the array ones are vectorized numpy, the scalar ellipse helpers
(used per configuration by the compiled collision kernel, :mod:`core.model.ellipse_hits`) are
compiled (:mod:`core.model.jit`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from core.model.jit import R1, helper, njit

MAX_OBSTACLES = 256  # a scenario's obstacles (the wire carries them all in one message)
MAX_VERTICES = 256  # a polygon's vertices (as the wire carries them)


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle: a simple polygon (``vertices (k, 2)``) or a circle (centre, radius).

    ``known`` says whether the team knows it from the start; unknown ones are learnt by sensing.
    """

    id: int
    kind: str  # "polygon" | "circle"
    vertices: np.ndarray | None = None
    center: np.ndarray | None = None
    radius: float = 0.0
    known: bool = True

    def edges(self) -> np.ndarray:
        """Polygon edges as ``(k, 2, 2)``; empty for circles."""
        if self.kind != "polygon":
            return np.zeros((0, 2, 2))
        v = self.vertices
        return np.stack([v, np.roll(v, -1, axis=0)], 1)

    def distance(self, p: np.ndarray) -> np.ndarray:
        """Signed distance from points ``p (..., 2)`` to the obstacle (negative inside)."""
        p = np.asarray(p, float)
        if self.kind == "circle":
            return np.linalg.norm(p - self.center, axis=-1) - self.radius
        e = self.edges()
        d = point_segment_distance(p[..., None, :], e[:, 0], e[:, 1]).min(-1)
        inside = points_in_polygon(p, self.vertices)
        return np.where(inside, -d, d)

    def to_wire(self) -> dict:
        if self.kind == "circle":
            return {"id": self.id, "circle": [*map(float, self.center), float(self.radius)]}
        return {"id": self.id, "polygon": self.vertices.tolist()}


def polygon(id: int, vertices, known: bool = True) -> Obstacle:
    return Obstacle(id=id, kind="polygon", vertices=np.asarray(vertices, float), known=known)


def circle(id: int, x: float, y: float, r: float, known: bool = True) -> Obstacle:
    return Obstacle(id=id, kind="circle", center=np.array([x, y], float), radius=float(r),
                    known=known)


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to segments ``[a, b]`` (all broadcast, last axis 2)."""
    ab = b - a
    den = np.sum(ab * ab, -1)
    t = np.sum((p - a) * ab, -1) / np.where(den > 0, den, 1.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def segments_intersect(a0, a1, b0, b1) -> np.ndarray:
    """True where segment ``[a0, a1]`` properly or improperly crosses ``[b0, b1]`` (broadcast)."""
    da, db = a1 - a0, b1 - b0
    d1 = _cross(db, a0 - b0)
    d2 = _cross(db, a1 - b0)
    d3 = _cross(da, b0 - a0)
    d4 = _cross(da, b1 - a0)
    return (d1 * d2 <= 0) & (d3 * d4 <= 0) & ~((d1 == 0) & (d2 == 0) & (d3 == 0) & (d4 == 0))


def _crossings(p: np.ndarray, v0: np.ndarray, v1: np.ndarray) -> np.ndarray:
    """Does the ray from ``p (..., 2)`` toward +x cross each edge ``[v0, v1]``? ``(..., E)``."""
    p = np.asarray(p, float)
    px, py = p[..., None, 0], p[..., None, 1]
    cond = (v0[:, 1] > py) != (v1[:, 1] > py)
    dy = v1[:, 1] - v0[:, 1]
    xint = v0[:, 0] + (py - v0[:, 1]) * (v1[:, 0] - v0[:, 0]) / np.where(dy != 0, dy, 1.0)
    return cond & (px < xint)


def points_in_polygons(p: np.ndarray, edges: np.ndarray, owner: np.ndarray,
                       count: int) -> np.ndarray:
    """Even-odd test of points ``p (..., 2)`` against many polygons at once.

    ``edges (E, 2, 2)`` are all polygons' edges, ``owner (E,)`` the polygon of each edge.
    Returns ``(..., count)`` booleans.
    """
    cross = _crossings(p, edges[:, 0], edges[:, 1]).astype(np.float64)
    onehot = (owner[:, None] == np.arange(count)[None, :]).astype(np.float64)
    return (np.rint(cross @ onehot).astype(np.int64) % 2) == 1


@helper
def in_some_polygon(cx: float, cy: float, edges, owner, count: int) -> bool:
    """Even-odd test of one point against ``count`` polygons, compiled: ``edges (E, 4)`` as
    ``(x0, y0, dx, dy)``, ``owner (E,)`` the polygon of each edge."""
    odd = np.zeros(count, np.bool_)
    for e in range(edges.shape[0]):
        x0, y0 = edges[e, 0], edges[e, 1]
        x1, y1 = edges[e, 0] + edges[e, 2], edges[e, 1] + edges[e, 3]
        if (y0 > cy) != (y1 > cy):
            dy = y1 - y0
            if cx < x0 + (cy - y0) * (x1 - x0) / (dy if dy != 0 else 1.0):
                odd[owner[e]] = not odd[owner[e]]
    for k in range(count):
        if odd[k]:
            return True
    return False


def points_in_polygon(p: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Even-odd crossing test of points ``p (..., 2)`` against one simple polygon."""
    crossings = _crossings(p, vertices, np.roll(vertices, -1, axis=0))
    return (np.count_nonzero(crossings, axis=-1) % 2) == 1


def point_ellipse_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed distance from body-frame points ``p (..., 2)`` to the ellipse with semi-axes ``a, b``.

    The closest boundary point is ``(a²x/(t+a²), b²y/(t+b²))`` where ``t`` solves
    ``f(t) = (a x/(t+a²))² + (b y/(t+b²))² − 1 = 0`` (Eberly). ``f`` is convex and decreasing
    on ``t > −min(a, b)²``: outside points start at ``t = 0`` (``f > 0``), where Newton's method
    converges monotonically; inside points are bisected on ``(−min(a, b)², 0]``. Negative inside.
    Exact outside; inside, the depth is exact off the axes and an upper bound (by the horizontal
    or vertical distance to the boundary) on them.
    """
    p = np.abs(np.asarray(p, float))
    x, y = p[..., 0], p[..., 1]
    a = np.broadcast_to(np.asarray(a, float), x.shape)
    b = np.broadcast_to(np.asarray(b, float), x.shape)
    ax2, by2, a2, b2 = (a * x) ** 2, (b * y) ** 2, a * a, b * b
    inside = (x / a) ** 2 + (y / b) ** 2 <= 1.0
    # start at the larger of 0 and the root of the dominant term (both left of the root)
    t = np.maximum(0.0, np.maximum(np.sqrt(ax2) - a2, np.sqrt(by2) - b2))
    t = np.where(inside, 0.0, t)
    for _ in range(30):  # Newton, outside points (monotone from the left)
        ua, ub = t + a2, t + b2
        f = ax2 / ua**2 + by2 / ub**2 - 1.0
        fp = -2.0 * (ax2 / ua**3 + by2 / ub**3)
        step = np.where(inside, 0.0, f / np.where(fp < 0, fp, -1.0))
        t = t - step
        if np.all(np.abs(step) <= 1e-12 * (1.0 + np.abs(t))):
            break
    if np.any(inside):
        emin2 = np.minimum(a2, b2)
        lo, hi = -emin2 * (1 - 1e-15), np.zeros_like(x)
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            pos = ax2 / (mid + a2) ** 2 + by2 / (mid + b2) ** 2 - 1.0 > 0
            lo, hi = np.where(pos, mid, lo), np.where(pos, hi, mid)
        t = np.where(inside, 0.5 * (lo + hi), t)
    cx = a2 * x / (t + a2)
    cy = b2 * y / (t + b2)
    d = np.hypot(x - cx, y - cy)
    # Inside points on an axis make the bracket degenerate (the foot point is then invalid);
    # the horizontal and vertical distances to the boundary are upper bounds of the depth.
    on_curve = np.abs((cx / a) ** 2 + (cy / b) ** 2 - 1.0) < 1e-9
    d = np.where(inside & ~on_curve, np.inf, d)
    dx = a * np.sqrt(np.clip(1.0 - (y / b) ** 2, 0.0, None)) - x
    dy = b * np.sqrt(np.clip(1.0 - (x / a) ** 2, 0.0, None)) - y
    d_in = np.minimum(d, np.minimum(dx, dy))
    return np.where(inside, -d_in, d)


@njit(numba.float64(numba.float64, numba.float64, numba.float64, numba.float64))
def point_ellipse_distance_outside(x: float, y: float, a: float, b: float) -> float:
    """Distance from one body-frame point ``(x, y)`` outside the ellipse ``(a, b)`` to it.

    The scalar form of :func:`point_ellipse_distance` for an outside point (the same Newton
    iteration on Eberly's ``f(t)``, from the same start, to the same tolerance), compiled:
    for callers that evaluate a handful of points, and for the collision kernel.
    """
    x, y = abs(x), abs(y)
    a2, b2 = a * a, b * b
    ax2, by2 = (a * x) ** 2, (b * y) ** 2
    t = max(0.0, a * x - a2, b * y - b2)
    for _ in range(30):
        ua, ub = t + a2, t + b2
        f = ax2 / (ua * ua) + by2 / (ub * ub) - 1.0
        fp = -2.0 * (ax2 / (ua * ua * ua) + by2 / (ub * ub * ub))
        step = f / fp if fp < 0 else f / -1.0
        t -= step
        if abs(step) <= 1e-12 * (1.0 + abs(t)):
            break
    return math.hypot(x - a2 * x / (t + a2), y - b2 * y / (t + b2))


def segment_ellipse_distance(p0: np.ndarray, p1: np.ndarray, a: np.ndarray,
                             b: np.ndarray) -> np.ndarray:
    """Exact distance from body-frame segments ``[p0, p1] (k, 2)`` to ellipses ``(a, b) (k,)``.

    Zero where the segment meets the (filled) ellipse: in the frame scaled by
    ``diag(1/a, 1/b)`` the segment comes within 1 of the origin. Otherwise the distance, convex
    along the segment, is least at an endpoint or at an interior point ``s*`` where it is
    stationary; there the foot ``e*`` on the ellipse has its normal ``s* − e*`` perpendicular to
    the segment, so ``e*`` is one of the two tangent points parallel to it,
    ``e± = ±(a² d_y, −b² d_x) / √(a² d_y² + b² d_x²)`` (:func:`tangent_gap`), and ``s*`` is its
    foot on the segment's line. Every
    candidate is the distance of a point of the segment to a point of the ellipse (never below
    the minimum), and the minimum is among them: the least candidate is exact.
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    a, b = np.broadcast_to(a, p0.shape[:-1]), np.broadcast_to(b, p0.shape[:-1])
    scale = np.stack([a, b], -1)
    meet = point_segment_distance(np.zeros(2), p0 / scale, p1 / scale) <= 1.0
    out = np.zeros(p0.shape[:-1])
    far = ~meet
    if np.any(far):
        out[far] = _disjoint_segment_ellipse_distance(p0[far], p1[far], a[far], b[far])
    return out


def _disjoint_segment_ellipse_distance(p0: np.ndarray, p1: np.ndarray, a: np.ndarray,
                                       b: np.ndarray) -> np.ndarray:
    """:func:`segment_ellipse_distance` for segments known to miss the ellipse."""
    best = np.minimum(point_ellipse_distance(p0, a, b), point_ellipse_distance(p1, a, b))
    return np.minimum(best, tangent_candidate_distance(p0, p1, a, b))


@helper
def tangent_gap(x0: float, y0: float, x1: float, y1: float, a: float, b: float) -> float:
    """:func:`tangent_candidate_distance` of one segment ``[(x0, y0), (x1, y1)]``."""
    dx, dy = x1 - x0, y1 - y0
    dd = dx * dx + dy * dy
    best = math.inf
    if not dd > 0.0:
        return best
    inv = 1.0 / dd
    norm = math.sqrt(a * a * dy * dy + b * b * dx * dx)
    tx, ty = a * a * dy / norm, -b * b * dx / norm
    for sign in (1.0, -1.0):
        ex, ey = sign * tx, sign * ty
        s = ((ex - x0) * dx + (ey - y0) * dy) * inv
        if 0.0 <= s <= 1.0:
            best = min(best, math.hypot(x0 + s * dx - ex, y0 + s * dy - ey))
    return best


@njit(numba.void(R1, R1, R1, R1, R1, R1, numba.float64[:]))
def _tangent_gaps(x0, y0, x1, y1, a, b, out):
    for i in range(x0.shape[0]):
        out[i] = tangent_gap(x0[i], y0[i], x1[i], y1[i], a[i], b[i])


def tangent_candidate_distance(p0: np.ndarray, p1: np.ndarray, a: np.ndarray,
                               b: np.ndarray) -> np.ndarray:
    """Least distance from a tangent point parallel to ``[p0, p1]`` to its foot on the segment.

    ``inf`` where neither foot lies on the segment (or the segment is a point). Always the
    distance between a point of the segment and a point of the ellipse, so never below
    :func:`segment_ellipse_distance`; equal to it when the segment misses the ellipse and the
    minimum is interior.
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    shape = np.broadcast_shapes(p0.shape[:-1], p1.shape[:-1], np.shape(a), np.shape(b))
    args = [np.broadcast_to(x, shape).reshape(-1)
            for x in (p0[..., 0], p0[..., 1], p1[..., 0], p1[..., 1], a, b)]
    out = np.empty(math.prod(shape))
    _tangent_gaps(*[np.asarray(x, float) for x in args], out)
    return out.reshape(shape)


def same_obstacle(a: Obstacle, b: Obstacle) -> bool:
    """Same id and the same geometry (an obstacle that moved or changed is new knowledge)."""
    return a.id == b.id and a.to_wire() == b.to_wire()
