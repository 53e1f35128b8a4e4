"""Star-shape benchmark (by hand): the Fourier star's RRT iteration rate and collision-check
rate against an ellipse's on the same map, and the checker's set-up time for 3..8 varying
coefficients.

    python bench/bench_star.py [--config configs/star.toml] [--seeds 5] [--iterations 1500]

The ellipse twin of the scenario has ``q_C = [a, b]`` over the star's radius range, the same
map, pose bounds, limits and planner settings. Iterations/s: ``--iterations`` RRT iterations
from the start per seed (median over seeds); checks/s: one batch of 20,000 configurations drawn
uniformly from ``[q_min, q_max]``. Set-up: :class:`CollisionChecker` of a 4-harmonic star with
its first ``n`` coefficients varying, with the analytic radius bounds, and (for ``n <= 4``) the
``9^n`` grid they replace (``Shape.radius_bounds``, still the ellipses'). CPU seconds of this
process, one core.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import Scenario, load
from core.model.shapes import Ellipse, FourierStar, Shape
from core.planner.planning import rrt_settings
from core.planner.rrt import DimtRRT


def ellipse_twin(scen: Scenario) -> Scenario:
    """The scenario with an ellipse ``(a, b)`` in place of the star, over its radius range."""
    sc = scen.shape
    nc = sc.shape.n_c
    lo = sc.shape.radius_lower_bound(sc.q_min[:nc], sc.q_max[:nc])
    hi, _ = sc.shape.radius_bounds(sc.q_min[:nc], sc.q_max[:nc])
    r0 = float(sc.shape.g(np.zeros(1), sc.start[:nc])[0])

    def pose(q, ab):
        return np.r_[ab, q[nc:]]

    v, a = float(np.max(sc.v_max[:nc])), float(np.max(sc.a_max[:nc]))
    shape = dataclasses.replace(
        sc, shape=Ellipse(), start=pose(sc.start, [r0, r0]), goal=pose(sc.goal, [r0, r0]),
        q_min=pose(sc.q_min, [max(lo, 0.5), max(lo, 0.5)]), q_max=pose(sc.q_max, [hi, hi]),
        v_max=pose(sc.v_max, [v, v]), a_max=pose(sc.a_max, [a, a]))
    return dataclasses.replace(scen, shape=shape)


def checker_of(scen: Scenario) -> CollisionChecker:
    sc = scen.shape
    return CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds, sc.margin,
                            sc.q_min, sc.q_max)


def rates(scen: Scenario, seeds: int, iterations: int) -> tuple[float, float]:
    """(median RRT iterations/s over seeds, collision checks/s)."""
    sc = scen.shape
    checker = checker_of(scen)
    qs = np.random.default_rng(0).uniform(sc.q_min, sc.q_max, (20000, sc.shape.n))
    checker.collides(qs[:10])
    t0 = time.process_time()
    checker.collides(qs)
    checks = len(qs) / (time.process_time() - t0)
    it = []
    for seed in range(seeds):
        p = DimtRRT(checker, sc.v_max, sc.a_max, sc.goal, rrt_settings(scen), seed=seed)
        p.reset(0.0, sc.start, np.zeros(sc.shape.n))
        t0 = time.process_time()
        p.grow(iterations)
        it.append(p.stats.iterations / (time.process_time() - t0))
    return float(np.median(it)), checks


def setup_times(scen: Scenario) -> None:
    sc = scen.shape
    coeffs = (8.0, 0.4, -0.2, 1.0, 0.5, 0.2, -0.1, 0.1, 0.05)
    print("set-up of the checker (configs' map), 4-harmonic star, first n coefficients vary:")
    print(f"  {'n':>2} {'analytic':>10} {'rho_max':>8} {'rho_min':>8} {'K':>4}"
          f" {'9^n grid':>10} {'grid rho_max':>12}")
    for n in range(3, 9):
        shape = FourierStar(coeffs=coeffs, vary=tuple(range(n)))
        base = np.asarray(coeffs[:n])
        q_min = np.r_[base - 0.3, sc.q_min[-3:]]
        q_max = np.r_[base + 0.3, sc.q_max[-3:]]
        t0 = time.process_time()
        ch = CollisionChecker(shape, scen.world.obstacles, scen.world.bounds, sc.margin, q_min,
                              q_max)
        el = time.process_time() - t0
        grid = "-"
        grid_rho = "-"
        if n <= 4:
            t0 = time.process_time()
            rho, _ = Shape.radius_bounds(shape, q_min[:n], q_max[:n])
            grid = f"{time.process_time() - t0:8.3f} s"
            grid_rho = f"{rho / 1.05:12.3f}"  # without its 5% pad
        print(f"  {n:>2} {el:8.4f} s {ch.rho_max:8.3f} {ch._rho_min:8.3f} {ch.star_k:>4}"
              f" {grid:>10} {grid_rho}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/star.toml")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--iterations", type=int, default=1500)
    args = ap.parse_args()
    scen = load(args.config)
    if not isinstance(scen.shape.shape, FourierStar):
        raise SystemExit(f"{args.config}: shape.kind must be star")
    twin = ellipse_twin(scen)
    star_it, star_ck = rates(scen, args.seeds, args.iterations)
    ell_it, ell_ck = rates(twin, args.seeds, args.iterations)
    ch = checker_of(scen)
    over = float(ch.star_tolerance(scen.shape.start))
    print(f"scenario {scen.name}: star of {scen.shape.shape.n_c} varying coefficients, "
          f"K = {ch.star_k} chords, over-inflation <= {over:.3f} m at the start "
          f"(margin {scen.shape.margin} m)")
    print(f"{'':18} {'star':>10} {'ellipse':>10} {'ellipse/star':>13}")
    print(f"{'iterations/s':18} {star_it:10.0f} {ell_it:10.0f} {ell_it / star_it:13.2f}")
    print(f"{'checks/s':18} {star_ck:10.0f} {ell_ck:10.0f} {ell_ck / star_ck:13.2f}")
    print()
    setup_times(scen)


if __name__ == "__main__":
    main()
