"""Sensing: which true obstacles a robot sees (within ``world.sensing_range`` of its position)."""

from __future__ import annotations

import numpy as np

from world.geometry import Obstacle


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

    def in_range(self, p: np.ndarray) -> list[list[Obstacle]]:
        """For robots at ``p (N, 2)``: the obstacles within range of each (exact distance)."""
        out: list[list[Obstacle]] = [[] for _ in range(len(p))]
        if not self.obstacles:
            return out
        near = np.linalg.norm(p[:, None, :] - self._c[None], axis=-1) - self._r <= self.range
        for j in np.flatnonzero(near.any(axis=0)):
            o = self.obstacles[j]
            rows = np.flatnonzero(near[:, j])
            if o.kind == "polygon":  # the nearest vertex bounds the distance from above
                vd = np.linalg.norm(p[rows, None, :] - o.vertices[None], axis=-1).min(axis=1)
                sure, unsure = rows[vd <= self.range], rows[vd > self.range]
            else:
                sure, unsure = rows[:0], rows
            if len(unsure):
                sure = np.union1d(sure, unsure[o.distance(p[unsure]) <= self.range])
            for i in sure:
                out[i].append(o)
        return out
