"""Planner benchmark (by hand): time to a first solution over many seeds, one map or a suite.

    python bench/bench_planner.py [--config configs/paper.toml] [--seeds 40] [--budget 1.0]
    python bench/bench_planner.py --suite [bench/maps] [--seeds 20] [--cap 10] [--ompl rrt,sst]
    python bench/bench_planner.py --suite --best-known 60     # record bench/maps/best_known.json

One map: per seed the CPU time to the first solution, then its percentiles, the fraction solved
within ``--budget`` and ``--cap``, iterations/s and cost/lower bound.

``--suite``: every ``*.toml`` of the directory (bench/maps/: maps made to break planners), per
map over ``--seeds`` seeds: % first-solved within 1 s and within ``--cap`` s, median and p95
(unsolved seeds count as infinite), first cost / lower bound and first cost / best-known cost.
``--ompl rrt,sst`` adds OMPL's control-space RRT and SST on the same maps (bench/ompl_setup.py:
our collision checker as the state validity checker, the same lower bound) side by side, as
the ratio of their median to ours. ``--best-known S`` grows every planner for ``S`` s per seed
(ours: the tree keeps improving after its first solution) and records the best cost per map in
``bench/maps/best_known.json``.

Times are CPU seconds of this process (``time.process_time``: one core, robust to a busy
machine); the seeds run one after another. Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import Scenario, load
from core.planner.planning import lower_bound, rrt_settings
from core.planner.rrt import DimtRRT
from core.planner.rrt_settings import RRTSettings
from runtime.files import write_atomic

MAPS = Path(__file__).parent / "maps"
BEST_KNOWN = MAPS / "best_known.json"


def checker_of(scen: Scenario) -> CollisionChecker:
    """The checker of every known and unknown obstacle (the bench plans with full knowledge)."""
    sc = scen.shape
    return CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds, sc.margin,
                            sc.q_min, sc.q_max)


@dataclass
class Run:
    """One seed of one planner on one map: first-solution CPU time and cost, best cost."""

    first_s: float = math.inf
    first_cost: float = math.inf
    best_cost: float = math.inf
    iterations: int = 0
    nodes: int = 0
    cpu: float = 0.0


SETTINGS: dict[str, object] = {}  # --set overrides of the tree's settings (experiments)


def run_ours(scen: Scenario, checker: CollisionChecker, seed: int, cap: float,
             improve: float = 0.0) -> Run:
    """Grow our tree from the start until a first solution (or ``cap`` CPU seconds), then on
    for ``improve`` CPU seconds more (each solution lowers the bound)."""
    sc = scen.shape
    settings = dataclasses.replace(rrt_settings(scen), **SETTINGS)
    p = DimtRRT(checker, sc.v_max, sc.a_max, sc.goal, settings, seed=seed)
    p.reset(0.0, sc.start, np.zeros(sc.shape.n))
    r = Run()
    t0 = time.process_time()
    plan = None
    while plan is None and time.process_time() - t0 < cap:
        plan = p.grow(10)
    r.cpu = time.process_time() - t0
    if plan is not None:
        r.first_s, r.first_cost = r.cpu, plan.cost()
        r.best_cost = improve_for(p, scen, checker, settings, seed, improve, r.first_cost)
    r.iterations, r.nodes = p.stats.iterations, p.size
    return r


def improve_for(p: DimtRRT, scen: Scenario, checker: CollisionChecker,
                settings: RRTSettings, seed: int, improve: float, best: float) -> float:
    """Grow on for ``improve`` CPU seconds after the first solution; the best cost found.

    A tree that fills its node cap is followed by a fresh one (the next random stream of the
    seed) bounded by the best cost so far, so the whole time is spent searching."""
    sc = scen.shape
    stop, restart = time.process_time() + improve, 0
    while time.process_time() < stop:
        if p.size >= p.settings.max_nodes:
            restart += 1
            p = DimtRRT(checker, sc.v_max, sc.a_max, sc.goal, settings, seed=[seed, restart])
            p.reset(0.0, sc.start, np.zeros(sc.shape.n))
        plan = p.grow(10, bound=best)
        if plan is not None:
            best = min(best, plan.cost())
    return best


def percentile(t: np.ndarray, q: float) -> float:
    return float(np.percentile(t, q, method="higher")) if len(t) else math.inf


def summary(runs: list[Run], lb: float, best: float | None, budget: float,
            cap: float) -> dict:
    t = np.array([r.first_s for r in runs])
    costs = np.array([r.first_cost for r in runs if math.isfinite(r.first_cost)])
    return {"within_budget": float((t <= budget).mean()), "within_cap": float((t <= cap).mean()),
            "median": percentile(t, 50), "p95": percentile(t, 95),
            "cost_lb": float(np.median(costs)) / lb if len(costs) else math.inf,
            "cost_best": float(np.median(costs)) / best if len(costs) and best else math.inf,
            "best": float(min((r.best_cost for r in runs), default=math.inf))}


def fmt_s(x: float) -> str:
    return f"{x:6.2f}" if math.isfinite(x) else "   inf"


def load_best() -> dict[str, float]:
    return json.loads(BEST_KNOWN.read_text()) if BEST_KNOWN.exists() else {}


def suite(args: argparse.Namespace) -> None:
    maps = sorted(Path(args.suite).glob("*.toml"))
    if args.maps:
        maps = [m for m in maps if m.stem in args.maps.split(",")]
    planners = ["ours"] + [p for p in (args.ompl.split(",") if args.ompl else []) if p]
    if len(planners) > 1:
        from bench.ompl_setup import run_ompl
    best_known = load_best()
    improve = args.best_known or 0.0
    cap = args.best_known or args.cap
    rows = []
    for path in maps:
        scen = load(path)
        checker = checker_of(scen)
        lb = lower_bound(scen)
        res = {}
        for name in planners:
            runs = []
            for seed in range(args.seeds):
                t0 = time.process_time()
                if name == "ours":
                    r = run_ours(scen, checker, seed, cap, improve)
                else:
                    r = run_ompl(name, scen, checker, seed, cap if improve == 0 else improve)
                runs.append(r)
                print(f"{scen.name:12s} {name:5s} seed {seed:2d}: first {fmt_s(r.first_s)} s "
                      f"cost {r.first_cost:8.1f} best {r.best_cost:8.1f} "
                      f"({time.process_time() - t0:.1f} s CPU)", file=sys.stderr, flush=True)
            res[name] = summary(runs, lb, best_known.get(scen.name), args.budget, args.cap)
        rows.append((scen.name, lb, res))
        if improve:
            found = min(v["best"] for v in res.values())
            old = best_known.get(scen.name, math.inf)
            best_known[scen.name] = round(min(found, old), 3)
            write_atomic(BEST_KNOWN, json.dumps(best_known, indent=1, sort_keys=True) + "\n")
    print(f"\nsuite {args.suite}: {args.seeds} seeds, CPU time of one core; unsolved = inf")
    print(f"{'map':12s} {'LB s':>6s} {'≤1s':>5s} {'≤' + str(int(args.cap)) + 's':>5s} "
          f"{'median':>6s} {'p95':>6s} {'c/LB':>5s} {'c/best':>6s}" +
          "".join(f"  {n}:{'≤cap':>5s} {'med×':>6s}" for n in planners[1:]))
    for name, lb, res in rows:
        o = res["ours"]
        line = (f"{name:12s} {lb:6.1f} {o['within_budget'] * 100:4.0f}% "
                f"{o['within_cap'] * 100:4.0f}% {fmt_s(o['median'])} {fmt_s(o['p95'])} "
                f"{o['cost_lb']:5.2f} {o['cost_best']:6.2f}")
        for n in planners[1:]:
            x = res[n]
            ratio = x["median"] / o["median"] if math.isfinite(o["median"]) else math.nan
            line += f"  {n}:{x['within_cap'] * 100:4.0f}% {ratio:6.1f}"
        print(line)
    if len(planners) > 1:
        print("med×: the planner's median first-solution time / ours (inf: it solved fewer "
              "than half the seeds)")


def single(args: argparse.Namespace) -> None:
    scen = load(args.config)
    checker = checker_of(scen)
    lb = lower_bound(scen)
    runs = []
    for seed in range(args.seeds):
        r = run_ours(scen, checker, seed, args.cap)
        runs.append(r)
        shown = f"{r.first_s:.3f} s" if math.isfinite(r.first_s) else "none"
        print(f"seed {seed:3d}: {shown:>9}  {r.iterations:6d} iterations  {r.nodes:6d} nodes",
              flush=True)
    t = np.array([r.first_s for r in runs])
    solved = np.isfinite(t)
    print()
    print(f"scenario {scen.name}: {args.seeds} seeds, lower bound {lb:.2f} s")
    print(f"iterations/s  median {np.median([r.iterations / r.cpu for r in runs]):8.0f}")
    print(f"nodes/s       median {np.median([r.nodes / r.cpu for r in runs]):8.0f}")
    print(f"first solution: solved {solved.mean() * 100:.0f}% within {args.cap:.0f} s, "
          f"{(t <= args.budget).mean() * 100:.0f}% within {args.budget:.1f} s")
    for q in (10, 50, 90, 95):
        tq = percentile(t, q)
        iq = np.percentile([r.iterations for r in runs], q, method="higher")
        print(f"  p{q:<3d} {tq:8.3f} s   ({iq:7.0f} iterations)")
    ratios = np.array([r.first_cost / lb for r in runs if math.isfinite(r.first_cost)])
    if len(ratios):
        print(f"plan_cost / lower_bound: min {ratios.min():.2f}  median {np.median(ratios):.2f}"
              f"  max {ratios.max():.2f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/paper.toml")
    ap.add_argument("--suite", nargs="?", const=str(MAPS), default=None,
                    help="run every map of this directory (default bench/maps)")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per map (40; suite 20)")
    ap.add_argument("--budget", type=float, default=1.0, help="seconds per seed for 'solved'")
    ap.add_argument("--cap", type=float, default=10.0, help="give up after this many seconds")
    ap.add_argument("--ompl", default="", help="suite: OMPL planners beside ours (rrt,sst)")
    ap.add_argument("--best-known", type=float, default=None, metavar="S",
                    help="suite: grow every planner S s per seed, record the best cost per map")
    ap.add_argument("--maps", default="", help="suite: only these maps (comma-separated names)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a tree setting (core/planner/rrt_settings.py), repeatable")
    args = ap.parse_args()
    for kv in args.set:
        name, _, value = kv.partition("=")
        kind = type(getattr(RRTSettings(step=1.0), name))
        SETTINGS[name] = value.lower() in ("1", "true") if kind is bool else kind(value)
    if args.seeds is None:
        args.seeds = 20 if args.suite else 40
    if args.suite:
        suite(args)
    else:
        single(args)


if __name__ == "__main__":
    main()
