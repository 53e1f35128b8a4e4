"""Cost against planning budget (by hand): the committed plan's cost over the lower bound, after
30 s of mission and at arrival, for 40, 400 and 4000 RRT iterations per round and the paper's
budget (``cpu``: each robot's ``planner.round`` s of its own CPU time per round), one tree
(``--planner single``) and the team (every robot's tree and the token protocol), in process.

    python bench/bench_budget.py [--config configs/paper.toml] [--budgets 40,400,4000,cpu]
                                 [--modes single,team] [--seeds 1] [--first-seed S]
    python bench/bench_budget.py --suite bench/maps [--modes team] [--seeds 1]

``--suite``: issue 16's target per map, the committed cost after 30 s of mission over the map's
best-known cost (each map's own iteration budget unless ``--budgets`` is given).

LB is the larger of the obstacle-free DIMT time and the bound that sees the obstacles
(``bench/lower_bound.py``, issue 22).

Mission time is the lockstep clock: a round grows exactly its budget, whatever it costs, so a
larger budget dilates wall time, not the mission. The CPU seconds a round took (all robots of
a team together) are printed beside. Per row: the median over the seeds of cost/LB at 30 s and
at arrival (inf: not arrived), and the share of rounds whose committed plan improved. Each
mission's own line goes to stderr as it ends.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import sys
import time
from pathlib import Path

from lower_bound import lower_bounds  # (bench/lower_bound.py, beside this script)

from core.model.config import load
from core.model.mission import plan_cost
from ringfence.sim import Simulation

AT = 30.0  # s of mission after which the committed plan is read


@dataclasses.dataclass(frozen=True)
class Mission:
    at: float  # cost(τ) at AT
    end: float  # cost(τ) at arrival (inf: none)
    cpu_round: float  # CPU s per round, the whole team
    improvements: int
    rounds: int


def run(scen, mode: str, budget: str, seed: int) -> Mission:
    """One mission of ``mode`` (single|team) with ``budget`` (iterations per round, or cpu)."""
    p = scen.planner
    p = (dataclasses.replace(p, budget="cpu") if budget == "cpu"
         else dataclasses.replace(p, budget="iterations", iterations_per_round=int(budget)))
    scen = dataclasses.replace(scen, planner=p)
    sim = Simulation(scen, seed, noise=False, record=False, team=(mode == "team"),
                     iterations=p.iterations_per_round)
    t0 = time.process_time()
    if not sim.plan_first():  # (stepping needs a plan: say so rather than search on here)
        print(f"{mode:6s} {budget:>5s} seed {seed}: no first plan within first_plan_budget",
              file=sys.stderr, flush=True)
        return Mission(math.inf, math.inf, 0.0, 0, 0)
    c0 = time.process_time()
    at = math.inf
    def arrived() -> bool:  # (no plan yet: the team is still searching)
        return sim.plan is not None and sim.at_goal()

    while sim.t < scen.time_limit and not arrived():
        sim.step()
        if math.isinf(at) and sim.t >= AT and sim.plan is not None:
            at = plan_cost(sim.plan, scen.shape)
    rounds = max(1, int(sim.t / scen.planner.round))
    end = plan_cost(sim.plan, scen.shape) if arrived() else math.inf
    if math.isinf(at):  # arrived before AT: the plan it flew
        at = end
    cpu = time.process_time() - c0
    s = sim.summary(arrived())
    print(f"{mode:6s} {budget:>5s} seed {seed}: first plan {c0 - t0:.1f} s CPU, mission "
          f"{cpu:.1f} s CPU, cost {at:.1f} @{AT:.0f}s, {end:.1f} at arrival, "
          f"{s['improvements']} improvements", file=sys.stderr, flush=True)
    return Mission(at, end, cpu / rounds, s["improvements"], rounds)


def suite(directory: Path, modes: list[str], budgets: list[str], seeds: int) -> None:
    """Item 2's target on every map of ``directory``: the committed plan after AT s of
    mission over the best-known cost (``best_known.json`` beside the maps, written by
    ``bench_planner.py --best-known``) and over the lower bound, median over ``seeds``."""
    known_path = directory / "best_known.json"
    known = json.loads(known_path.read_text()) if known_path.exists() else {}
    print(f"committed cost after {AT:.0f} s of mission / best-known cost ({known_path}) and "
          "/ lower bound, median over seeds")
    print(f"| map | mode | budget per round | @{AT:.0f} s / best-known | @{AT:.0f} s / LB |"
          " arrival / LB |")
    print("|---|---|---|---|---|---|")
    for path in sorted(directory.glob("*.toml")):
        scen = load(path)
        lb, best = lower_bounds(scen)[0], known.get(path.stem, math.nan)
        for mode in modes:
            for budget in budgets or [str(scen.planner.iterations_per_round)]:
                ms = [run(scen, mode, budget, scen.seed + i) for i in range(seeds)]
                at = statistics.median(m.at for m in ms)
                end = statistics.median(m.end for m in ms)
                print(f"| {path.stem} | {mode} | {budget} | {at / best:.2f} | {at / lb:.2f} | "
                      f"{end / lb:.2f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", type=Path, default=None,
                    help="a directory of maps (bench/maps): the target against best-known")
    ap.add_argument("--config", default="configs/paper.toml")
    ap.add_argument("--budgets", default="40,400,4000,cpu")
    ap.add_argument("--modes", default="single,team")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--first-seed", type=int, default=None, help="default: the scenario's")
    args = ap.parse_args()
    if args.suite is not None:  # (budgets: each map's own unless given)
        given = "--budgets" in sys.argv
        suite(args.suite, args.modes.split(","), args.budgets.split(",") if given else [],
              args.seeds)
        return
    scen = load(args.config)
    lb, free, seeing = lower_bounds(scen)
    first = scen.seed if args.first_seed is None else args.first_seed
    seeds = list(range(first, first + args.seeds))
    print(f"{scen.name}: LB {lb:.1f} s (the larger of the obstacle-free DIMT time {free:.1f} s "
          f"and the obstacle-seeing bound {seeing:.1f} s, bench/lower_bound.py); median over "
          f"seeds {seeds} of the committed cost / LB after {AT:.0f} s and at arrival (and in "
          "s); CPU s per round (a team's robots together); improvements committed per mission")
    print(f"| mode | budget per round | @{AT:.0f} s | arrival | arrival (s) | CPU s/round |"
          " improvements |")
    print("|---|---|---|---|---|---|---|")
    for mode in args.modes.split(","):
        for budget in args.budgets.split(","):
            ms = [run(scen, mode, budget, s) for s in seeds]
            label = (f"{scen.planner.round:g} s CPU per robot" if budget == "cpu"
                     else f"{budget} iterations")
            print(f"| {mode} | {label} | {statistics.median(m.at for m in ms) / lb:.2f} | "
                  f"{statistics.median(m.end for m in ms) / lb:.2f} | "
                  f"{statistics.median(m.end for m in ms):.1f} | "
                  f"{statistics.median(m.cpu_round for m in ms):.3f} | "
                  f"{statistics.median(m.improvements for m in ms):g} |", flush=True)


if __name__ == "__main__":
    main()
