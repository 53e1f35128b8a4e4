"""Cost against planning budget (by hand): the committed plan's cost over the lower bound, after
30 s of mission and at arrival, for 40, 400 and 4000 RRT iterations per round, one tree
(``--planner single``) and the team (every robot's tree and the token protocol), in process.

    python bench/bench_budget.py [--config configs/paper.toml] [--budgets 40,400,4000]
                                 [--modes single,team] [--seeds 1]

Mission time is the lockstep clock: each round grows exactly its iteration budget, whatever
it costs, so a larger budget dilates wall time, not the mission. The CPU seconds a round took
are printed beside (the paper gives each robot 1 s of its own CPU per round: the budget whose
CPU per round is ~1 s is the paper's). Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

from core.model.config import load
from core.model.mission import plan_cost
from core.planner.planning import lower_bound
from ringfence.sim import Simulation

AT = 30.0  # s of mission after which the committed plan is read


def run(scen, mode: str, budget: int, seed: int) -> tuple[float, float, float, int]:
    """(cost at AT, cost at arrival, CPU s per round, rounds) of one mission."""
    scen = dataclasses.replace(scen, planner=dataclasses.replace(
        scen.planner, iterations_per_round=budget))
    sim = Simulation(scen, seed, noise=False, record=False, team=(mode == "team"),
                     iterations=budget)
    t0 = time.process_time()
    if not sim.plan_first():
        return math.inf, math.inf, 0.0, 0
    c0 = time.process_time()
    at = math.inf
    while sim.t < scen.time_limit and not sim.at_goal():
        sim.step()
        if math.isinf(at) and sim.t >= AT:
            at = plan_cost(sim.plan, scen.shape)
    rounds = max(1, int(sim.t / scen.planner.round))
    end = plan_cost(sim.plan, scen.shape) if sim.at_goal() else math.inf
    print(f"{mode:6s} {budget:5d}: first plan {c0 - t0:.1f} s CPU, mission "
          f"{time.process_time() - c0:.1f} s CPU", file=sys.stderr, flush=True)
    return at, end, (time.process_time() - c0) / rounds, rounds


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/paper.toml")
    ap.add_argument("--budgets", default="40,400,4000")
    ap.add_argument("--modes", default="single,team")
    ap.add_argument("--seeds", type=int, default=1)
    args = ap.parse_args()
    scen = load(args.config)
    lb = lower_bound(scen)
    print(f"{scen.name}: lower bound {lb:.1f} s; committed cost / LB after {AT:.0f} s and at "
          "arrival, CPU s per round (all robots of a team together)")
    print(f"{'mode':6s} {'iters':>5s} {'seed':>4s} {'@30s':>6s} {'end':>6s} {'CPU/round':>9s}")
    for mode in args.modes.split(","):
        for budget in (int(b) for b in args.budgets.split(",")):
            for seed in range(args.seeds):
                at, end, cpu, _ = run(scen, mode, budget, scen.seed + seed)
                print(f"{mode:6s} {budget:5d} {seed:4d} {at / lb:6.2f} {end / lb:6.2f} "
                      f"{cpu:9.3f}", flush=True)


if __name__ == "__main__":
    main()
