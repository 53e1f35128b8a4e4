"""``python -m world`` (also ``ringfence world``): the simulator and referee of one run.

    python -m world --manifest RUN_DIR/manifest.json               (as ringfence run starts it)
    python -m world --config C --run-id R --listen tcp/127.0.0.1:P [--robots N] [--seed S]
                    [--clock lockstep|realtime] [--out DIR] [--kill ID@T] [--freeze ID@T]

Every setting is a flag (declared in :mod:`runtime.options`); with ``--manifest`` the settings
come from the run manifest and a flag given as well overrides its value.

Opens one Zenoh peer session listening on ``--listen``, waits for the robots, plays the
mission, then writes ``DIR/world-summary.json`` and ``DIR/metrics.csv``. On stdout it prints
one JSON object per line: ``{"listening": [...]}`` once the session is up, then
``{"progress": {...}}`` and ``{"event": {...}}`` as the mission goes, and
``{"summary": PATH}`` at the end. Exit code 0 when the goal is reached with zero collisions.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import signal
import sys
from pathlib import Path
from typing import Any

import zenoh

from core.model.config import ConfigError, load
from core.model.mission import with_robots
from runtime.attestation import world_attestations
from runtime.faults import scenario_faults
from runtime.flags import OptionError, add_flags
from runtime.logs import setup_logging
from runtime.manifest import settings_from
from runtime.options import WorldSettings, parse_faults
from runtime.session import quiet_gc, security, zenoh_config
from viz.setup import world_viz
from world.server import ServerOptions, World

log = logging.getLogger("world")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m world", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--manifest", metavar="PATH",
                   help="the run manifest (ringfence run writes it): the world's settings")
    add_flags(p, WorldSettings)
    return p


def server_options(s: Any) -> ServerOptions:
    """The world loop's view of its settings."""
    return ServerOptions(clock=s.clock, settle=s.settle, time_limit=s.time_limit,
                         tick_deadline=s.tick_deadline, startup_timeout=s.startup_timeout,
                         plan_timeout=s.plan_timeout,
                         pids_file=Path(s.pids_file) if s.pids_file else None,
                         parent_pid=s.parent_pid)


def _emit(obj: dict[str, Any]) -> None:
    """A line for the launcher on stdout; a launcher gone (EPIPE) costs the line, never the
    run: the world goes on and writes its files (stdout then goes nowhere)."""
    try:
        sys.stdout.write(json.dumps(obj, default=str) + "\n")
        sys.stdout.flush()
    except (BrokenPipeError, ValueError):
        with contextlib.suppress(OSError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            os.close(devnull)


def main(argv: list[str] | None = None) -> int:
    setup_logging()
    args = build_parser().parse_args(argv)
    try:
        st = settings_from(WorldSettings, args, lambda m: m.world)
        if not st.listen:
            raise OptionError("--listen", "required: the endpoint the robots reach me on")
        scen = with_robots(load(st.config), st.robots)
        faults = [] if st.no_config_faults else scenario_faults(scen)
        faults += parse_faults(st.kill, st.freeze)
        secured = security(st, scen.team.robots)
        attest = world_attestations(st)
    except (ConfigError, ValueError) as e:
        log.error("%s", e)
        return 2
    seed = scen.seed if st.seed is None else st.seed
    conf = zenoh_config(listen=st.listen, connect=st.connect, multicast=st.multicast,
                        lease_ms=st.lease_ms, config_file=st.zenoh_config, mode=st.zenoh_mode,
                        **secured)
    out = Path(st.out)
    quiet_gc()
    viz = world_viz(scen, st.run_id, rrd=st.rrd, url=st.rerun_url)
    with zenoh.open(conf) as session:
        world = World(scen, session, run_id=st.run_id, seed=seed, faults=faults,
                      opts=server_options(st), out=out, emit=_emit, viz=viz, attest=attest)

        def on_term(*_: object) -> None:
            world.terminate = True

        signal.signal(signal.SIGTERM, on_term)
        signal.signal(signal.SIGINT, on_term)
        _emit({"listening": st.listen})
        summary = world.run()
    viz.close()
    _emit({"summary": str(out / "world-summary.json")})
    return 0 if summary["reached_goal"] and summary["collisions"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
