"""``python -m agent`` (also ``ringfence agent``): run one robot as its own OS process.

    python -m agent --config C --id I --run-id R --connect tcp/127.0.0.1:P [--robots N]
                    [--seed S] [--clock lockstep|realtime] [--out DIR] [--zenoh-config F]

Opens one Zenoh peer session in this process (multicast scouting off unless ``--multicast``;
listens on ``tcp/127.0.0.1:0`` by default and connects to ``--connect``), runs the robot until
the world says stop, then writes ``DIR/agent-<id>.json`` (drops, declared keys, rewires,
stats). Exit code 0 after a normal stop.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
from pathlib import Path

import zenoh

from agent.net import RingNode, zenoh_config
from agent.robot import Robot, RobotConfig, write_json
from core.model.config import ConfigError, load
from core.model.mission import mission_draws, team_view, with_robots
from core.wire.messages import PLAN_MAX_BYTES
from runtime.session import MODES, quiet_gc
from viz.setup import add_arguments as add_viz_arguments
from viz.setup import agent_viz


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agent", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", required=True)
    p.add_argument("--id", type=int, required=True, dest="me")
    p.add_argument("--run-id", required=True)
    p.add_argument("--robots", type=int, default=None, help="team size (overrides the config)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--out", default=".", help="directory for agent-<id>.json")
    p.add_argument("--connect", action="append", default=[], help="Zenoh endpoint (repeat)")
    p.add_argument("--listen", action="append", default=None,
                   help="Zenoh endpoint to listen on (default tcp/127.0.0.1:0)")
    p.add_argument("--zenoh-config", default=None, help="JSON5 Zenoh config file")
    p.add_argument("--multicast", action="store_true", help="multicast scouting on")
    p.add_argument("--zenoh-mode", choices=MODES, default="peer",
                   help="router: link only to --connect (the launcher's ring topology)")
    p.add_argument("--lease-ms", type=int, default=1000,
                   help="Zenoh lease: a frozen robot is detected after about this long")
    p.add_argument("--nb-wait", type=float, default=0.5,
                   help="lockstep: longest wait for a neighbour's state of the tick (s)")
    p.add_argument("--switch-lead", type=float, default=None,
                   help="extra time (s) added to the measured lead of a plan switch")
    p.add_argument("--missing-grace", type=float, default=10.0,
                   help="drop a neighbour whose token never appeared after this long (s)")
    p.add_argument("--drop-rate", type=float, default=0.0,
                   help="drop this fraction of relay messages at the sender (loss injection)")
    p.add_argument("--die-on-win", action="store_true",
                   help="fault injection: SIGKILL myself when I am announced a round's winner")
    p.add_argument("--parent-pid", type=int, default=None, help="exit when it is gone")
    p.add_argument("--nice", type=int, default=0,
                   help="lower this process's CPU priority by N (ringfence run: --agent-nice)")
    add_viz_arguments(p)
    return p


AUTOGROUP = Path("/proc/self/autogroup")


def lower_priority(n: int, autogroup: Path = AUTOGROUP) -> None:
    """Add ``n`` to the niceness of every thread of this process (Linux sets it per thread;
    threads started later inherit it from the main one), and of its autogroup.

    With Linux's autogroup scheduling on (``kernel.sched_autogroup_enabled``), each session is
    a scheduling group and the CPU is shared between groups first: a thread's nice weighs only
    within its group. The launcher starts every process of a run in its own session, so
    without the group's nice (``/proc/self/autogroup``) 30 robots would take 30/31 of a busy
    machine from the world, whatever their threads' nice says.
    """
    if n <= 0:
        return
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + n)
    with contextlib.suppress(OSError, ValueError, IndexError):  # no autogroups here
        now = int(autogroup.read_text().split("nice")[1])  # "/autogroup-123 nice 0"
        autogroup.write_text(str(min(19, now + n)))


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    lower_priority(args.nice)
    try:
        full = with_robots(load(args.config), args.robots)
    except ConfigError as e:
        print(f"agent: bad scenario: {e}", file=sys.stderr)
        return 2
    scen = team_view(full)
    roster = list(range(scen.team.robots))
    if args.me not in roster:
        print(f"agent: --id {args.me} is not in a team of {len(roster)}", file=sys.stderr)
        return 2
    seed = scen.seed if args.seed is None else args.seed
    planner_seed = mission_draws(scen, seed).planner_seed
    if not 0.0 <= args.drop_rate < 1.0:
        print(f"agent: --drop-rate must be in [0, 1), got {args.drop_rate}", file=sys.stderr)
        return 2
    lead = args.switch_lead if args.switch_lead is not None else 0.0
    cfg = RobotConfig(clock=args.clock, nb_wait=args.nb_wait, switch_lead=lead,
                      parent_pid=args.parent_pid, die_on_win=args.die_on_win)
    conf = zenoh_config(listen=args.listen or ["tcp/127.0.0.1:0"], connect=args.connect,
                        multicast=args.multicast, lease_ms=args.lease_ms,
                        config_file=args.zenoh_config, mode=args.zenoh_mode)
    out = Path(args.out)
    quiet_gc()
    viz = agent_viz(scen, args.run_id, args.me, rrd=args.rrd, url=args.rerun_url)
    with zenoh.open(conf) as session:
        node = RingNode(session, run_id=args.run_id, roster=roster, me=args.me,
                        max_bytes=PLAN_MAX_BYTES, missing_grace_s=args.missing_grace,
                        drop_rate=args.drop_rate, drop_seed=seed * 1009 + args.me,
                        state_wakes=args.clock == "lockstep")
        robot = Robot(scen, node, seed=seed, planner_seed=planner_seed, cfg=cfg, viz=viz)
        robot.rounds.warm_up()  # (before my token: nobody waits for me yet)

        def on_term(*_: object) -> None:
            robot.terminate = True

        signal.signal(signal.SIGTERM, on_term)
        signal.signal(signal.SIGINT, on_term)
        with node:
            reason = robot.run()
        write_json(out / f"agent-{args.me}.json", robot.final_report or robot.report())
    viz.close()
    return 0 if reason not in ("orphaned", "world_silent") else 1


if __name__ == "__main__":
    sys.exit(main())
