"""Collision of the inflated shape with obstacles and world bounds; clearance; sweeps along τ.

Inflation by the safety margin ``m``:

* ellipses (``ellipse``, ``ellipse_fixed_area``): *exact*. The inflated region is the
  Minkowski sum ``E ⊕ disc(m)``, which lies between ``E(a+m, b+m)`` and ``E(a+λm, b+λm)``
  with ``λ = (a+b)/(2√(ab))``. The affine map ``x ↦ diag(1/a', 1/b') R(θ)ᵀ (x − C)`` sends each of
  the two to the unit disc, where a polygon edge touches iff its distance to the origin is
  ``< 1``; an edge between the two is decided by its exact distance to ``E`` (closed form:
  least at an endpoint or at the foot of a tangent point parallel to the edge). A circle
  obstacle collides iff the exact point–ellipse distance of its centre is ``< m + r``.
* star shapes: ``K`` boundary samples; the shape collides iff a sample lies within
  ``m + h/2`` of an obstacle (``h`` the largest gap between consecutive samples) or an obstacle
  vertex lies inside the shape. This never misses a point within ``m``; it over-inflates by at
  most ``h/2`` (the stated tolerance, reported by :meth:`CollisionChecker.star_tolerance`).

The configuration bounds ``[q_min, q_max]`` are part of the free space. ``clearance`` is the
signed distance from the (un-inflated) shape to the nearest obstacle or world wall (negative
means overlap). For ellipses it is exact whenever the shape is clear of everything (the
support function for the walls, the exact point–ellipse distance for circles and polygon
vertices, the tangent-line distance for the inside of polygon edges): never more than the
true clearance, within the ~1e-12 relative tolerance of the Newton iteration. Otherwise (star
shapes, or an ellipse touching or overlapping something) it comes from ``k`` = 512 boundary
samples refined 64-fold around the nearest one (within 1 cm of a 8192-sample evaluation on
the paper map; sampling can only overestimate a positive distance).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from world.geometry import (
    Obstacle,
    point_ellipse_distance,
    point_ellipse_distance_outside,
    points_in_polygons,
    tangent_candidate_distance,
)
from world.shapes import Ellipse, Shape
from world.trajectory import Plan

STAR_SAMPLES = 256
CLEARANCE_SAMPLES = 512


def _bounding_disc(o: Obstacle) -> tuple[np.ndarray, float]:
    """A disc containing the obstacle: centre and radius."""
    if o.kind == "circle":
        return o.center, o.radius
    centre = o.vertices.mean(axis=0)
    return centre, float(np.max(np.hypot(*(o.vertices - centre).T)))


def _unit_segment_meets(ux: np.ndarray, uy: np.ndarray, vx: np.ndarray, vy: np.ndarray,
                        ai: np.ndarray, bi: np.ndarray) -> np.ndarray:
    """Does the body-frame segment ``u + s v, s ∈ [0, 1]`` enter the open ellipse ``(ai, bi)``?

    Under ``diag(1/ai, 1/bi)`` (the affine map onto the unit disc): the segment's distance to
    the origin is ``< 1``.
    """
    px, py, qx, qy = ux / ai, uy / bi, vx / ai, vy / bi
    qq = qx * qx + qy * qy
    s = np.clip(-(px * qx + py * qy) / np.where(qq > 0, qq, 1.0), 0.0, 1.0)
    px += s * qx
    py += s * qy
    return px * px + py * py < 1.0


def _prepare(obstacles: Sequence[Obstacle]) -> list[tuple[tuple[float, float, float],
                                                         Obstacle,
                                                         list[tuple[float, float]] | None]]:
    """Per obstacle: its bounding disc ``(x, y, r)``, itself, and its vertices (None: circle)."""
    out = []
    for o in obstacles:
        oc, orad = _bounding_disc(o)
        verts = (None if o.kind != "polygon"
                 else [(float(x), float(y)) for x, y in o.vertices])
        out.append(((float(oc[0]), float(oc[1]), float(orad)), o, verts))
    return out


class CollisionChecker:
    """Checks configurations ``q (..., n)`` of one shape against a set of obstacles."""

    def __init__(self, shape: Shape, obstacles: Sequence[Obstacle], bounds, margin: float,
                 q_min, q_max) -> None:
        self.shape = shape
        self.obstacles = tuple(obstacles)
        self.bounds = np.asarray(bounds, float)
        self.margin = float(margin)
        self.q_min = np.asarray(q_min, float)
        self.q_max = np.asarray(q_max, float)
        polys = [o for o in self.obstacles if o.kind == "polygon"]
        circles = [o for o in self.obstacles if o.kind == "circle"]
        self._edges = (np.concatenate([o.edges() for o in polys]) if polys
                       else np.zeros((0, 2, 2)))
        e0, d = self._edges[:, 0], self._edges[:, 1] - self._edges[:, 0]
        len2 = np.sum(d * d, -1)
        self._edge_terms = (e0[:, 0].copy(), e0[:, 1].copy(), d[:, 0].copy(), d[:, 1].copy(),
                            1.0 / np.where(len2 > 0, len2, 1.0))
        self._owner = (np.concatenate([np.full(len(o.vertices), i) for i, o in enumerate(polys)])
                       if polys else np.zeros(0, np.int64))
        self._n_polys = len(polys)
        self._vertices = (np.concatenate([o.vertices for o in polys]) if polys
                          else np.zeros((0, 2)))
        self._circles = (np.array([[*o.center, o.radius] for o in circles]) if circles
                         else np.zeros((0, 3)))
        qc_lo, qc_hi = self.q_min[: shape.n_c], self.q_max[: shape.n_c]
        self.rho_max, self.dg_max = shape.radius_bounds(qc_lo, qc_hi)
        # Only polygons wide enough to hold the smallest inscribed disc of the shape can contain
        # it whole; the others are caught by their edges alone.
        rho_min = shape.radius_lower_bound(qc_lo, qc_hi)
        big = [i for i, o in enumerate(polys)
               if np.min(np.ptp(o.vertices, axis=0)) >= 2 * rho_min]
        self._big = np.isin(self._owner, big)
        self._big_ids = np.searchsorted(np.asarray(big), self._owner[self._big]) if big else None
        self._n_big = len(big)
        self._bounds_t = tuple(float(v) for v in self.bounds)
        self._prepared = _prepare(self.obstacles)

    def with_obstacles(self, obstacles: Sequence[Obstacle]) -> CollisionChecker:
        return CollisionChecker(self.shape, obstacles, self.bounds, self.margin, self.q_min,
                                self.q_max)

    # ---------- point-wise predicates ----------
    def in_bounds(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, float)
        ok = np.all((q >= self.q_min) & (q <= self.q_max), axis=-1)
        return ok & self.shape.valid_qc(q[..., : self.shape.n_c])

    def collides(self, q: np.ndarray) -> np.ndarray:
        """True where the inflated shape at ``q`` hits an obstacle, a wall, or leaves the bounds."""
        q = np.atleast_1d(np.asarray(q, float))
        ok = self.in_bounds(q)
        hit = np.zeros(q.shape[:-1], bool)
        if np.any(ok):
            qs = q[ok]
            if isinstance(self.shape, Ellipse):
                hit[ok] = self._ellipse_hits(qs)
            else:
                hit[ok] = self._star_hits(qs)
        return hit | ~ok

    def _ellipse_hits(self, q: np.ndarray) -> np.ndarray:
        """Exact test of ``dist(E, obstacle) < m`` for the ellipse ``E`` of semi-axes (a, b).

        ``E ⊕ disc(m)`` lies between two ellipses (compare support functions):
        ``E(a+m, b+m) ⊆ E ⊕ disc(m) ⊆ E(a+λm, b+λm)`` with ``λ = (a+b)/(2√(ab)) >= 1`` (the
        largest ratio of ``sqrt(a²w + b²(1−w))`` to ``a w + b(1−w)`` over ``w ∈ [0, 1]``).
        The affine map onto the unit disc decides an edge against each of them exactly; only
        edges between the two need the exact segment–ellipse distance (closed form: the
        endpoints and the tangent points parallel to the edge, :meth:`_edges_within`). Circles
        compare the exact point–ellipse distance of their centre with ``m + r`` (bracketed the
        same way first); walls use the exact support ``h_E + m``.
        """
        m = self.margin
        qc, c, th = self.shape.split(q)
        a, b = self.shape.axes(qc)
        ct, st = np.cos(th), np.sin(th)
        hx = np.hypot(a * ct, b * st) + m
        hy = np.hypot(a * st, b * ct) + m
        xmin, ymin, xmax, ymax = self.bounds
        hit = ((c[:, 0] - hx < xmin) | (c[:, 0] + hx > xmax) | (c[:, 1] - hy < ymin)
               | (c[:, 1] + hy > ymax))
        lam = (a + b) / (2.0 * np.sqrt(a * b))
        reach = np.maximum(a, b) + m
        if len(self._edges):
            # broad phase: (configuration, edge) pairs within reach of the centre
            ex, ey, dx, dy, inv_len2 = self._edge_terms
            rx, ry = ex[None, :] - c[:, None, 0], ey[None, :] - c[:, None, 1]  # e0 − C
            s = np.clip(-(rx * dx + ry * dy) * inv_len2, 0.0, 1.0)
            gx, gy = rx + s * dx, ry + s * dy
            qi, ei = np.nonzero(gx * gx + gy * gy < (reach * reach)[:, None])
            if len(qi):
                cq, ctq, stq = c[qi], ct[qi], st[qi]
                aq, bq = a[qi], b[qi]
                # both ends of each edge in the body frame R(θ)ᵀ(p − C), once
                wx, wy = ex[ei] - cq[:, 0], ey[ei] - cq[:, 1]
                ux, uy = ctq * wx + stq * wy, ctq * wy - stq * wx
                wx, wy = dx[ei], dy[ei]
                vx, vy = ctq * wx + stq * wy, ctq * wy - stq * wx  # edge direction
                inner = _unit_segment_meets(ux, uy, vx, vy, aq + m, bq + m)
                mo = m * lam[qi]
                outer = _unit_segment_meets(ux, uy, vx, vy, aq + mo, bq + mo)
                touch = inner.copy()
                amb = outer & ~inner
                if np.any(amb):
                    p0 = np.stack([ux[amb], uy[amb]], -1)
                    p1 = p0 + np.stack([vx[amb], vy[amb]], -1)
                    touch[amb] = self._edges_within(p0, p1, aq[amb], bq[amb], mo[amb])
                hit |= np.bincount(qi[touch], minlength=len(q)) > 0
            if self._n_big:  # the whole shape inside a (big) polygon
                hit |= np.any(points_in_polygons(c, self._edges[self._big], self._big_ids,
                                                 self._n_big), -1)
        if len(self._circles):
            d = self._circles[None, :, :2] - c[:, None, :]
            r = self._circles[None, :, 2]
            qi, ki = np.nonzero(np.hypot(d[..., 0], d[..., 1]) < reach[:, None] + r)
            if len(qi):
                body = self._to_body(self._circles[ki, :2], c[qi], ct[qi], st[qi])
                aq, bq, mr = a[qi], b[qi], m + r[0, ki]
                # the same bracket for E ⊕ disc(m + r): inside the inner ellipse is a hit,
                # outside the outer one is free, only centres in between need the distance
                inner = (body[:, 0] / (aq + mr)) ** 2 + (body[:, 1] / (bq + mr)) ** 2 < 1.0
                lo = lam[qi] * mr
                outer = (body[:, 0] / (aq + lo)) ** 2 + (body[:, 1] / (bq + lo)) ** 2 < 1.0
                touch = inner.copy()
                amb = outer & ~inner
                if np.any(amb):
                    touch[amb] = point_ellipse_distance(body[amb], aq[amb], bq[amb]) < mr[amb]
                hit |= np.bincount(qi[touch], minlength=len(q)) > 0
        return hit

    def _edges_within(self, p0: np.ndarray, p1: np.ndarray, a: np.ndarray, b: np.ndarray,
                      mo: np.ndarray) -> np.ndarray:
        """``dist([p0, p1], E(a, b)) < m`` for body-frame edges between the two bracketing
        ellipses (they miss ``E(a+m, b+m)``, hence ``E``; ``mo = λm``).

        A segment that misses ``E`` is nearest to it at an endpoint or at the foot of a tangent
        point parallel to it (:func:`world.geometry.segment_ellipse_distance`): the tangent
        candidates are closed-form; an endpoint is within ``m`` only inside the outer ellipse
        ``E(a+λm, b+λm)``, and only those endpoints need the exact point–ellipse distance.
        """
        m = self.margin
        near = tangent_candidate_distance(p0, p1, a, b) < m
        rest = np.flatnonzero(~near)
        if len(rest):
            pts = np.concatenate([p0[rest], p1[rest]])
            aa, bb = np.tile(a[rest], 2), np.tile(b[rest], 2)
            mm = np.tile(mo[rest], 2)
            maybe = (pts[:, 0] / (aa + mm)) ** 2 + (pts[:, 1] / (bb + mm)) ** 2 < 1.0
            close = np.zeros(len(pts), bool)
            if np.any(maybe):
                close[maybe] = point_ellipse_distance(pts[maybe], aa[maybe], bb[maybe]) < m
            near[rest] = close.reshape(2, -1).any(0)
        return near

    @staticmethod
    def _to_body(p, c, ct, st) -> np.ndarray:
        """World points into the body frame: ``R(θ)ᵀ (p − C)``."""
        d = p - c
        return np.stack([ct * d[:, 0] + st * d[:, 1], -st * d[:, 0] + ct * d[:, 1]], -1)

    def star_tolerance(self, q: np.ndarray, k: int = STAR_SAMPLES) -> np.ndarray:
        """``h/2``: half the largest gap between consecutive boundary samples (over-inflation)."""
        pts = self.shape.boundary(q, k)
        gaps = np.linalg.norm(np.diff(pts, axis=-2, append=pts[..., :1, :]), axis=-1)
        return 0.5 * gaps.max(-1)

    def _star_hits(self, q: np.ndarray) -> np.ndarray:
        pts = self.shape.boundary(q, STAR_SAMPLES)  # (Q, K, 2)
        tol = self.margin + self.star_tolerance(q)
        dist = self._distance_to_obstacles(pts).min(-1)
        hit = np.any(dist < tol[:, None], axis=-1)
        probes = np.concatenate([self._vertices, self._circles[:, :2]])
        if len(probes):  # an obstacle wholly inside the shape
            hit |= np.any(self.shape.contains(probes[None], q[:, None, :]), axis=-1)
        xmin, ymin, xmax, ymax = self.bounds
        wall = np.minimum.reduce([pts[..., 0] - xmin, xmax - pts[..., 0], pts[..., 1] - ymin,
                                  ymax - pts[..., 1]]).min(-1)
        return hit | (wall < tol)

    def _distance_to_obstacles(self, pts: np.ndarray) -> np.ndarray:
        """Signed distance of points ``(..., 2)`` to every obstacle, ``(..., n_obstacles)``."""
        if not self.obstacles:
            return np.full(pts.shape[:-1] + (1,), np.inf)
        return np.stack([o.distance(pts) for o in self.obstacles], -1)

    # ---------- clearance (referee) ----------
    def clearance(self, q: np.ndarray, k: int = CLEARANCE_SAMPLES,
                  obstacles: Sequence[Obstacle] | None = None) -> float:
        """Signed distance from the shape at ``q`` to the nearest obstacle or wall.

        Negative means overlap.
        """
        obstacles = self.obstacles if obstacles is None else tuple(obstacles)
        q = np.asarray(q, float)
        if isinstance(self.shape, Ellipse):
            exact = self._ellipse_clearance(q, obstacles)
            if exact is not None:
                return exact
        gap = 2.0 * np.pi / k
        phi_k = np.arange(k) * gap
        pts = self.shape.boundary(q, phi=phi_k)
        xmin, ymin, xmax, ymax = self.bounds
        best = float(np.min([pts[:, 0] - xmin, xmax - pts[:, 0], pts[:, 1] - ymin,
                             ymax - pts[:, 1]]))
        # broad phase: |C − o_c| − r_o − R is a lower bound of the distance to obstacle o
        _, c, _ = self.shape.split(q)
        reach = float(np.max(np.hypot(*(pts - c).T)))
        lower = [float(np.hypot(*(c - oc))) - orad - reach
                 for oc, orad in map(_bounding_disc, obstacles)]
        for i in np.argsort(lower):
            if lower[i] >= best:
                break
            o = obstacles[i]
            dist = o.distance(pts)
            j = int(np.argmin(dist))
            # refine around the nearest sample: ±1 sample gap at 64x the resolution
            fine = self.shape.boundary(q, phi=phi_k[j] + np.linspace(-1.0, 1.0, 129) * gap)
            d = min(float(dist[j]), float(o.distance(fine).min()))
            probe = o.vertices if o.kind == "polygon" else o.center[None]
            rho, phi = self.shape.to_body(probe, q)
            depth = rho - self.shape.g(phi, q[: self.shape.n_c])
            if o.kind == "circle":
                depth = depth - o.radius
            if np.any(depth < 0):
                d = min(d, float(depth.min()))
            best = min(best, d)
        return best

    def _ellipse_clearance(self, q: np.ndarray, obstacles: Sequence[Obstacle]) -> float | None:
        """The exact clearance of the ellipse at ``q`` when it is positive, else None.

        In the body frame (centre at the origin, axes ``a, b``):

        * walls: the support function ``h(u) = sqrt(a² (u·e₁)² + b² (u·e₂)²)`` gives the
          extreme boundary point in each axis direction exactly;
        * circles: the exact point–ellipse distance of the centre, less the radius;
        * polygons: when no edge meets the ellipse (each edge tested exactly in the unit-disc
          frame, where it meets the disc iff its distance to the origin is ``<= 1``) and the
          centre is not inside, the distance is attained at a vertex (exact point–ellipse
          distance) or inside an edge, where the ellipse's tangent is parallel to it: the
          edge's line then lies ``n·p₀ − h(n)`` away (``n`` its unit normal pointing away from
          the centre), at the foot of the support point ``(a² n_x, b² n_y) / h(n)``, which
          counts only if that foot falls on the edge. The distance along an edge is convex, so
          these candidates contain its minimum.

        Anything touching or overlapping (a candidate ``<= 0``) returns None: the caller then
        measures the overlap by sampling, as before. Scalar Python: a referee evaluates one
        configuration against a few obstacles, where numpy's per-call overhead dominates.
        """
        qc, c, th = self.shape.split(q)
        a_arr, b_arr = self.shape.axes(qc)
        a, b = float(a_arr), float(b_arr)
        cx, cy, ct, st = float(c[0]), float(c[1]), math.cos(float(th)), math.sin(float(th))
        xmin, ymin, xmax, ymax = self._bounds_t
        hx, hy = math.hypot(a * ct, b * st), math.hypot(a * st, b * ct)
        best = min(cx - hx - xmin, xmax - cx - hx, cy - hy - ymin, ymax - cy - hy)
        if not best > 0.0:
            return None
        reach = max(a, b)
        ia2, ib2 = 1.0 / (a * a), 1.0 / (b * b)
        prep = self._prepared if obstacles is self.obstacles else _prepare(obstacles)
        for (ox, oy, orad), o, verts in prep:
            # broad phase: |C − o_c| − r_o − max(a, b) is a lower bound of the distance to o
            if math.hypot(cx - ox, cy - oy) - orad - reach >= best:
                continue
            if verts is None:  # a circle
                dx, dy = ox - cx, oy - cy
                x, y = ct * dx + st * dy, ct * dy - st * dx
                if x * x * ia2 + y * y * ib2 <= 1.0:
                    return None
                best = min(best, point_ellipse_distance_outside(x, y, a, b) - o.radius)
                if not best > 0.0:
                    return None
                continue
            body = [(ct * (vx - cx) + st * (vy - cy), ct * (vy - cy) - st * (vx - cx))
                    for vx, vy in verts]
            inside = False  # even-odd test of the centre (the origin) against the polygon
            for k, (x0, y0) in enumerate(body):
                x1, y1 = body[k - 1]
                if x0 * x0 * ia2 + y0 * y0 * ib2 <= 1.0:
                    return None  # a vertex inside the ellipse
                if (y0 > 0.0) != (y1 > 0.0) and 0.0 < x0 + (0.0 - y0) * (x1 - x0) / (y1 - y0):
                    inside = not inside
                # the edge against the unit disc (the affine image of the ellipse)
                u0, w0, du, dw = x0 / a, y0 / b, (x1 - x0) / a, (y1 - y0) / b
                den = du * du + dw * dw
                tt = min(1.0, max(0.0, -(u0 * du + w0 * dw) / den)) if den > 0.0 else 0.0
                if math.hypot(u0 + tt * du, w0 + tt * dw) <= 1.0:
                    return None  # an edge meets the ellipse
                d = point_ellipse_distance_outside(x0, y0, a, b)
                ex, ey = x1 - x0, y1 - y0
                length = math.hypot(ex, ey)
                if length > 0.0:
                    nx, ny = -ey / length, ex / length
                    s = nx * x0 + ny * y0
                    if s < 0.0:
                        nx, ny, s = -nx, -ny, -s
                    h = math.hypot(a * nx, b * ny)
                    if s - h > 0.0:
                        fx, fy = a * a * nx / h, b * b * ny / h
                        tf = ((fx - x0) * ex + (fy - y0) * ey) / (length * length)
                        if 0.0 <= tf <= 1.0:
                            d = min(d, s - h)
                best = min(best, d)
            if inside:
                return None  # the ellipse lies inside the polygon
            if not best > 0.0:
                return None
        return best

    # ---------- sweeps along τ ----------
    def sweep_step(self, vel_bound: np.ndarray) -> np.ndarray:
        """Time resolution for a sweep: ``δt = m / v_pt``.

        ``v_pt = |Ċ| + |θ̇| ρ_max + Σ_j |q̇_Cj| max|∂g/∂q_Cj|`` bounds the speed of every point of
        the region. Checking the inflated shape every ``δt`` keeps the true shape at least
        ``m/2`` from every obstacle in between, so nothing thinner than that can tunnel through.
        """
        v = np.asarray(vel_bound, float)
        nc = self.shape.n_c
        v_pt = (np.hypot(v[..., nc], v[..., nc + 1]) + np.abs(v[..., nc + 2]) * self.rho_max
                + np.sum(np.abs(v[..., :nc]) * self.dg_max, -1))
        return self.margin / np.maximum(v_pt, 1e-9)

    def sweep_times(self, plan: Plan, t_from: float | None = None) -> np.ndarray:
        """Check times along ``plan``: every breakpoint, at most ``δt`` apart on each segment."""
        step = self.sweep_step(plan.segment_velocity_bounds())
        t0 = plan.t0 if t_from is None else max(plan.t0, t_from)
        starts = np.maximum(plan.t[:-1], t0)
        ends = plan.t[1:]
        live = ends > starts
        if not np.any(live):
            return np.array([min(max(t0, plan.t0), plan.tf)])
        starts, ends, step = starts[live], ends[live], step[live]
        counts = np.maximum(1, np.ceil((ends - starts) / step).astype(int))
        idx = np.repeat(np.arange(len(starts)), counts)
        offs = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        times = starts[idx] + (ends[idx] - starts[idx]) * offs / counts[idx]
        return np.concatenate([times, [ends[-1]]])

    def first_collision(self, plan: Plan, t_from: float | None = None) -> float | None:
        """Earliest check time at which the inflated shape along ``plan`` collides, or None."""
        times = self.sweep_times(plan, t_from)
        hit = self.collides(plan.state(times)[0])
        if not np.any(hit):
            return None
        return float(times[int(np.argmax(hit))])

    def plan_free(self, plan: Plan, t_from: float | None = None) -> bool:
        return self.first_collision(plan, t_from) is None
