"""A lower bound of a map's mission time that sees the obstacles (issue 22, "A lower bound that
sees the obstacles"); the benches take the larger of it and the obstacle-free DIMT time as LB.

The shape holds the disc of its least radius ``ρ_min`` (over the ``q_C`` box) around its centre,
so the centre keeps ``ρ_min + margin`` from every obstacle (known or not) and from the world's
edges. ``x`` and ``y`` are double integrators with limits ``v``, ``a``, so the Chebyshev speed
``max(|ẋ|, |ẏ|)`` is at most ``min(v, a t, a (T − t))`` from rest to rest, and a centre path of
Chebyshev length ``L`` takes ``T >= L / v + v / a`` (``2 sqrt(L / a)`` when ``L < v² / a``). ``L``
is the L∞ geodesic among the inflated obstacles: a breadth-first search on a grid with
8-neighbour moves of equal cost, which is exact in free space; the obstacles are shrunk by a
cell's diagonal and 2 cells are taken off ``L``, so the grid only lowers it.

    python bench/lower_bound.py configs/paper.toml bench/maps/*.toml
"""

from __future__ import annotations

import math
import sys

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import Scenario, load
from core.planner.planning import lower_bound as free_bound

CELLS = 400  # cells along the world's longer side


def chebyshev_geodesic(scen: Scenario, cells: int = CELLS) -> float:
    """A lower bound of the L∞ length of any path of the shape's centre (inf: none)."""
    sc = scen.shape
    checker = CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds, sc.margin,
                               sc.q_min, sc.q_max)
    x0, y0, x1, y1 = scen.world.bounds
    h = max(x1 - x0, y1 - y0) / cells
    clear = checker.rho_min + sc.margin - h * math.sqrt(2.0)  # shrunk by a cell's diagonal
    xs = x0 + h * (np.arange(math.ceil((x1 - x0) / h)) + 0.5)
    ys = y0 + h * (np.arange(math.ceil((y1 - y0) / h)) + 0.5)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([gx, gy], -1)
    free = np.minimum.reduce([gx - x0, x1 - gx, gy - y0, y1 - gy]) >= clear
    for o in scen.world.obstacles:
        free &= o.distance(pts) >= clear
    nc = sc.shape.n_c
    cell = lambda q: (min(len(xs) - 1, max(0, int((q[nc] - x0) / h))),  # noqa: E731
                      min(len(ys) - 1, max(0, int((q[nc + 1] - y0) / h))))
    start, goal = cell(sc.start), cell(sc.goal)
    free[start] = free[goal] = True
    seen = np.zeros_like(free)
    seen[start] = True
    front = seen.copy()
    steps = 0
    while not seen[goal]:
        grown = front.copy()
        grown[1:] |= front[:-1]
        grown[:-1] |= front[1:]
        g2 = grown.copy()
        g2[:, 1:] |= grown[:, :-1]
        g2[:, :-1] |= grown[:, 1:]
        front = g2 & free & ~seen
        if not front.any():
            return math.inf
        seen |= front
        steps += 1
    return max(0.0, (steps - 2) * h)


def obstacle_bound(scen: Scenario, cells: int = CELLS) -> float:
    """``T >= L / v + v / a`` (or ``2 sqrt(L / a)``) for the geodesic ``L`` of the centre."""
    sc = scen.shape
    nc = sc.shape.n_c
    v = float(max(sc.v_max[nc], sc.v_max[nc + 1]))
    a = float(max(sc.a_max[nc], sc.a_max[nc + 1]))
    L = chebyshev_geodesic(scen, cells)
    if not math.isfinite(L):
        return math.inf
    return L / v + v / a if L >= v * v / a else 2.0 * math.sqrt(L / a)


def lower_bounds(scen: Scenario) -> tuple[float, float, float]:
    """``(LB, obstacle-free DIMT time, obstacle-seeing bound)``; LB is the larger."""
    free, seeing = free_bound(scen), obstacle_bound(scen)
    return max(free, seeing), free, seeing


if __name__ == "__main__":
    print("| map | obstacle-free DIMT (s) | obstacle-seeing (s) |")
    print("|---|---|---|")
    for path in sys.argv[1:]:
        _, free, seeing = lower_bounds(load(path))
        print(f"| {path} | {free:.1f} | {seeing:.1f} |", flush=True)
