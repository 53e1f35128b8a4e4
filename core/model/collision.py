"""Collision of the inflated shape with obstacles and world bounds; clearance; sweeps along τ.

Inflation by the safety margin ``m``:

* ellipses (``ellipse``, ``ellipse_fixed_area``): *exact*. The inflated region is the
  Minkowski sum ``E ⊕ disc(m)``, which lies between ``E(a+m, b+m)`` and ``E(a+λm, b+λm)``
  with ``λ = (a+b)/(2√(ab))``. The affine map ``x ↦ diag(1/a', 1/b') R(θ)ᵀ (x − C)`` sends each of
  the two to the unit disc, where a polygon edge touches iff its distance to the origin is
  ``< 1``; an edge between the two is decided by its exact distance to ``E`` (closed form:
  least at an endpoint or at the foot of a tangent point parallel to the edge). A circle
  obstacle collides iff the exact point–ellipse distance of its centre is ``< m + r``.
* Fourier stars: *certified*. The boundary is the ``K``-gon of its samples, which strays from
  it by at most a certified ``ε`` (the error of linear interpolation, from the coefficients'
  amplitudes); the polygon is tested with the margin ``m + ε``
  (:mod:`core.model.star_hits`, compiled). This never misses a point within ``m``; it
  over-inflates by at most ``2ε`` (:meth:`CollisionChecker.star_tolerance`), and ``K`` is
  chosen from the ``q_C`` box so that ``ε <= m/10`` (:func:`star_samples`).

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

from core.model.ellipse_hits import ellipse_hits
from core.model.geometry import (
    Obstacle,
    point_ellipse_distance_outside,
)
from core.model.shapes import TWO_PI, Ellipse, FourierStar, Shape
from core.model.star_hits import chord_errors, star_hits
from core.model.trajectory import Plan

CLEARANCE_SAMPLES = 512
#: the certified chord error ``ε`` of a star's polygon as a fraction of the margin
CHORD_ERROR = 0.1


def star_samples(shape: FourierStar, qc_lo, qc_hi, margin: float, rho_max: float) -> int:
    """``K``, the fewest boundary samples whose chords stay within ``CHORD_ERROR · m`` of the
    star anywhere in the ``q_C`` box (``ε = h²/8 · sup|p''|``, ``h = 2π/K``; at least 8; a
    hundredth of ``ρ_max`` stands in for a zero margin)."""
    eps = CHORD_ERROR * (margin if margin > 0 else 1e-2 * rho_max)
    h = math.sqrt(8.0 * eps / max(shape.acceleration_bound(qc_lo, qc_hi), 1e-300))
    return max(8, math.ceil(TWO_PI / h))


def _bounding_disc(o: Obstacle) -> tuple[np.ndarray, float]:
    """A disc containing the obstacle: centre and radius."""
    if o.kind == "circle":
        return o.center, o.radius
    centre = o.vertices.mean(axis=0)
    return centre, float(np.max(np.hypot(*(o.vertices - centre).T)))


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
                 q_min, q_max, *,
                 radius: tuple[float, np.ndarray, float] | None = None) -> None:
        """``radius``: the shape's ``(ρ_max, |∂g/∂q_C|_max, ρ_min)`` over the ``q_C`` box, when
        already known (:meth:`with_obstacles`); else computed here (on a grid: they cost more
        than the rest of the set-up)."""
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
        # the compiled kernel's view of the obstacles (core.model.ellipse_hits): (x0, y0, dx, dy)
        self._edge_rows = np.ascontiguousarray(np.concatenate([e0, d], 1))
        self._inv_len2 = 1.0 / np.where(len2 > 0, len2, 1.0)
        owner = (np.concatenate([np.full(len(o.vertices), i) for i, o in enumerate(polys)])
                 if polys else np.zeros(0, np.int64))
        self._circles = (np.array([[*o.center, o.radius] for o in circles]) if circles
                         else np.zeros((0, 3)))
        if radius is None:
            qc_lo, qc_hi = self.q_min[: shape.n_c], self.q_max[: shape.n_c]
            rho_max, dg_max = shape.radius_bounds(qc_lo, qc_hi)
            radius = (rho_max, dg_max, shape.radius_lower_bound(qc_lo, qc_hi))
        self.rho_max, self.dg_max, self._rho_min = radius
        # Only polygons wide enough to hold the smallest inscribed disc of the shape can contain
        # it whole; the others are caught by their edges alone.
        big = [i for i, o in enumerate(polys)
               if np.min(np.ptp(o.vertices, axis=0)) >= 2 * self._rho_min]
        in_big = np.isin(owner, big)
        self._big_rows = np.ascontiguousarray(self._edge_rows[in_big].reshape(-1, 4))
        self._big_owner = (np.searchsorted(np.asarray(big), owner[in_big]).astype(np.int64)
                           if big else np.zeros(0, np.int64))
        self._n_big = len(big)
        self._bounds_t = tuple(float(v) for v in self.bounds)
        self._prepared = _prepare(self.obstacles)
        if isinstance(shape, FourierStar):
            self._star_setup(polys, circles)

    def _star_setup(self, polys: list[Obstacle], circles: list[Obstacle]) -> None:
        """The compiled star test's view: the sample directions and Fourier basis at them,
        ``h²/8``, one probe point per obstacle (a vertex, a centre)."""
        shape = self.shape
        qc_lo, qc_hi = self.q_min[: shape.n_c], self.q_max[: shape.n_c]
        k = star_samples(shape, qc_lo, qc_hi, self.margin, self.rho_max)
        phi = np.arange(k) * (TWO_PI / k)
        self.star_k = k
        self._star_hfac = (TWO_PI / k) ** 2 / 8.0
        self._star_base = np.asarray(shape.coeffs, float)
        self._star_vary = np.asarray(shape.vary, np.int64)
        self._star_cs = (np.cos(phi), np.sin(phi))
        self._star_basis = np.ascontiguousarray(shape._basis(phi)[0])
        self._star_valid = bool(self._rho_min > 0.0)
        self._probes = np.array([o.vertices[0] for o in polys] + [o.center for o in circles],
                                float).reshape(-1, 2)

    def with_obstacles(self, obstacles: Sequence[Obstacle]) -> CollisionChecker:
        """The same shape, bounds and margin against ``obstacles`` (a robot's ``O`` grew): the
        shape's radius bounds are carried over, not computed again."""
        return CollisionChecker(self.shape, obstacles, self.bounds, self.margin, self.q_min,
                                self.q_max, radius=(self.rho_max, self.dg_max, self._rho_min))

    def inflated(self, extra: float) -> CollisionChecker:
        """The same checker with the margin grown by ``extra`` (a configuration it finds free
        has a clearance of at least ``m + extra``: the planner's clearance levels)."""
        return CollisionChecker(self.shape, self.obstacles, self.bounds, self.margin + extra,
                                self.q_min, self.q_max,
                                radius=(self.rho_max, self.dg_max, self._rho_min))

    @property
    def rho_min(self) -> float:
        """A lower bound of the shape's radius ``g`` over the ``q_C`` box."""
        return float(self._rho_min)

    # ---------- point-wise predicates ----------
    def in_bounds(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, float)
        ok = np.all((q >= self.q_min) & (q <= self.q_max), axis=-1)
        return ok & self.shape.valid_qc(q[..., : self.shape.n_c])

    def collides(self, q: np.ndarray) -> np.ndarray:
        """True where the inflated shape at ``q`` hits an obstacle, a wall, or leaves the bounds."""
        q = np.atleast_1d(np.asarray(q, float))
        flat = q.reshape(-1, q.shape[-1])
        if isinstance(self.shape, Ellipse):
            return self._ellipse_hits(flat).reshape(q.shape[:-1])
        return self._star_hits(flat).reshape(q.shape[:-1])

    def _ellipse_hits(self, q: np.ndarray) -> np.ndarray:
        """Exact test of ``dist(E, obstacle) < m`` for the ellipse ``E`` of semi-axes (a, b)
        at configurations ``q (k, n)`` (and of the bounds, as :meth:`in_bounds`).

        ``E ⊕ disc(m)`` lies between two ellipses (compare support functions):
        ``E(a+m, b+m) ⊆ E ⊕ disc(m) ⊆ E(a+λm, b+λm)`` with ``λ = (a+b)/(2√(ab)) >= 1`` (the
        largest ratio of ``sqrt(a²w + b²(1−w))`` to ``a w + b(1−w)`` over ``w ∈ [0, 1]``).
        The affine map onto the unit disc decides an edge against each of them exactly; only
        edges between the two need the exact segment–ellipse distance (closed form: the
        endpoints and the tangent points parallel to the edge). Circles compare the exact
        point–ellipse distance of their centre with ``m + r`` (bracketed the same way first);
        walls use the exact support ``h_E + m``. Compiled:
        :func:`core.model.ellipse_hits.ellipse_hits`.
        """
        a, b = self.shape.axes(q[:, : self.shape.n_c])
        out = np.empty(len(q), bool)
        ellipse_hits(q, self.q_min, self.q_max, self.shape.n_c, np.broadcast_to(a, out.shape),
                     np.broadcast_to(b, out.shape), self.margin, self.bounds, self._edge_rows,
                     self._inv_len2, self._big_rows, self._big_owner, self._n_big,
                     self._circles, out)
        return out

    def star_tolerance(self, q: np.ndarray) -> np.ndarray:
        """``2ε``: the most the certified star test over-inflates at ``q (..., n)`` (the
        polygon's chords are within ``ε`` of the boundary and it is tested at ``m + ε``)."""
        q = np.atleast_1d(np.asarray(q, float))
        flat = np.ascontiguousarray(q.reshape(-1, q.shape[-1]))
        out = np.empty(len(flat))
        chord_errors(flat, self._star_base, self._star_vary, self._star_hfac, out)
        return 2.0 * out.reshape(q.shape[:-1])

    def _star_hits(self, q: np.ndarray) -> np.ndarray:
        """The certified test of ``dist(S, obstacle) < m`` for Fourier stars at ``q (k, n)``
        (and of the bounds): :func:`core.model.star_hits.star_hits`."""
        out = np.empty(len(q), bool)
        star_hits(q, self.q_min, self.q_max, self._star_base, self._star_vary, self.margin,
                  self._star_hfac, self._star_valid, *self._star_cs, self._star_basis,
                  self.bounds, self._edge_rows, self._probes, self._big_rows, self._big_owner,
                  self._n_big, self._circles, out)
        return out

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
        """The exact clearance of my ellipse at ``q`` when positive (:func:`ellipse_clearance`)."""
        assert isinstance(self.shape, Ellipse)
        prep = self._prepared if obstacles is self.obstacles else None
        return ellipse_clearance(self.shape, q, self._bounds_t, obstacles, prep)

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


def ellipse_clearance(shape: Ellipse, q: np.ndarray, bounds: tuple[float, ...],
                      obstacles: Sequence[Obstacle], prepared: list | None = None
                      ) -> float | None:
    """The exact clearance of the ellipse ``shape`` at ``q`` when it is positive, else None
    (``bounds``: the world's; ``prepared``: :func:`_prepare` of ``obstacles``, if at hand).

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
    qc, c, th = shape.split(q)
    a_arr, b_arr = shape.axes(qc)
    a, b = float(a_arr), float(b_arr)
    cx, cy, ct, st = float(c[0]), float(c[1]), math.cos(float(th)), math.sin(float(th))
    xmin, ymin, xmax, ymax = bounds
    hx, hy = math.hypot(a * ct, b * st), math.hypot(a * st, b * ct)
    best = min(cx - hx - xmin, xmax - cx - hx, cy - hy - ymin, ymax - cy - hy)
    if not best > 0.0:
        return None
    reach = max(a, b)
    ia2, ib2 = 1.0 / (a * a), 1.0 / (b * b)
    prep = prepared if prepared is not None else _prepare(obstacles)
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
