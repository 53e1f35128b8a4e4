"""The distributed team against the single-process planner, same scenario, same total compute.

    python bench/bench_protocol.py [--config configs/small.toml] [--seeds 5] [--all-known]

Per seed, side by side:

- ``run``: ``ringfence run`` in lockstep, N robot processes, each growing its own tree with
  ``planner.iterations_per_round`` iterations per round; the token protocol commits the best;
- ``sim xN``: ``ringfence sim`` with one tree and ``N × iterations_per_round`` per round: the
  same total compute in one process;
- ``sim x1``: one tree with ``iterations_per_round`` (a single robot's compute).

Printed: final plan cost (s of mission), cost / obstacle-free lower bound, improvements
committed (and by how many distinct robots), and the time to the first plan (CPU wall of the
holder's first search; the first plan is one robot's search in both, so it is the same tree
for a seed). The sim knows every obstacle: use a scenario whose obstacles are all known, or
``--all-known`` (the config's unknown obstacles are made known to the team too).
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import tempfile
from pathlib import Path

from bench_run import run

from core.model.config import Scenario, load
from ringfence.sim import Simulation

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "small.toml"))
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--all-known", action="store_true",
                    help="the team knows every obstacle from the start, as the sim does")
    args = ap.parse_args()
    scen = load(args.config)
    tmpdir = tempfile.mkdtemp(prefix="bench-protocol-")
    try:
        report(args, scen, tmpdir)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def report(args: argparse.Namespace, scen: Scenario, tmpdir: str) -> None:
    if args.all_known:
        text = re.sub(r"(?m)^known\s*=\s*false\s*$", "known = true",
                      Path(args.config).read_text())
        args.config = str(Path(tmpdir) / Path(args.config).name)
        Path(args.config).write_text(text)
        scen = load(args.config)
        assert all(o.known for o in scen.world.obstacles)
    n, k = scen.team.robots, scen.planner.iterations_per_round
    rows = []
    with tempfile.TemporaryDirectory(dir=tmpdir) as tmp:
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
