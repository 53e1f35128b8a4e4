"""``ringfence`` command line: ``sim`` (in-process), ``run`` (distributed), ``batch``
(Monte-Carlo experiments), ``report``, ``agent``, ``world``."""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

from core.model.config import ConfigError, load
from core.model.jit import compile_notice
from runtime.flags import add_flags, from_args
from runtime.logs import setup_logging
from runtime.options import RunOptions, SimOptions, check_kills, parse_faults

log = logging.getLogger("ringfence")


def _sim(args: argparse.Namespace) -> int:
    try:
        o = from_args(SimOptions, args, positional=("config",))
        faults = parse_faults(o.kill, [])
        if o.drop_rate and o.planner != "team":
            raise ValueError("--drop-rate: the single tree has no network (--planner team)")
    except ValueError as e:
        logging.getLogger("ringfence sim").error("%s", e)
        return 2
    scen = load(o.config)  # (a bad scenario: main says it)
    try:
        check_kills(faults, scen.team.robots)
    except ValueError as e:
        logging.getLogger("ringfence sim").error("%s", e)
        return 2
    import numpy as np
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from core.wire.events import EventKind

    with compile_notice():
        from ringfence.sim import Simulation

    console = Console(stderr=True)
    sim = Simulation(scen, seed=o.seed, noise=not o.no_noise, team=o.planner == "team",
                     iterations=o.iterations, faults=faults, drop_rate=o.drop_rate)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                  TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                  console=console, transient=False, disable=o.quiet) as prog:
        budget = scen.planner.first_plan_budget
        task = prog.add_task("planning", total=budget, info="first plan")
        if not sim.plan_first(lambda k: prog.update(task, completed=k)):
            # (the holder committed a first plan that some robot refused: it is not everywhere,
            # the mission cannot start; the summary says so, its events why)
            prog.update(task, completed=budget, info="the first plan is not held by every "
                        "robot (refused: see the events): the mission did not start")
            return _sim_end(o, console, scen, sim, sim.summary(False), "never started")
        searching = sim.first_plan_iterations == 0  # holding x_0, the team searches on
        prog.update(task, completed=budget, info=(
            f"none in {budget} iterations: searching until t={scen.time_limit:.0f} s"
            if searching else f"cost {sim.plan.cost():.1f} s after "
                              f"{sim.first_plan_iterations} iterations"))
        mtask = prog.add_task("mission", total=max(sim.plan.tf, 1e-9), info="")
        nc = scen.shape.shape.n_c

        def tick(t, s):
            if int(round(t / scen.world.dt)) % 20:
                return
            if s.plan.tf <= 0.0:  # (the hold plan: no plan yet)
                latest = {e.get("robot_from"): e for e in s.events
                          if e["kind"] == EventKind.PLANNING}  # each tree's newest
                prog.update(mtask, info=f"t={t:6.1f}s  searching: iterations "
                            f"{sum(e['iterations'] for e in latest.values())}, nodes "
                            f"{sum(e['nodes'] for e in latest.values())} (every tree)")
                return
            q = s.plan.state(t)[0]
            dist = float(np.hypot(*(q - scen.shape.goal)[nc:nc + 2]))
            prog.update(mtask, completed=min(t, s.plan.tf), total=s.plan.tf,
                        info=f"t={t:6.1f}s  to goal {dist:6.1f} m  cost {s.plan.tf:6.1f}s"
                             f"  robots {len(s.alive)}  min clearance "
                             f"{s.referee.min_clearance:5.2f} m")

        summary = sim.run(tick, settle=o.settle)
    return _sim_end(o, console, scen, sim, summary)


def _sim_end(o: Any, console: Any, scen: Any, sim: Any, summary: dict[str, Any],
             why: str | None = None) -> int:
    """Write the sim's outputs, say how it ended; the exit code."""
    from ringfence.output import write_metrics, write_summary

    if o.summary_json:
        write_summary(o.summary_json, summary)
    if o.metrics:
        write_metrics(o.metrics, sim.rows)
    if o.run_dir:
        from ringfence.simdir import write_sim_dir

        write_sim_dir(o.run_dir, sim, summary)
    status = (why if why is not None else "reached the goal" if summary["reached_goal"] else
              "no plan within the time limit" if summary["no_plan"] else "did NOT reach the goal")
    console.print(f"[bold]{scen.name}[/]: {status} at t={summary['mission_time']:.1f} s, "
                  f"plan cost {summary['plan_cost'] or float('nan'):.1f} s "
                  f"(lower bound {summary['lower_bound']:.1f} s), min clearance "
                  f"{summary['min_clearance'] or float('nan'):.2f} m, collisions "
                  f"{summary['collisions']}")
    return 0 if summary["reached_goal"] and summary["collisions"] == 0 else 1


def _report(args: argparse.Namespace) -> int:
    from ringfence.report import ReportError, make_report

    try:
        files = make_report(args.run_dir, args.out)
    except ReportError as e:
        logging.getLogger("ringfence report").error("%s", e)
        return 2
    for f in files:
        print(f)
    return 0


def _batch(args: argparse.Namespace) -> int:
    from ringfence.batch.shell import main as batch_main

    if args.jobs is not None and args.jobs < 1:
        logging.getLogger("ringfence batch").error("--jobs: must be >= 1, got %d", args.jobs)
        return 2
    return batch_main(args.spec, jobs=args.jobs, out=args.out, scheduler=args.scheduler,
                      quiet=args.quiet)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ringfence", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("sim", help="in-process simulation of a scenario (the baseline)")
    add_flags(s, SimOptions, positional=("config",))
    s.set_defaults(func=_sim)

    rp = sub.add_parser("report", help="figures (PNG) and a markdown table of a finished run")
    rp.add_argument("run_dir", metavar="RUN_DIR", help="a `ringfence run` or `sim --run-dir` dir")
    rp.add_argument("--out", default=None, help="output directory (default RUN_DIR)")
    rp.set_defaults(func=_report)

    b = sub.add_parser("batch", help="Monte-Carlo experiments: the cases of a spec (configs x "
                       "seeds x fault schedules), locally or on a Dask cluster, and a report",
                       description="Run every case of SPEC (TOML: docs/batch.md), skipping "
                       "those with a row in OUT/results.csv already, and write OUT/report.md.")
    b.add_argument("spec", metavar="SPEC.toml", help="the batch spec")
    b.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="cases at once on this machine (default: its cores)")
    b.add_argument("--out", default=None, metavar="DIR",
                   help="results.csv, report.md and figures (default runs/batch-<spec name>)")
    b.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the cases on this Dask distributed scheduler (tcp://host:port; "
                        "the 'dask' extra) instead")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=_batch)

    r = sub.add_parser("run", help="the distributed system: a world process and one process "
                       "per robot over Zenoh")
    add_flags(r, RunOptions, positional=("config",))
    r.set_defaults(func=_run)

    sub.add_parser("agent", add_help=False, help="one robot process (python -m agent --help)")
    sub.add_parser("world", add_help=False, help="the world process (python -m world --help)")
    return p


def _run(args: argparse.Namespace) -> int:
    with compile_notice():
        from ringfence.launcher import Launcher

    try:
        launcher = Launcher(from_args(RunOptions, args, positional=("config",)))
    except ConfigError:
        raise
    except ValueError as e:  # a bad option, or options that do not go together
        logging.getLogger("ringfence run").error("%s", e)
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
    setup_logging()
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as e:
        log.error("bad scenario: %s", e)
        return 2
    except KeyboardInterrupt:
        log.error("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
