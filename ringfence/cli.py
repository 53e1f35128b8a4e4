"""``ringfence`` command line: ``sim`` (in-process), ``run`` (distributed), ``agent``, ``world``."""

from __future__ import annotations

import argparse
import sys

from core.model.config import ConfigError, load
from core.model.jit import compile_notice
from runtime.session import TOPOLOGIES


def _sim(args: argparse.Namespace) -> int:
    import numpy as np
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from ringfence.output import write_metrics, write_summary

    with compile_notice():
        from ringfence.sim import Simulation

    console = Console(stderr=True)
    scen = load(args.config)
    sim = Simulation(scen, seed=args.seed, noise=not args.no_noise,
                     team=args.planner == "team", iterations=args.iterations)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                  TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                  console=console, transient=False, disable=args.quiet) as prog:
        budget = scen.planner.first_plan_budget
        task = prog.add_task("planning", total=budget, info="first plan")
        ok = sim.plan_first(lambda k: prog.update(task, completed=k))
        if not ok:
            prog.update(task, info="no plan found")
        else:
            prog.update(task, completed=budget,
                        info=f"cost {sim.plan.cost():.1f} s after "
                             f"{sim.first_plan_iterations} iterations")
            mtask = prog.add_task("mission", total=sim.plan.tf, info="")
            nc = scen.shape.shape.n_c

            def tick(t, s):
                if int(round(t / scen.world.dt)) % 20:
                    return
                q = s.plan.state(t)[0]
                dist = float(np.hypot(*(q - scen.shape.goal)[nc:nc + 2]))
                prog.update(mtask, completed=min(t, s.plan.tf), total=s.plan.tf,
                            info=f"t={t:6.1f}s  to goal {dist:6.1f} m  cost {s.plan.tf:6.1f}s"
                                 f"  robots {len(s.alive)}  min clearance "
                                 f"{s.referee.min_clearance:5.2f} m")

            summary = sim.run(tick, settle=args.settle)
    if not ok:
        summary = sim.summary(False)
    if args.summary_json:
        write_summary(args.summary_json, summary)
    if args.metrics:
        write_metrics(args.metrics, sim.rows)
    if args.run_dir:
        from ringfence.simdir import write_sim_dir

        write_sim_dir(args.run_dir, sim, summary)
    status = "reached the goal" if summary["reached_goal"] else "did NOT reach the goal"
    console.print(f"[bold]{scen.name}[/]: {status} at t={summary['mission_time']:.1f} s, "
                  f"plan cost {summary['plan_cost'] or float('nan'):.1f} s "
                  f"(lower bound {summary['lower_bound']:.1f} s), min clearance "
                  f"{summary['min_clearance']:.2f} m, collisions {summary['collisions']}")
    return 0 if summary["reached_goal"] and summary["collisions"] == 0 else 1


def _report(args: argparse.Namespace) -> int:
    from ringfence.report import ReportError, make_report

    try:
        files = make_report(args.run_dir, args.out)
    except ReportError as e:
        print(f"ringfence report: {e}", file=sys.stderr)
        return 2
    for f in files:
        print(f)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ringfence", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("sim", help="in-process simulation of a scenario (the baseline)")
    s.add_argument("config")
    s.add_argument("--seed", type=int, default=None)
    s.add_argument("--summary-json")
    s.add_argument("--metrics", help="per robot per tick CSV")
    s.add_argument("--no-noise", action="store_true", help="perfect localization")
    s.add_argument("--settle", type=float, default=0.0, help="keep running after the goal (s)")
    s.add_argument("--quiet", action="store_true")
    s.add_argument("--planner", choices=("single", "team"), default="team",
                   help="team: the robots' own decision cores over an in-process ring, as a "
                        "lockstep run (the same plans); single: one tree plans for the team, "
                        "knowing every obstacle (a fast baseline)")
    s.add_argument("--iterations", type=int, default=None,
                   help="single: iterations per round (default planner.iterations_per_round)")
    s.add_argument("--run-dir", default=None,
                   help="also write summary.json, metrics.csv and plans.json here "
                        "(for `ringfence report`)")
    s.set_defaults(func=_sim)

    rp = sub.add_parser("report", help="figures (PNG) and a markdown table of a finished run")
    rp.add_argument("run_dir", metavar="RUN_DIR", help="a `ringfence run` or `sim --run-dir` dir")
    rp.add_argument("--out", default=None, help="output directory (default RUN_DIR)")
    rp.set_defaults(func=_report)

    r = sub.add_parser("run", help="the distributed system: a world process and one process "
                       "per robot over Zenoh")
    r.add_argument("config")
    r.add_argument("--robots", type=int, default=None, help="team size (overrides the config)")
    r.add_argument("--seed", type=int, default=None)
    r.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: a tick when every robot answered (repeatable, fast); "
                        "realtime: a tick every dt of wall time")
    r.add_argument("--headless", action="store_true", help="no live view, plain log lines")
    r.add_argument("--kill", action="append", default=[], metavar="ID@T",
                   help="SIGKILL robot ID at mission time T (repeatable); ID 'holder': the "
                        "token holder at T")
    r.add_argument("--freeze", action="append", default=[], metavar="ID@T",
                   help="SIGSTOP robot ID at mission time T (detected by the Zenoh lease)")
    r.add_argument("--kill-on-win", action="append", type=int, default=[], metavar="ID",
                   help="robot ID SIGKILLs itself when it is first announced a round's winner, "
                        "before it commits (repeatable)")
    r.add_argument("--summary-json")
    r.add_argument("--metrics", help="per robot per tick CSV")
    r.add_argument("--time-limit", type=float, default=None, help="mission time limit (s)")
    r.add_argument("--wall-limit", type=float, default=None,
                   help="wall-clock limit (s); default 120 + 3 x the mission time limit")
    r.add_argument("--settle", type=float, default=0.0, help="keep running after the goal (s)")
    r.add_argument("--zenoh-config", default=None, help="JSON5 Zenoh config for every process")
    r.add_argument("--connect", action="append", default=[], metavar="EP",
                   help="extra Zenoh endpoint every process connects to (repeatable)")
    r.add_argument("--listen", action="append", default=[], metavar="EP",
                   help="endpoint the world listens on (default tcp/127.0.0.1:<free port>)")
    r.add_argument("--multicast", action="store_true", help="multicast scouting on")
    r.add_argument("--agent-nice", type=int, default=None, metavar="N",
                   help="robots run N nice levels below the world (default: the least N with "
                        "1.25^N >= robots, so the team weighs no more than the world; 0: equal)")
    r.add_argument("--topology", choices=TOPOLOGIES, default=None,
                   help="ring: Zenoh routers, each robot linked to the world and its next "
                        "robots over Unix sockets (default); mesh: peers over TCP, gossip "
                        "links all (the default with --connect/--listen/--multicast/"
                        "--zenoh-config)")
    r.add_argument("--lease-ms", type=int, default=1000,
                   help="Zenoh lease of every process: a frozen one is noticed after ~this")
    r.add_argument("--tick-deadline", type=float, default=1.0,
                   help="lockstep: longest wait for a tick's answers (wall s)")
    r.add_argument("--nb-wait", type=float, default=0.5,
                   help="lockstep: longest wait of a robot for its neighbours' state (wall s)")
    r.add_argument("--drop-rate", type=float, default=0.0, metavar="P",
                   help="drop a fraction P of relay messages at the sender (tests the "
                        "anti-entropy path)")
    r.add_argument("--run-dir", default=None, help="default runs/<run-id>")
    r.add_argument("--run-id", default=None, help="default a fresh uuid")
    r.add_argument("--viewer", choices=("auto", "spawn", "connect", "web", "none"),
                   default="auto",
                   help="Rerun: auto = a native viewer if there is a display, else save the "
                        "recording; spawn = native viewer; connect = stream to --viewer-url; "
                        "web = serve the web viewer on 127.0.0.1; none = no Rerun (unless --rrd)")
    r.add_argument("--viewer-url", default=None, metavar="URL",
                   help="connect: the viewer's proxy (default rerun+http://127.0.0.1:9876/proxy)")
    r.add_argument("--rrd", default=None, metavar="PATH",
                   help="where to save the recording (default <run dir>/recording.rrd)")
    r.set_defaults(func=_run)

    sub.add_parser("agent", add_help=False, help="one robot process (python -m agent --help)")
    sub.add_parser("world", add_help=False, help="the world process (python -m world --help)")
    return p


def _run(args: argparse.Namespace) -> int:
    with compile_notice():
        from ringfence.launcher import Launcher, RunOptions
    from world.faults import FaultSpec

    try:
        kills = [FaultSpec.parse(x, "kill") for x in args.kill]
        freezes = [FaultSpec.parse(x, "freeze") for x in args.freeze]
    except ValueError as e:
        print(f"ringfence run: {e}", file=sys.stderr)
        return 2
    if not 0.0 <= args.drop_rate < 1.0:
        print(f"ringfence run: --drop-rate must be in [0, 1), got {args.drop_rate}",
              file=sys.stderr)
        return 2
    opts = RunOptions(
        config=args.config, robots=args.robots, seed=args.seed, clock=args.clock,
        headless=args.headless, kills=kills, freezes=freezes, summary_json=args.summary_json,
        metrics=args.metrics, time_limit=args.time_limit, settle=args.settle,
        zenoh_config=args.zenoh_config, connect=args.connect, listen=args.listen,
        multicast=args.multicast, topology=args.topology, lease_ms=args.lease_ms,
        tick_deadline=args.tick_deadline,
        nb_wait=args.nb_wait, drop_rate=args.drop_rate, kill_on_win=args.kill_on_win,
        run_dir=args.run_dir, run_id=args.run_id, wall_limit=args.wall_limit,
        viewer=args.viewer, viewer_url=args.viewer_url, rrd=args.rrd,
        **({} if args.agent_nice is None else {"agent_nice": args.agent_nice}))
    try:
        launcher = Launcher(opts)
    except ConfigError:
        raise
    except ValueError as e:  # options that do not go together (e.g. --topology)
        print(f"ringfence run: {e}", file=sys.stderr)
        return 2
    return launcher.run()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "agent":
        from agent.cli import main as agent_main

        return agent_main(argv[1:])
    if argv and argv[0] == "world":
        from world.cli import main as world_main

        return world_main(argv[1:])
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as e:
        print(f"ringfence: bad scenario: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ringfence: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
