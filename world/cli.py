"""``python -m world`` (also ``ringfence world``): the simulator and referee of one run.

    python -m world --config C --run-id R --listen tcp/127.0.0.1:P [--robots N] [--seed S]
                    [--clock lockstep|realtime] [--out DIR] [--kill ID@T] [--freeze ID@T]

Opens one Zenoh peer session listening on ``--listen``, waits for the robots, plays the
mission, then writes ``DIR/world-summary.json`` and ``DIR/metrics.csv``. On stdout it prints
one JSON object per line: ``{"listening": [...]}`` once the session is up, then
``{"progress": {...}}`` and ``{"event": {...}}`` as the mission goes, and
``{"summary": PATH}`` at the end. Exit code 0 when the goal is reached with zero collisions.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import Any

import zenoh

from core.model.config import ConfigError, load
from core.model.mission import with_robots
from runtime.session import MODES, quiet_gc, zenoh_config
from viz.setup import add_arguments as add_viz_arguments
from viz.setup import world_viz
from world.faults import FaultSpec, scenario_faults
from world.server import ServerOptions, World


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m world", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", required=True)
    p.add_argument("--run-id", required=True)
    p.add_argument("--robots", type=int, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--out", default=".")
    p.add_argument("--listen", action="append", default=[], required=True)
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--zenoh-config", default=None)
    p.add_argument("--multicast", action="store_true")
    p.add_argument("--zenoh-mode", choices=MODES, default="peer")
    p.add_argument("--lease-ms", type=int, default=1000)
    p.add_argument("--kill", action="append", default=[], metavar="ID@T")
    p.add_argument("--freeze", action="append", default=[], metavar="ID@T")
    p.add_argument("--no-config-faults", action="store_true",
                   help="ignore the scenario's [[faults]]")
    p.add_argument("--pids-file", default=None, help="launcher's {\"robots\": {id: pid}}")
    p.add_argument("--settle", type=float, default=0.0)
    p.add_argument("--time-limit", type=float, default=None)
    p.add_argument("--tick-deadline", type=float, default=1.0)
    p.add_argument("--startup-timeout", type=float, default=60.0)
    p.add_argument("--plan-timeout", type=float, default=600.0)
    p.add_argument("--parent-pid", type=int, default=None)
    add_viz_arguments(p)
    return p


def _emit(obj: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(obj, default=str) + "\n")
    sys.stdout.flush()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scen = with_robots(load(args.config), args.robots)
        faults = [] if args.no_config_faults else scenario_faults(scen)
        faults += [FaultSpec.parse(x, "kill") for x in args.kill]
        faults += [FaultSpec.parse(x, "freeze") for x in args.freeze]
    except (ConfigError, ValueError) as e:
        print(f"world: {e}", file=sys.stderr)
        return 2
    seed = scen.seed if args.seed is None else args.seed
    opts = ServerOptions(clock=args.clock, settle=args.settle, time_limit=args.time_limit,
                         tick_deadline=args.tick_deadline, startup_timeout=args.startup_timeout,
                         plan_timeout=args.plan_timeout,
                         pids_file=Path(args.pids_file) if args.pids_file else None,
                         parent_pid=args.parent_pid)
    conf = zenoh_config(listen=args.listen, connect=args.connect, multicast=args.multicast,
                        lease_ms=args.lease_ms, config_file=args.zenoh_config,
                        mode=args.zenoh_mode)
    out = Path(args.out)
    quiet_gc()
    viz = world_viz(scen, args.run_id, rrd=args.rrd, url=args.rerun_url)
    with zenoh.open(conf) as session:
        world = World(scen, session, run_id=args.run_id, seed=seed, faults=faults, opts=opts,
                      out=out, emit=_emit, viz=viz)

        def on_term(*_: object) -> None:
            world.terminate = True

        signal.signal(signal.SIGTERM, on_term)
        signal.signal(signal.SIGINT, on_term)
        _emit({"listening": args.listen})
        summary = world.run()
    viz.close()
    _emit({"summary": str(out / "world-summary.json")})
    return 0 if summary["reached_goal"] and summary["collisions"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
