"""``report.md``: the headline numbers of a run as a markdown table, and the figures.

Numbers are printed with fixed formats (``fmt``) so tests and readers can find them: times and
costs in s with 2 decimals, clearances in m with 2 decimals, latencies in ms with 1 decimal.
"""

from __future__ import annotations

import math
from typing import Any

from core.wire.events import EventKind
from ringfence.report.data import RunData
from ringfence.report.recovery import recoveries


def fmt(x: Any, digits: int = 2, unit: str = "") -> str:
    """A number with ``digits`` decimals (and a unit), ``—`` when absent or not finite."""
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return "—"
    return f"{x:.{digits}f}{' ' + unit if unit else ''}"


def _ms(x: Any) -> str:
    return fmt(x * 1e3, 1, "ms") if isinstance(x, (int, float)) else "—"


def failure_lines(s: dict[str, Any]) -> list[str]:
    """One line per failed robot: kind, time, and per rewiring neighbour its latencies."""
    out = []
    for f in s.get("failures") or []:
        by = f.get("rewired_by") or {}
        parts = [f"robot {nb}: detect {_ms(v.get('detect'))}, rewired {_ms(v.get('rewired'))}"
                 f" (rewire itself {_ms(v.get('latency'))})" for nb, v in sorted(by.items())]
        out.append(f"- robot {f.get('robot')} {f.get('kind')} at t = {fmt(f.get('t'))} s; "
                   + ("; ".join(parts) if parts else "no neighbour rewired"))
    if not out:  # the in-process simulation lists failures only as events
        out = [f"- robot {e.get('robot')} failed at t = {fmt(e.get('t'))} s"
               for e in s.get("events", []) if e.get("kind") == EventKind.ROBOT_FAILED]
    return out


def token_line(s: dict) -> str:
    """Regenerations and the one-token-per-epoch check of a distributed run."""
    tok = s.get("token")
    if not isinstance(tok, dict):
        return "—"
    return (f"{tok.get('passes', 0)} passes, {tok.get('regenerations', 0)} regenerations, "
            f"{tok.get('conflicts', 0)} epochs with two tokens")


def divergence_line(s: dict) -> str:
    """How long live robots followed different plans (the referee's measure)."""
    d = s.get("divergence")
    if not isinstance(d, dict):
        return "—"
    return (f"{fmt(d.get('time_s'), unit='s')} in all, {fmt(d.get('effective_s'), unit='s')} "
            f"after a switch (longest {fmt(d.get('longest_s'), unit='s')})")


def contact_line(s: dict) -> str:
    """The referee's robot contacts (robot radius) and the team's unavoidable stops."""
    c = s.get("contacts")
    if not isinstance(c, dict):
        return "—"
    return (f"{c.get('obstacle', 0)} robot–obstacle, {c.get('robot', 0)} robot–robot "
            f"({c.get('ticks', 0)} ticks; robot radius {fmt(s.get('robot_radius'), unit='m')})")


def unavoidable_line(s: dict) -> str:
    n = s.get("collisions_unavoidable")
    if n is None:
        return "—"
    at = ", ".join(fmt(t) for t in s.get("collisions_unavoidable_at") or [])
    return f"{n}" + (f" (at t = {at} s)" if at else "")


def recovery_lines(run: RunData) -> list[str]:
    """Per failure: the rewiring and re-spread, measured as the spacing error's return to
    its noise floor (:mod:`ringfence.report.recovery`)."""
    return [f"- robot {r.robot} failed at t = {fmt(r.t_fail)} s: max |e_φ| (1 s mean) rose to "
            f"{fmt(r.peak, 3)} rad (floor {fmt(r.floor, 3)} rad before it), "
            + (f"back at the floor {fmt(r.seconds)} s later (t = {fmt(r.t_back)} s)"
               if r.t_back is not None else "not back at the floor by the end of the run")
            for r in recoveries(run.summary, run.metrics)]


def goal_line(s: dict) -> str:
    """The referee's goal: when the plan got there, and how the true robots ringed it."""
    g = s.get("goal")
    if not isinstance(g, dict):
        return "—"
    def v(key: str, unit: str) -> str:
        return fmt(g.get(key), unit=unit)

    return (f"plan at the goal {v('plan_at', 's')}; true ring {v('radial', 'm')} off (tolerance "
            f"{v('tolerance', 'm')}), largest gap {v('gap', 'rad')} (bound {v('max_gap', 'rad')})"
            f"; {s.get('plans_unfollowed', 0)} plan reports nobody followed")


def watch_line(s: dict) -> str:
    w = s.get("watch")
    if not w:
        return "—"
    return (f"worst refresh {fmt(w.get('refresh_worst_s'), unit='s')}, mean "
            f"{fmt(w.get('refresh_mean_s'), unit='s')} vs ideal {fmt(w.get('ideal_s'), unit='s')}"
            f"; widest unwatched arc {fmt(w.get('unwatched_arc_max_m'), unit='m')}")


def intruder_line(s: dict) -> str:
    i = s.get("intruders")
    if not i or not i.get("declared"):
        return "none declared"
    return (f"{i['detected']} detected, {i['breached']} breached, {i['undecided']} undecided "
            f"of {i['declared']}")


def rows(run: RunData) -> list[tuple[str, str]]:
    """``(quantity, value)`` rows of the table."""
    s = run.summary
    cost, lb = s.get("plan_cost"), s.get("lower_bound")
    ratio = (f" (x{cost / lb:.3f})" if isinstance(cost, (int, float))
             and isinstance(lb, (int, float)) and lb > 0 else "")
    alive = s.get("robots_alive")
    team = run.scen.team.robots
    drops = s.get("drops_total")
    world_drops = sum((s.get("world_drops") or {}).values())
    end = f" ({s['end_reason']})" if s.get("end_reason") else ""
    return [
        ("scenario", f"{run.scen.name} ({s.get('mode', '?')}, seed {s.get('seed', '?')})"),
        ("reached goal", ("yes" if s.get("reached_goal") else "no") + end),
        ("mission time", fmt(s.get("mission_time"), unit="s")),
        ("goal from the truth", goal_line(s)),
        ("plan cost vs lower bound", f"{fmt(cost, unit='s')} vs {fmt(lb, unit='s')}{ratio}"),
        ("min clearance", fmt(s.get("min_clearance"), unit="m")),
        ("collisions", f"{s.get('collisions', 0)} ({s.get('collision_ticks', 0)} ticks)"),
        ("contacts", contact_line(s)),
        ("unavoidable collisions (stops)", unavoidable_line(s)),
        ("robots alive", f"{alive if alive is not None else '—'} of {team}"),
        ("improvements", str(s.get("improvements", "—"))
         + (f" (won by robots {s['plan_authors']})" if s.get("plan_authors") else "")),
        ("emergency stops", str(s.get("estops", "—"))),
        ("committed plans", str(len(run.plans))),
        ("token", token_line(s)),
        ("plan divergence", divergence_line(s)),
        ("ring winding", f"{s.get('winding', '—')} at the end, "
                         f"{s.get('winding_ticks', '—')} ticks not 1"),
        ("failures", str(len(failure_lines(s)))),
        ("boundary watch", watch_line(s)),
        ("intruders", intruder_line(s)),
        ("dropped messages", "—" if drops is None and s.get("mode") == "sim"
         else f"{drops or 0} by robots, {world_drops} by the world"),
    ]


def render(run: RunData, figures: list[str]) -> str:
    """The whole ``report.md``."""
    lines = [f"# Run report: {run.scen.name}", "",
             f"Run directory `{run.run_dir}` (summary from `{run.summary_file}`).", "",
             "| quantity | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in rows(run)]
    fails = failure_lines(run.summary)
    lines += ["", "## Failures and rewire latencies", ""]
    lines += fails or ["none"]
    rec = recovery_lines(run)
    if rec:
        lines += ["", "## Re-spread after a failure", ""] + rec
    plans = run.summary.get("plans") or []
    if plans:
        lines += ["", "## Committed plans", "", "| id | cost | switch at | spread to all |",
                  "|---|---|---|---|"]
        lines += [f"| {p.get('id')} | {fmt(p.get('cost'), unit='s')} | "
                  f"{fmt(p.get('t_switch'), unit='s')} | {_ms(p.get('spread'))} |"
                  for p in plans]
    lines += ["", "## Figures", ""]
    lines += [f"![{f.removesuffix('.png')}]({f})" for f in figures]
    return "\n".join(lines) + "\n"
