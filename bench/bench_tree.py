"""One tree from ``x_0`` (every obstacle known): its best cost as it grows, and what shortcuts
make of its first solution (issue 22), per seed.

    python bench/bench_tree.py [--config configs/paper.toml] [--seeds 3] [--at 500,2000,4000,8000]
                               [--tries 400] [--set rewire=false]

Per seed: the first solution's cost over the obstacle-free DIMT bound, the same refined by
``--tries`` shortcut tries (and their CPU s), then the tree's best cost at each ``--at``
iteration count (with the CPU s at the last) and its counters.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from core.model.config import load
from core.planner.planning import lower_bound
from core.planner.rounds import RoundPlanner


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/paper.toml")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--at", default="500,2000,4000,8000")
    ap.add_argument("--tries", type=int, default=400)
    ap.add_argument("--set", action="append", default=[], help="planner field=value")
    args = ap.parse_args()
    scen = load(args.config)
    for kv in args.set:
        key, val = kv.split("=", 1)
        old = getattr(scen.planner, key)
        new = val.lower() == "true" if isinstance(old, bool) else type(old)(val)
        scen = dataclasses.replace(scen, planner=dataclasses.replace(scen.planner, **{key: new}))
    lb, sc = lower_bound(scen), scen.shape
    at = [int(x) for x in args.at.split(",")]
    print(f"{scen.name}: obstacle-free bound {lb:.1f} s; cost / bound")
    print("| seed | first | shortcut (CPU s) | " + " | ".join(f"{a}" for a in at)
          + " | CPU s | solutions | goal joins | parents | rewired |")
    print("|---" * (6 + len(at)) + "|---|")
    for seed in range(args.seeds):
        tree = RoundPlanner(scen, seed).tree
        tree.reset(0.0, sc.start, np.zeros_like(sc.start))
        c0 = time.process_time()
        first = None
        while first is None and tree.stats.iterations < 20000:
            first = tree.grow(16)
        if first is None:
            print(f"| {seed} | none |")
            continue
        c1 = time.process_time()
        cut = tree.refine(first, first.t0, args.tries, np.random.default_rng([seed, 99]))
        c2 = time.process_time()
        costs = []
        for a in at:
            tree.grow(max(0, a - tree.stats.iterations))
            costs.append(tree.best.cost() / lb if tree.best is not None else float("inf"))
        s = tree.stats
        print(f"| {seed} | {first.cost() / lb:.2f} | {cut.cost() / lb:.2f} ({c2 - c1:.2f}) | "
              + " | ".join(f"{c:.2f}" for c in costs)
              + f" | {time.process_time() - c0 - (c2 - c1):.1f} | {s.solutions} | "
              f"{s.goal_joins} | {s.parents_chosen} | {s.rewired} |", flush=True)


if __name__ == "__main__":
    main()
