"""Random obstacles and their bounding discs, for the collision and star-shape tests."""

from __future__ import annotations

import math

import numpy as np

from core.model.geometry import (
    Obstacle,
    circle,
    polygon,
)
from core.model.shapes import TWO_PI

ALL_KINDS = ("circle", "polygon", "wall")


POLYGONS = ("polygon", "wall")


def random_obstacle(rng: np.random.Generator, i: int, centre, kinds=ALL_KINDS) -> Obstacle:
    """A circle, a star-shaped (possibly concave) polygon, or a thin rotated wall."""
    cx, cy = centre
    kind = kinds[int(rng.integers(len(kinds)))]
    if kind == "circle":
        return circle(i, cx, cy, rng.uniform(0.3, 10.0))
    if kind == "polygon":
        k = int(rng.integers(3, 9))
        # angular gaps stay below π, so the polygon is simple
        ang = np.sort(TWO_PI * (np.arange(k) + rng.uniform(0, 0.45, k)) / k)
        r = rng.uniform(0.5, 10.0, k)
        return polygon(i, np.c_[cx + r * np.cos(ang), cy + r * np.sin(ang)])
    length, width, th = rng.uniform(4, 30), rng.uniform(0.1, 0.9), rng.uniform(0, math.pi)
    u, n = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
    c = np.array([cx, cy])
    pts = [c + sx * length / 2 * u + sy * width / 2 * n for sx, sy in
           ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return polygon(i, pts)


def probe_points(o: Obstacle) -> np.ndarray:
    return o.vertices if o.kind == "polygon" else o.center[None]


def obstacle_radius(o: Obstacle) -> tuple[np.ndarray, float]:
    """A bounding disc of the obstacle."""
    if o.kind == "circle":
        return o.center, o.radius
    c = o.vertices.mean(0)
    return c, float(np.max(np.linalg.norm(o.vertices - c, axis=1)))

