"""Kept tree or fresh bounded trees (issue 22, item 1), side by side, from one root.

From ``x_0`` of a map (every obstacle known), for the same total of iterations and the same
shortcut tries: **kept**: one tree (rewired) grown ``rounds × per_round`` iterations, its best
plan refined by ``shortcut_share`` tries per iteration after each round's share; **fresh**: a
new tree every round (the round's own stream), bounded by the best plan so far (what the
rounds do: ``RoundPlanner.start`` clears the tree, ``finish`` refines), the best kept and
refined the same way. Prints the best cost / LB after each quarter of the rounds and the CPU.

    python bench/bench_keep.py [--config configs/paper.toml] [--seeds 3] [--rounds 20]
                               [--per-round 400]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
from lower_bound import lower_bounds

from core.model.config import load
from core.planner.planning import refine_tries
from core.planner.rounds import RoundPlanner


def run(scen, seed: int, rounds: int, per_round: int, keep: bool) -> tuple[list[float], float]:
    sc = scen.shape
    rp = RoundPlanner(scen, seed)
    tree = rp.tree
    best = None
    out = []
    c0 = time.process_time()
    rng = np.random.default_rng([seed, 11])
    for r in range(rounds):
        if not keep or r == 0:
            tree.clear()
            tree.reseed([seed, r])
            tree.reset(0.0, sc.start, np.zeros_like(sc.start))
        bound = best.duration if best is not None else math.inf
        found = tree.grow(per_round, bound=bound)
        if found is not None and (best is None or found.duration < best.duration):
            best = found
        if best is not None:
            best = tree.refine(best, best.t0, refine_tries(tree.settings, per_round), rng)
        if (r + 1) % max(1, rounds // 4) == 0:
            out.append(best.duration if best is not None else math.inf)
    return out, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/paper.toml")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--per-round", type=int, default=400)
    args = ap.parse_args()
    scen = load(args.config)
    lb = lower_bounds(scen)[0]
    print(f"{scen.name}: LB {lb:.1f} s; best cost / LB after each quarter of {args.rounds} "
          f"rounds of {args.per_round} iterations, median over seeds 0..{args.seeds - 1}")
    print("| tree | 1/4 | 2/4 | 3/4 | 4/4 | CPU s |")
    print("|---|---|---|---|---|---|")
    for keep in (True, False):
        runs = [run(scen, s, args.rounds, args.per_round, keep) for s in range(args.seeds)]
        cols = [statistics.median(r[0][i] for r in runs) / lb for i in range(4)]
        cpu = statistics.median(r[1] for r in runs)
        print(f"| {'kept' if keep else 'fresh, bounded'} | "
              + " | ".join(f"{c:.2f}" for c in cols) + f" | {cpu:.1f} |", flush=True)


if __name__ == "__main__":
    main()
