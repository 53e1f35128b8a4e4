"""How well the fence watches its boundary (docs/watch.md): refresh times against the ideal and
the detection rate of intruders, in the in-process sim (the world's own truth, as in a run).

    PYTHONPATH=. python bench/bench_watch.py [--intruders 200] [--quick]

Missions: a *quiet ring* (the paper's shape and team held at its start, no obstacles, for three
turns of the ring) and the *paper's mission* (configs/paper.toml), each with N = 3, 5, 9 robots,
noise off and on (the config's noise), and N = 5 with a robot killed half way. Printed per
mission: the worst and the mean refresh time against the ideal ``P / (N v)`` (their ratios), the
worst in the window after each failure (three ideal refresh times), the widest unwatched arc.

Intruders: ``--intruders`` straight walkers (default 200) put into the missions with noise: each
starts at a random time of the mission, at a random bearing, twice the shape's largest radius
from the committed shape's centre then, walks toward that centre at the robots' mean tangential
speed ``ω ρ̄`` plus the shape's top speed (so it gains on a shape that moves away). They change
nothing the robots do, so one mission judges them all; the detection rate is printed with its
95% Wilson interval.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.model.config import Fault, Intruder, Scenario, load  # noqa: E402
from ringfence.sim import Simulation  # noqa: E402

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The 95% Wilson score interval of ``k`` successes in ``n``."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def quiet(scen: Scenario) -> Scenario:
    """The scenario's shape and team held at its start, no obstacles."""
    world = dataclasses.replace(scen.world, obstacles=())
    shape = dataclasses.replace(scen.shape, goal=scen.shape.start.copy())
    return dataclasses.replace(scen, name=f"{scen.name}-quiet", world=world, shape=shape)


def variant(scen: Scenario, n: int, noise: bool, faults: tuple[Fault, ...] = ()) -> Scenario:
    team = dataclasses.replace(scen.team, robots=n)
    nz = scen.noise if noise else dataclasses.replace(scen.noise, mean_error=0.0,
                                                      max_error=0.0)
    return dataclasses.replace(scen, team=team, noise=nz, faults=faults)


def run(scen: Scenario, settle: float) -> tuple[dict, Simulation]:
    sim = Simulation(scen)
    return sim.run(settle=settle), sim


def intruders_for(scen: Scenario, sim: Simulation, count: int, rng: np.random.Generator
                  ) -> tuple[Intruder, ...]:
    """``count`` straight walkers at random times of ``sim``'s mission and random bearings."""
    sc = scen.shape
    nc = sc.shape.n_c
    rho_hi, _ = sc.shape.radius_bounds(sc.q_min[:nc], sc.q_max[:nc])
    rho_bar = float(np.mean(sc.shape.g(np.linspace(0, 2 * np.pi, 64), sc.start[:nc])))
    speed = abs(scen.team.omega) * rho_bar + float(np.hypot(*sc.v_max[nc:nc + 2]))
    end = sim.t
    lo, hi = scen.world.bounds[:2], scen.world.bounds[2:]
    out = []
    while len(out) < count:
        t = float(rng.uniform(0.0, max(end - 2 * rho_hi / speed, 1.0)))
        c = sim.plan.state(np.array(t))[0][nc:nc + 2]
        a = rng.uniform(0, 2 * np.pi)
        start = c + 2.0 * rho_hi * np.array([np.cos(a), np.sin(a)])
        if np.all(start >= lo) and np.all(start <= hi):
            out.append(Intruder(start=(float(start[0]), float(start[1])), speed=speed, at=t))
    return tuple(out)


def line(label: str, s: dict, wall: float) -> str:
    w = s["watch"]
    fail = ""
    for kind in ("estop", "failure"):
        after = [a for a in w.get(f"after_{kind}") or [] if a["refresh_worst_s"] is not None]
        fail += "" if not after else f"; after the {kind} at " + ", ".join(
            f"{a['t']:.1f} s: worst {a['refresh_worst_s']:.1f} s ({a['worst_over_ideal']:.2f}x "
            f"its ideal {a['ideal_s']:.1f} s)" for a in after)
    st = w.get("steady")
    steady = "" if not st or st["refresh_worst_s"] is None else (
        f" (after the first turn, {st['from_s']:.0f} s: worst {st['refresh_worst_s']:.2f} s = "
        f"{st['worst_over_ideal']:.2f}x)")
    return (f"{label}: worst refresh {w['refresh_worst_s']:.2f} s = "
            f"{w['worst_over_ideal']:.2f}x ideal {w['ideal_s']:.2f} s{steady}, mean "
            f"{w['refresh_mean_s']:.2f} s = {w['mean_over_ideal']:.2f}x; widest unwatched "
            f"{w['unwatched_arc_max_m']:.1f} m of {w['perimeter_m'][1]:.1f} m{fail} "
            f"(goal {s['reached_goal']}, {wall:.1f} s wall)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=str(PAPER))
    ap.add_argument("--intruders", type=int, default=200)
    ap.add_argument("--teams", type=int, nargs="*", default=[3, 5, 9])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="N = 5 only, noise on only")
    a = ap.parse_args()
    base = load(a.config)
    teams = [5] if a.quick else a.teams
    noises = [True] if a.quick else [False, True]
    turns = 3 * 2 * math.pi / abs(base.team.omega)
    print(f"# {base.name}: watch radius {base.watch_radius:.2f} m at N = {base.team.robots} "
          f"(the rule: 0.25 of the spacing round the least radius; it scales with 1/N)")
    rng = np.random.default_rng(a.seed)
    for kind, scen0, settle in (("quiet ring", quiet(base), turns), ("mission", base, 10.0)):
        for n in teams:
            for noise in noises:
                t0 = time.perf_counter()
                scen = variant(scen0, n, noise)
                s, sim = run(scen, settle)
                print(line(f"{kind} N={n} noise {'on' if noise else 'off'} "
                           f"(r = {scen.watch_radius:.2f} m)", s, time.perf_counter() - t0),
                      flush=True)
                if noise and n == 5 and a.intruders:
                    walkers = intruders_for(scen, sim, a.intruders, rng)
                    t0 = time.perf_counter()
                    si, _ = run(dataclasses.replace(scen, intruders=walkers), settle)
                    i = si["intruders"]
                    lo, hi = wilson(i["detected"], i["declared"])
                    ttd = i["time_to_detection_s"]
                    decided = i["detected"] + i["breached"]
                    dlo, dhi = wilson(i["detected"], decided)
                    print(f"  {i['declared']} straight intruders: detected {i['detected']} "
                          f"({i['detected'] / i['declared']:.1%}, 95% CI {lo:.1%}-{hi:.1%}), "
                          f"breached {i['breached']}, undecided {i['undecided']} (missed the "
                          f"moving shape or still out); of the decided, detected "
                          f"{i['detected'] / max(decided, 1):.1%} ({dlo:.1%}-{dhi:.1%}); time to "
                          f"detection median {np.median(ttd) if ttd else float('nan'):.1f} s "
                          f"({time.perf_counter() - t0:.1f} s wall)", flush=True)
        t_kill = (turns / 2) if kind == "quiet ring" else 30.0
        t0 = time.perf_counter()
        scen = variant(scen0, 5, True, (Fault(t_kill, 2),))
        s, _ = run(scen, settle)
        print(line(f"{kind} N=5 noise on, robot 2 killed at {t_kill:.0f} s", s,
                   time.perf_counter() - t0), flush=True)


if __name__ == "__main__":
    main()
