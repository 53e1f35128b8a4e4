"""Planner benchmark (by hand): RRT iterations and nodes per second, and time to first solution
on the paper scenario with every obstacle known, over many seeds.

    python bench/bench_planner.py [--seeds 40] [--budget 1.0] [--config configs/paper.toml]

Times are CPU seconds of this process (robust to a busy machine). Prints the percentiles of
the time to the first solution, the fraction of seeds solved within the
budget, and the distribution of plan_cost / lower_bound. One process, one core.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import load
from core.planner.planning import lower_bound, rrt_settings
from core.planner.rrt import DimtRRT


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/paper.toml")
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--budget", type=float, default=1.0, help="seconds per seed for 'solved'")
    ap.add_argument("--cap", type=float, default=10.0, help="give up after this many seconds")
    args = ap.parse_args()
    scen = load(args.config)
    sc = scen.shape
    checker = CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds, sc.margin,
                               sc.q_min, sc.q_max)
    lb = lower_bound(scen)
    times, iters, ratios, nodes_rate, it_rate = [], [], [], [], []
    for seed in range(args.seeds):
        p = DimtRRT(checker, sc.v_max, sc.a_max, sc.goal, rrt_settings(scen), seed=seed)
        p.reset(0.0, sc.start, np.zeros(sc.shape.n))
        t0 = time.process_time()
        plan = None
        while plan is None and time.process_time() - t0 < args.cap:
            plan = p.grow(10)
        el = time.process_time() - t0
        times.append(el if plan is not None else np.inf)
        iters.append(p.stats.iterations)
        nodes_rate.append(p.size / el)
        it_rate.append(p.stats.iterations / el)
        if plan is not None:
            ratios.append(plan.cost() / lb)
        shown = f"{el:.3f} s" if plan else "none"
        print(f"seed {seed:3d}: {shown:>9}  "
              f"{p.stats.iterations:6d} iterations  {p.size:6d} nodes", flush=True)
    t = np.array(times)
    solved = np.isfinite(t)
    print()
    print(f"scenario {scen.name}: {args.seeds} seeds, lower bound {lb:.2f} s")
    print(f"iterations/s  median {np.median(it_rate):8.0f}")
    print(f"nodes/s       median {np.median(nodes_rate):8.0f}")
    print(f"first solution: solved {solved.mean() * 100:.0f}% within {args.cap:.0f} s, "
          f"{(t <= args.budget).mean() * 100:.0f}% within {args.budget:.1f} s")
    for q in (10, 50, 90, 95):
        tq = np.percentile(t, q, method="higher")
        iq = np.percentile(iters, q, method="higher")
        print(f"  p{q:<3d} {tq:8.3f} s   ({iq:7.0f} iterations)")
    if ratios:
        r = np.array(ratios)
        print(f"plan_cost / lower_bound: min {r.min():.2f}  median {np.median(r):.2f}  "
              f"max {r.max():.2f}")


if __name__ == "__main__":
    main()
