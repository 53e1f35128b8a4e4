"""The distributed team against the single-process planner, same scenario, same total compute.

    python bench/bench_protocol.py [--config configs/small.toml] [--seeds 5]

Per seed, side by side:

- ``run``: ``ringfence run`` in lockstep, N robot processes, each growing its own tree with
  ``planner.iterations_per_round`` iterations per round; the token protocol commits the best;
- ``sim xN``: ``ringfence sim`` with one tree and ``N × iterations_per_round`` per round: the
  same total compute in one process;
- ``sim x1``: one tree with ``iterations_per_round`` (a single robot's compute).

Printed: final plan cost (s of mission), cost / obstacle-free lower bound, improvements
committed (and by how many distinct robots), and the time to the first plan (CPU wall of the
holder's first search; the first plan is one robot's search in both, so it is the same tree
for a seed). Use a scenario whose obstacles are all known (the sim knows every obstacle).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from bench_run import run

from ringfence.sim import Simulation
from world.config import load

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "small.toml"))
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    scen = load(args.config)
    n, k = scen.team.robots, scen.planner.iterations_per_round
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(1, args.seeds + 1):
            r = run(args.config, Path(tmp), seed=seed)
            sims = {}
            for label, iters in ((f"sim x{n}", n * k), ("sim x1", k)):
                sim = Simulation(scen, seed=seed, team=False, iterations=iters)
                sims[label] = sim.run()
            lb = sims["sim x1"]["lower_bound"]
            row = {"seed": seed, "lb": lb,
                   "run": (r["plan_cost"], r["improvements"], len(r.get("plan_authors", [])),
                           r.get("first_plan_wall"), r["reached_goal"])}
            for label, s in sims.items():
                row[label] = (s["plan_cost"], s["improvements"], 1, s["first_plan_wall"],
                              s["reached_goal"])
            rows.append(row)
            print(f"seed {seed}: lower bound {lb:.2f} s")
            for label in ("run", f"sim x{n}", "sim x1"):
                cost, imp, who, first, ok = row[label]
                print(f"  {label:>8}: cost {cost:7.2f} s ({cost / lb:.3f} x LB), "
                      f"{imp:2d} improvements by {who} robot(s), first plan "
                      f"{first:.2f} s wall, goal {ok}")
    for label in ("run", f"sim x{n}", "sim x1"):
        ratios = [row[label][0] / row["lb"] for row in rows]
        firsts = [row[label][3] for row in rows]
        print(f"{label:>8}: cost/LB median {statistics.median(ratios):.3f} "
              f"(min {min(ratios):.3f}, max {max(ratios):.3f}); first plan median "
              f"{statistics.median(firsts):.2f} s wall; n={len(rows)}")


if __name__ == "__main__":
    main()
