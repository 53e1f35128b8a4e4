"""``python -m agent`` (also ``ringfence agent``): run one robot as its own OS process.

    python -m agent --manifest RUN_DIR/manifest.json --id I      (as ringfence run starts it)
    python -m agent --config C --id I --run-id R --connect tcp/127.0.0.1:P [--robots N]
                    [--seed S] [--clock lockstep|realtime] [--out DIR] [--zenoh-config F]

Every setting is a flag (declared in :mod:`runtime.options`); with ``--manifest`` the settings
come from the run manifest and a flag given as well overrides its value.

Opens one Zenoh session in this process (multicast scouting off unless ``--multicast``;
listens on ``tcp/127.0.0.1:0`` by default and connects to ``--connect``), runs the robot until
the world says stop, then writes ``DIR/agent-<id>.json`` (drops, declared keys, rewires,
stats). Exit code 0 after a normal stop.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import sys
from pathlib import Path
from typing import Any

import zenoh

from agent.inbox import sender_rates
from agent.net import RingNode, zenoh_config
from agent.robot import Robot, RobotConfig
from core.model.config import ConfigError, load
from core.model.mission import mission_draws, team_view, with_robots
from core.team.robot import REPUBLISH_PERIOD
from core.wire.messages import PLAN_MAX_BYTES, Ctx, PlanLimits
from runtime.attestation import robot_attestations
from runtime.files import write_json
from runtime.flags import OptionError, add_flags
from runtime.logs import setup_logging
from runtime.manifest import settings_from
from runtime.options import AgentSettings
from runtime.session import quiet_gc, security
from runtime.signing import seal_for
from viz.setup import agent_viz

log = logging.getLogger("agent")

#: a directory: profile the robot's loop there (``agent-<id>.prof``, cProfile of the main
#: thread's CPU time, not its wall time: a busy host does not blur it); every robot's, or
#: only robot ``$RINGFENCE_PROFILE_ROBOT``'s
PROFILE_ENV = "RINGFENCE_PROFILE"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agent", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--manifest", metavar="PATH",
                   help="the run manifest (ringfence run writes it): my settings, by --id")
    add_flags(p, AgentSettings)
    return p


def robot_config(s: Any) -> RobotConfig:
    """The robot's view of its settings."""
    return RobotConfig(clock=s.clock, state_wait=s.state_wait, bundle_wait=s.bundle_wait,
                       bid_wait=s.bid_wait, winner_wait=s.winner_wait,
                       switch_lead=s.switch_lead, parent_pid=s.parent_pid,
                       die_on_win=s.die_on_win)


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
    setup_logging()
    args = build_parser().parse_args(argv)
    try:
        if args.manifest and not hasattr(args, "id"):
            raise OptionError("--id", "required with --manifest (which robot I am)")
        st = settings_from(AgentSettings, args, lambda m: m.agent(args.id))
    except ValueError as e:
        log.error("%s", e)
        return 2
    lower_priority(st.nice)
    try:
        full = with_robots(load(st.config), st.robots)
    except ConfigError as e:
        log.error("bad scenario: %s", e)
        return 2
    scen = team_view(full)
    roster = list(range(scen.team.robots))
    if st.id not in roster:
        log.error("--id %s is not in a team of %s", st.id, len(roster))
        return 2
    seed = scen.seed if st.seed is None else st.seed
    planner_seed = mission_draws(scen, seed).planner_seed
    cfg = robot_config(st)
    try:
        secured = security(st, len(roster))
        seal = seal_for(st)
        attest = robot_attestations(st, seal is not None)
    except ValueError as e:
        log.error("%s", e)
        return 2
    conf = zenoh_config(listen=st.listen or [f"{'tls' if secured else 'tcp'}/127.0.0.1:0"],
                        connect=st.connect,
                        multicast=st.multicast, lease_ms=st.lease_ms,
                        config_file=st.zenoh_config, mode=st.zenoh_mode, **secured)
    out = Path(st.out)
    quiet_gc()
    viz = agent_viz(scen, st.run_id, st.id, rrd=st.rrd, url=st.rerun_url)
    with zenoh.open(conf) as session:
        node = RingNode(session, run_id=st.run_id, roster=roster, me=st.id,
                        max_bytes=PLAN_MAX_BYTES, missing_grace_s=st.missing_grace,
                        drop_rate=st.drop_rate, drop_seed=seed * 1009 + st.id,
                        state_wakes=st.clock == "lockstep", seal=seal, attest=attest,
                        ctx=Ctx(roster, PlanLimits.of_scenario(scen)),
                        rates=sender_rates(robots=len(roster), dt=scen.world.dt,
                                           round_s=scen.planner.round,
                                           republish_s=REPUBLISH_PERIOD))
        robot = Robot(scen, node, seed=seed, planner_seed=planner_seed, cfg=cfg, viz=viz)
        robot.rounds.warm_up()  # (before my token: nobody waits for me yet)

        def on_term(*_: object) -> None:
            robot.terminate = True

        signal.signal(signal.SIGTERM, on_term)
        signal.signal(signal.SIGINT, on_term)
        with node, _profiled(st.id):
            reason = robot.run()
        write_json(out / f"agent-{st.id}.json", robot.final_report or robot.report(), indent=1,
                   allow_nan=True)
    viz.close()
    return 0 if reason not in ("orphaned", "world_silent") else 1


@contextlib.contextmanager
def _profiled(rid: int) -> Any:
    """Profile what runs inside (:data:`PROFILE_ENV`; else nothing)."""
    where = os.environ.get(PROFILE_ENV)
    only = os.environ.get("RINGFENCE_PROFILE_ROBOT")
    if not where or (only is not None and only != str(rid)):
        yield
        return
    import cProfile
    import time

    prof = cProfile.Profile(time.thread_time)
    prof.enable()
    try:
        yield
    finally:
        prof.disable()
        prof.dump_stats(str(Path(where) / f"agent-{rid}.prof"))


if __name__ == "__main__":
    sys.exit(main())
