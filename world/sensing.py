"""Sensing: which true obstacles a robot sees (within ``world.sensing_range`` of its position),
and which of them a tick carries to it (:class:`SenseFeed`).
"""

from __future__ import annotations

import math

import numpy as np

from core.model.geometry import Obstacle

SENSE_REFRESH = 20  # ticks: the obstacles in range are re-sent at least this often


def refresh_due(k: int, rid: int, period: int = SENSE_REFRESH) -> bool:
    """Tick ``k`` re-sends robot ``rid`` its obstacle field: once every ``period`` ticks, at the
    robot's own phase, so at most ``⌈N / period⌉`` of ``N`` robots get it on any one tick."""
    return (k + rid) % period == 0


class SenseFeed:
    """The obstacle field each tick carries: the sensed set when it changed, and again every
    ``SENSE_REFRESH`` ticks (at robot ``i``'s own phase ``k ≡ −i``: the robots' refreshes are
    spread over the period, not all encoded, sent and parsed on one tick), else None."""

    def __init__(self) -> None:
        self._sent: dict[int, tuple[int, ...]] = {}  # robot -> obstacle ids last sent

    def field(self, k: int, rid: int, seen: list[Obstacle]) -> list[Obstacle] | None:
        """What tick ``k`` tells robot ``rid`` that senses ``seen``."""
        ids = tuple(o.id for o in seen)
        if ids != self._sent.get(rid) or refresh_due(k, rid):
            self._sent[rid] = ids
            return seen
        return None


class Sensor:
    """Which true obstacles lie within ``sensing_range`` of each robot's true position."""

    def __init__(self, obstacles: tuple[Obstacle, ...], sensing_range: float) -> None:
        self.obstacles = obstacles
        self.range = sensing_range
        # bounding circles: a cheap test first, the exact distance only near the boundary
        centres, radii = [], []
        for o in obstacles:
            c = o.center if o.kind == "circle" else o.vertices.mean(axis=0)
            centres.append(c)
            radii.append(o.radius if o.kind == "circle"
                         else float(np.max(np.linalg.norm(o.vertices - c, axis=1))))
        self._c = np.array(centres).reshape(-1, 2)
        self._r = np.array(radii)
        self._prep = [((float(c[0]), float(c[1])), float(r), o,
                       None if o.kind != "polygon" else [(float(x), float(y))
                                                          for x, y in o.vertices])
                      for c, r, o in zip(centres, radii, obstacles, strict=True)]

    def in_range(self, p: np.ndarray) -> list[list[Obstacle]]:
        """For robots at ``p (N, 2)``: the obstacles within range of each (exact distance).

        Scalar Python (a handful of robots and obstacles per tick), with the arithmetic of
        ``Obstacle.distance`` (the same operations, so the same decisions): the bounding circle
        rules an obstacle out, a polygon vertex within range rules it in, and only the rest
        need the distance to the edges (and the inside test).
        """
        out: list[list[Obstacle]] = [[] for _ in range(len(p))]
        if not self.obstacles:
            return out
        rng = self.range
        pts = [(float(x), float(y)) for x, y in np.asarray(p, float)]
        for (ox, oy), orad, o, verts in self._prep:
            for i, (px, py) in enumerate(pts):
                dx, dy = px - ox, py - oy
                if math.sqrt(dx * dx + dy * dy) - orad > rng:
                    continue
                if verts is None:  # a circle: the bounding circle is exact
                    out[i].append(o)
                    continue
                if any(math.sqrt((px - vx) * (px - vx) + (py - vy) * (py - vy)) <= rng
                       for vx, vy in verts):
                    out[i].append(o)
                    continue
                if _polygon_distance(px, py, verts) <= rng:
                    out[i].append(o)
        return out


def _polygon_distance(px: float, py: float, verts: list[tuple[float, float]]) -> float:
    """``Obstacle.distance`` of one point to a polygon, in scalar Python (negative inside)."""
    best = math.inf
    inside = False
    n = len(verts)
    for k in range(n):
        ax, ay = verts[k]
        bx, by = verts[(k + 1) % n]
        abx, aby = bx - ax, by - ay
        den = abx * abx + aby * aby
        t = ((px - ax) * abx + (py - ay) * aby) / (den if den > 0 else 1.0)
        t = min(max(t, 0.0), 1.0)
        cx, cy = px - (ax + t * abx), py - (ay + t * aby)
        best = min(best, math.sqrt(cx * cx + cy * cy))
        dy = by - ay
        if (ay > py) != (by > py) and px < ax + (py - ay) * (bx - ax) / (dy if dy != 0 else 1.0):
            inside = not inside
    return -best if inside else best
