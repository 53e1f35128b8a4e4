"""Figures of the distributed runtime (real processes, real Zenoh on loopback). By hand:

    python bench/bench_run.py [--config configs/small.toml] [--only NAME ...] [--lease-ms MS]
                              [--topology ring|mesh] [--agent-nice N]
                              [--against REV [--pairs K]]

- ``lockstep``: real-time factor of a lockstep run, N = 5 (mission time / wall time of the
  ticking part), and the CPU it took per tick (world, robots);
- ``sigkill``: SIGKILL of a robot -> each neighbour rewired (from the signal), N = 8, 3 kills;
- ``sigstop``: SIGSTOP -> each neighbour rewired (lease 1 s), N = 8, 3 freezes;
- ``spread``: commit of a plan -> every robot holds it, N = 5 and N = 15 (lockstep);
- ``realtime30``: N = 30 robots in realtime: late answers, world overruns.
- ``tls``: the cost of identity: lockstep N = 5 plain (Unix sockets in the ring, TCP in the
  mesh), with the run's mutual TLS and access control, and with signed relays on top (the
  default run), alternated, 3 rounds per topology (``--pairs``): the real-time factors side by
  side.

Each prints one line per figure; machine load matters (say what else ran). With
``--against REV`` the benches run side by side with the code of git revision ``REV`` (a
worktree of it, removed at the end): ``K`` pairs of runs, each pair baseline then this code,
each run a process of the side's own copy of this script with the side's code first on
``PYTHONPATH`` (by default this code's ``configs/small.toml`` on both sides); then the
median of each figure on both sides and their ratio. The host is noisy: compare only runs
taken alternately, like these.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from collections import Counter
from pathlib import Path
from typing import Any

from core.model.config import load
from core.wire.events import EventKind
from ringfence.launcher import Launcher, RunOptions
from runtime.faults import FaultSpec

ROOT = Path(__file__).resolve().parents[1]


RUN_OPTIONS: dict[str, Any] = {}  # --lease-ms / --topology / --agent-nice, when given
Figures = dict[str, float]  # a bench's key figures, for the side-by-side comparison


def run(config: str, tmp: Path, **kw: Any) -> dict[str, Any]:
    d = tmp / uuid.uuid4().hex[:8]
    opts = RunOptions(config=config, headless=True, quiet=True, viewer="none", run_dir=str(d),
                      summary_json=str(d / "summary.json"), **RUN_OPTIONS, **kw)
    t0 = time.perf_counter()
    rc = Launcher(opts).run()
    s = json.loads((d / "summary.json").read_text())
    s["_rc"], s["_wall"] = rc, time.perf_counter() - t0
    return s


def stats(xs: list[float], unit: str = "ms", scale: float = 1e3) -> str:
    if not xs:
        return "no samples"
    xs = sorted(x * scale for x in xs)
    return (f"median {statistics.median(xs):.1f} {unit}, max {xs[-1]:.1f} {unit} "
            f"(n={len(xs)})")


def bench_lockstep(config: str, tmp: Path) -> Figures:
    s = run(config, tmp, robots=5)
    agents = [a for a in s["agents"].values() if a]
    cpu_robots = [a["cpu_s"] for a in agents]
    tick_robots = [a["mission_cpu_s"] for a in agents if a.get("mission_cpu_s") is not None]
    ms = 1e3 / s["ticks"]
    world_tick = s.get("world_mission_cpu_s")
    print(f"lockstep N=5: real-time factor {s['realtime_factor']:.1f}x "
          f"({s['mission_time']:.1f} s of mission in {s['mission_wall']:.2f} s; "
          f"{s['ticks']} ticks, {1e3 * s['mission_wall'] / s['ticks']:.2f} ms/tick); "
          f"CPU per tick: world {ms * s['world_cpu_s']:.2f} ms, robots "
          f"{ms * statistics.mean(cpu_robots):.2f} ms each (process totals, start-up "
          f"included); mission only: world "
          f"{'n/a' if world_tick is None else f'{ms * world_tick:.2f} ms'}, robots "
          f"{f'{ms * statistics.mean(tick_robots):.2f} ms' if tick_robots else 'n/a'} each "
          f"(zenoh threads included); goal {s['reached_goal']}")
    return {"real-time factor": s["realtime_factor"], "world CPU ms/tick": ms * s["world_cpu_s"]}


def _failure_figures(s: dict[str, Any]) -> tuple[list[float], list[float], list[float]]:
    detect, rewired, latency = [], [], []
    for f in s["failures"]:
        for item in f["rewired_by"].values():
            if "detect" in item:
                detect.append(item["detect"])
                rewired.append(item["rewired"])
            latency.append(item["latency"])
    return detect, rewired, latency


def bench_faults(config: str, tmp: Path, kind: str) -> Figures:
    faults = [FaultSpec(t, r, kind).arg() for t, r in ((5.0, 1), (10.0, 4), (15.0, 6))]
    kw = {"kill": faults} if kind == "kill" else {"freeze": faults}
    s = run(config, tmp, robots=8, settle=5.0, **kw)
    detect, rewired, latency = _failure_figures(s)
    name = "SIGKILL" if kind == "kill" else "SIGSTOP"
    print(f"{name} -> neighbour rewired (N=8, 3 faults): detection {stats(detect)}; "
          f"rewired {stats(rewired)}; rewire itself {stats(latency)}; goal "
          f"{s['reached_goal']}, collisions {s['collisions']}")
    return {"rewired ms (median)": 1e3 * statistics.median(rewired)} if rewired else {}


def bench_spread(config: str, tmp: Path) -> Figures:
    out: Figures = {}
    for n in (5, 15):
        s = run(config, tmp, robots=n)
        spread = [p["spread"] for p in s["plans"] if p["spread"] is not None]
        hops = max(p["max_hops"] for p in s["plans"])
        fewest = max((int(h) for a in s["agents"].values() if a
                      for h in a["relay_hops"]["fewest"]), default=0)
        resent = sum(a["traffic"].get("tx relay shorter", 0) for a in s["agents"].values() if a)
        print(f"plan commit -> held by all N={n} (lockstep): {stats(spread)}; max hops of a"
              f" plan's first copy {hops}, of any relay's fewest-hops copy {fewest}"
              f" (floor(N/2) = {n // 2}; {resent} short-way resends);"
              f" goal {s['reached_goal']}")
        if spread:
            out[f"spread N={n} ms (median)"] = 1e3 * statistics.median(spread)
    return out


def bench_realtime30(config: str, tmp: Path) -> Figures:
    s = run(config, tmp, robots=30, clock="realtime")
    late = sum(s["late_ticks"].values())
    total = s["ticks"] * 30
    behind = sum(1 for e in s["events"] if e["kind"] == EventKind.ROBOT_BEHIND)
    agents = [a for a in s["agents"].values() if a]
    tick_robots = [a["mission_cpu_s"] for a in agents if a.get("mission_cpu_s") is not None]
    loop_robots = [a["mission_loop_cpu_s"] for a in agents
                   if a.get("mission_loop_cpu_s") is not None]
    iters = [a["stats"]["iterations"] for a in agents]
    ms = 1e3 / s["ticks"]
    world_tick = s.get("world_mission_cpu_s")
    print(f"realtime N=30: {late} late answers of {total} ({100 * late / total:.2f}%), "
          f"{behind} robot_behind events, world overran {s['world_overruns']} of "
          f"{s['ticks']} ticks; real-time factor {s['realtime_factor']:.3f}; goal "
          f"{s['reached_goal']}; CPU per tick: world "
          f"{'n/a' if world_tick is None else f'{ms * world_tick:.2f} ms'}, robots "
          f"{f'{ms * statistics.mean(tick_robots):.2f} ms' if tick_robots else 'n/a'} each"
          f"{f' (loop thread {ms * statistics.mean(loop_robots):.2f} ms)' if loop_robots else ''};"
          f" RRT iterations per robot: median {statistics.median(iters) if iters else 0:.0f}")
    traffic: dict[str, int] = {}
    for a in agents:
        for k, v in a.get("traffic", {}).items():
            traffic[k] = traffic.get(k, 0) + v
    scen = load(config)
    per_round = max(1, round(scen.planner.round / scen.world.dt))
    at: Counter[int] = Counter()
    for k, n in s["late_by_tick"]:
        at[k % per_round] += n
    print(f"  late answers by tick of the round ({per_round} ticks; 0 = boundary): "
          + ", ".join(f"{ph}: {at[ph]}" for ph in sorted(at)))
    behind_at = [e for e in s["events"] if e["kind"] == EventKind.ROBOT_BEHIND]
    if behind_at:  # (when, and what the team did around then)
        marks = sorted({round(e["t"], 2) for e in behind_at})
        near = Counter(e["kind"] for e in s["events"] if e["kind"] not in (EventKind.ROBOT_BEHIND,
                       EventKind.ROBOT_CAUGHT_UP) and any(abs(e["t"] - m) <= 0.3 for m in marks))
        print(f"  robot_behind at t = {', '.join(f'{m:.2f}' for m in marks)} s; events within"
              f" 0.3 s: " + (", ".join(f"{k} {n}" for k, n in near.most_common(6)) or "none"))
    print("  messages per robot per tick: " + ", ".join(
        f"{k} {v / total:.2f}" for k, v in sorted(traffic.items()) if v / total >= 0.005))
    return {"late answers %": 100 * late / total, "robot_behind": behind,
            "world overruns": s["world_overruns"],
            "world CPU ms/tick": ms * world_tick if world_tick is not None else float("nan"),
            "robot CPU ms/tick": ms * statistics.mean(tick_robots) if tick_robots
            else float("nan")}


BENCHES = {
    "lockstep": bench_lockstep,
    "sigkill": lambda c, t: bench_faults(c, t, "kill"),
    "sigstop": lambda c, t: bench_faults(c, t, "freeze"),
    "spread": bench_spread,
    "realtime30": bench_realtime30,
    "tls": lambda c, t: bench_tls(c, t),
}


TLS_PAIRS = {"pairs": 3}  # per topology (--pairs)


#: the runs ``tls`` compares: no identity, identity at the transport, and signed relays on it
TLS_MODES = {"plain": {"plain": True}, "mTLS+ACL": {"unsigned": True}, "signed": {}}


def bench_tls(config: str, tmp: Path) -> Figures:
    figures: Figures = {}
    topologies = [RUN_OPTIONS["topology"]] if "topology" in RUN_OPTIONS else ["ring", "mesh"]
    base = {k: v for k, v in RUN_OPTIONS.items() if k != "topology"}
    for topology in topologies:
        rtf: dict[str, list[float]] = {m: [] for m in TLS_MODES}
        tick: dict[str, list[float]] = {m: [] for m in TLS_MODES}
        for _ in range(TLS_PAIRS["pairs"]):
            for mode, how in TLS_MODES.items():
                d = tmp / uuid.uuid4().hex[:8]
                opts = RunOptions(config=config, headless=True, quiet=True, viewer="none",
                                  run_dir=str(d), summary_json=str(d / "summary.json"),
                                  robots=5, topology=topology, **how, **base)
                Launcher(opts).run()
                s = json.loads((d / "summary.json").read_text())
                rtf[mode].append(s["realtime_factor"])
                tick[mode].append(1e3 * s["mission_wall"] / s["ticks"])
        med = {k: statistics.median(v) for k, v in rtf.items()}
        sides = " vs ".join(
            f"{m} {', '.join(f'{x:.1f}x' for x in rtf[m])} (median {med[m]:.1f}x, "
            f"{statistics.median(tick[m]):.2f} ms/tick)" for m in TLS_MODES)
        print(f"tls {topology} N=5 lockstep: real-time factor {sides}: ratio mTLS+ACL/plain "
              f"{med['mTLS+ACL'] / med['plain']:.2f}, signed/mTLS+ACL "
              f"{med['signed'] / med['mTLS+ACL']:.2f}")
        figures[f"{topology}_plain_rtf"], figures[f"{topology}_tls_rtf"] = (
            med["plain"], med["mTLS+ACL"])
        figures[f"{topology}_signed_rtf"] = med["signed"]
    return figures


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=None,
                    help="scenario (default: configs/small.toml of the code that runs)")
    ap.add_argument("--only", nargs="*", choices=sorted(BENCHES), default=None)
    ap.add_argument("--lease-ms", type=int, default=None,
                    help="Zenoh lease of every process (default: the launcher's)")
    ap.add_argument("--topology", choices=("ring", "mesh"), default=None,
                    help="Zenoh topology of every run (default: the launcher's, ring)")
    ap.add_argument("--agent-nice", type=int, default=None,
                    help="robots' nice below the world (default: the launcher's, from N)")
    ap.add_argument("--against", metavar="REV", default=None,
                    help="run side by side with the code of git revision REV")
    ap.add_argument("--pairs", type=int, default=3,
                    help="with --against: pairs of runs; tls: pairs per topology")
    ap.add_argument("--emit", default=None, help=argparse.SUPPRESS)  # (a side's figures)
    args = ap.parse_args()
    names = args.only or list(BENCHES)
    TLS_PAIRS["pairs"] = args.pairs
    if args.against is not None:
        side_by_side(args, names)
        return
    if args.lease_ms is not None:
        RUN_OPTIONS["lease_ms"] = args.lease_ms
    if args.topology is not None:
        RUN_OPTIONS["topology"] = args.topology
    if args.agent_nice is not None:
        RUN_OPTIONS["agent_nice"] = args.agent_nice
    config = args.config or str(ROOT / "configs" / "small.toml")
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at start")
    figures: dict[str, Figures] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            figures[name] = BENCHES[name](config, Path(tmp))
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    if args.emit:
        with open(args.emit, "a") as f:
            f.write(json.dumps(figures) + "\n")


def side_by_side(args: argparse.Namespace, names: list[str]) -> None:
    """``--against REV``: alternate runs of REV's code (a worktree) and this code."""
    if args.pairs < 1:
        raise SystemExit(f"--pairs must be >= 1, got {args.pairs}")
    passed: list[str] = ["--only", *names]
    if args.config is not None:
        passed += ["--config", str(Path(args.config).resolve())]
    for flag, value in (("--lease-ms", args.lease_ms), ("--topology", args.topology),
                        ("--agent-nice", args.agent_nice)):
        if value is not None:
            passed += [flag, str(value)]
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        made = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q",
                               str(base), args.against], capture_output=True, text=True)
        if made.returncode != 0:
            raise SystemExit(f"bench_run: no worktree of {args.against!r}: "
                             f"{made.stderr.strip()}")
        try:
            sides = {"base": base, "head": ROOT}
            emitted = {side: Path(tmp) / f"{side}.jsonl" for side in sides}
            for i in range(args.pairs):
                for side, root in sides.items():
                    print(f"--- pair {i + 1}/{args.pairs}, {side} "
                          f"({args.against if side == 'base' else 'this code'})", flush=True)
                    path = [str(root), *filter(None, [os.environ.get("PYTHONPATH")])]
                    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
                    # each side measures with its own copy of this script, so that a side
                    # whose packages moved (the redesign) still imports only its own code
                    script = root / "bench" / "bench_run.py"
                    subprocess.run([sys.executable, str(script), *passed,
                                    "--emit", str(emitted[side])],
                                   cwd=root, env=env, check=False)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                            str(base)], capture_output=True)
        runs = {side: [json.loads(line) for line in path.read_text().splitlines()]
                if path.exists() else [] for side, path in emitted.items()}
    print(f"--- medians over {args.pairs} alternating pairs: {args.against} vs this code")
    for name in names:
        keys = dict.fromkeys(k for r in runs["base"] + runs["head"] for k in r.get(name, {}))
        for key in keys:
            med = {side: _median([r[name][key] for r in rs if key in r.get(name, {})])
                   for side, rs in runs.items()}
            ratio = (f"{med['head'] / med['base']:.2f}"
                     if med["base"] not in (0.0, None) and med["head"] is not None else "n/a")
            print(f"{name}: {key}: {_fmt(med['base'])} vs {_fmt(med['head'])} "
                  f"(this / base = {ratio})")


def _median(xs: list[float]) -> float | None:
    xs = [x for x in xs if x == x]  # (no NaN)
    return statistics.median(xs) if xs else None


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.3g}"


if __name__ == "__main__":
    main()
