"""``ringfence`` command line: ``sim`` (in-process), and the distributed commands."""

from __future__ import annotations

import argparse
import sys

from world.config import ConfigError, load


def _sim(args: argparse.Namespace) -> int:
    import numpy as np
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from ringfence.output import write_metrics, write_summary
    from ringfence.sim import Simulation

    console = Console(stderr=True)
    scen = load(args.config)
    sim = Simulation(scen, seed=args.seed, noise=not args.no_noise)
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
    status = "reached the goal" if summary["reached_goal"] else "did NOT reach the goal"
    console.print(f"[bold]{scen.name}[/]: {status} at t={summary['mission_time']:.1f} s, "
                  f"plan cost {summary['plan_cost'] or float('nan'):.1f} s "
                  f"(lower bound {summary['lower_bound']:.1f} s), min clearance "
                  f"{summary['min_clearance']:.2f} m, collisions {summary['collisions']}")
    return 0 if summary["reached_goal"] and summary["collisions"] == 0 else 1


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
    s.set_defaults(func=_sim)
    return p


def main(argv: list[str] | None = None) -> int:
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
