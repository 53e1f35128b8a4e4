"""Safety over seeds: shape collisions, robot contacts and unavoidable stops (issue 17).

    python bench/bench_estop.py [--seeds 20] [--configs configs/estop2.toml configs/paper.toml]

Per config, ``--seeds`` missions of the in-process team (``ringfence sim --planner team``: the
robots' own decision cores over the in-memory ring, in lockstep, as a lockstep run), seeds
0..N−1. Printed per seed, then summed: goal reached (and when), shape collisions, robot
contacts (robot–obstacle / robot–robot, the referee's, ``team.robot_radius``), unavoidable
stops (``collision_unavoidable``), e-stops, whether every e-stop is accounted for (each
``estop`` event is a committed e-stop plan and the summary counts them), and for the configs
with two unknown walls the seeds in which two robots sensed different obstacles in one tick.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from core.model.config import load
from ringfence.sim import Simulation

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = [str(ROOT / "configs" / "estop2.toml"), str(ROOT / "configs" / "paper.toml")]


def accounted(s: dict[str, Any]) -> bool:
    evs = s["events"]
    stops = [e for e in evs if e["kind"] == "estop"]
    commits = [e for e in evs if e["kind"] == "plan_committed" and e.get("reason") == "estop"]
    return len(stops) == len(commits) == s["estops"]


def same_tick_pair(s: dict[str, Any]) -> bool:
    """Two robots sensed two different obstacles in one tick."""
    by_t: dict[float, set[tuple[int, int]]] = defaultdict(set)
    for e in s["events"]:
        if e["kind"] == "obstacle_sensed":
            by_t[e["t"]].add((e.get("robot_from"), e.get("obstacle")))
    return any(len({r for r, _ in v}) > 1 and len({o for _, o in v}) > 1
               for v in by_t.values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--configs", nargs="+", default=CONFIGS)
    args = ap.parse_args()
    print(f"{args.seeds} seeds per config, ringfence sim --planner team (lockstep), "
          f"{time.strftime('%Y-%m-%d')}")
    for cfg in args.configs:
        scen = load(cfg)
        print(f"\n{scen.name} ({cfg}), robot radius {scen.robot_radius:.2f} m")
        print(" seed  goal      t  coll  contacts(o/r)  unavoidable  estops  accounted  "
              "same-tick  wall")
        tot: dict[str, int] = defaultdict(int)
        times = []
        for seed in range(args.seeds):
            w0 = time.perf_counter()
            s = Simulation(scen, seed=seed, team=True).run()
            wall = time.perf_counter() - w0
            c = s["contacts"]
            ok, pair = accounted(s), same_tick_pair(s)
            tot["goal"] += bool(s["reached_goal"])
            tot["collisions"] += s["collisions"]
            tot["obstacle"] += c["obstacle"]
            tot["robot"] += c["robot"]
            tot["unavoidable"] += s["collisions_unavoidable"]
            tot["estops"] += s["estops"]
            tot["accounted"] += ok
            tot["pairs"] += pair
            if s["reached_goal"]:
                times.append(s["mission_time"])
            print(f" {seed:4d}  {'yes' if s['reached_goal'] else 'NO ':4s} "
                  f"{s['mission_time']:6.1f}  {s['collisions']:4d}  "
                  f"{c['obstacle']:6d}/{c['robot']:<6d}  {s['collisions_unavoidable']:11d}  "
                  f"{s['estops']:6d}  {'yes' if ok else 'NO':9s}  {'yes' if pair else '-':9s}"
                  f"  {wall:4.0f} s", flush=True)
        med = f"{statistics.median(times):.1f} s" if times else "—"
        print(f" all: goal {tot['goal']}/{args.seeds} (median t {med}), shape collisions "
              f"{tot['collisions']}, contacts {tot['obstacle']} robot–obstacle / {tot['robot']} "
              f"robot–robot, unavoidable stops {tot['unavoidable']}, e-stops {tot['estops']} "
              f"(accounted for in {tot['accounted']}/{args.seeds} seeds), two robots sensing "
              f"two obstacles in one tick in {tot['pairs']} seeds")


if __name__ == "__main__":
    main()
