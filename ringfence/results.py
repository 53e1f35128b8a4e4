"""What one ``ringfence run`` leaves: the world's summary merged with the robots' reports and
the launcher's own facts (processes, topology, viewer), written where the options ask, and the
last line on the terminal."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from world.journal import read_events
from world.ledger import undeclared_kinds

#: Keys of a robot's report too bulky for the merged summary (they stay in agent-<id>.json).
BULKY = ("declared_keys", "queried_keys", "tree")


def read_world_summary(run_dir: Path, fallback: dict[str, Any]) -> dict[str, Any]:
    """The world's ``world-summary.json``, or ``fallback`` plus the empty fields."""
    try:
        summary: dict[str, Any] = json.loads((run_dir / "world-summary.json").read_text())
    except (OSError, ValueError):  # (what is not known is null, and the summary says so)
        events = read_events(run_dir)
        summary = {**fallback, "mode": "run", "reached_goal": False,
                   "end_reason": "no_world_summary", "mission_time": None,
                   "min_clearance": None, "collisions": None, "collision_ticks": None,
                   "plan_cost": None, "robots": {}, "events": events or [],
                   "partial": True, "partial_reason": "no_world_summary" + (
                       ": the events are the world's journal's" if events else "")}
    summary.setdefault("partial", False)
    summary["undeclared_events"] = undeclared_kinds(summary.get("events") or [])
    return summary


def agent_reports(run_dir: Path, robots: list[int]) -> dict[str, Any]:
    """``drops`` (per robot), ``drops_total`` and ``agents`` (each robot's report, or None)."""
    reports: dict[str, Any] = {}
    drops: dict[str, Any] = {}
    for rid in robots:
        try:
            rep = json.loads((run_dir / f"agent-{rid}.json").read_text())
        except (OSError, ValueError):
            reports[str(rid)] = None
            continue
        drops[str(rid)] = rep.get("drops", {})
        reports[str(rid)] = {k: v for k, v in rep.items() if k not in BULKY}
    return {"drops": drops, "drops_total": sum(sum(d.values()) for d in drops.values()),
            "agents": reports}


def copy_metrics(run_dir: Path, to: str | None) -> None:
    """``--metrics``: a copy of the run's metrics.csv."""
    if to and (run_dir / "metrics.csv").exists():
        Path(to).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run_dir / "metrics.csv", to)


def result_line(s: dict[str, Any], run_id: str, run_dir: Path) -> str:
    """The run's last line on the terminal (rich markup)."""
    status = ("reached the goal" if s["reached_goal"] else "no plan within the time limit"
              if s.get("no_plan") else "did NOT reach the goal")
    mt, cost, mc = s.get("mission_time"), s.get("plan_cost"), s.get("min_clearance")
    return (f"[bold]{s['scenario']}[/] ({s.get('clock')}, run {run_id}): {status}"
            f" at t={mt if mt is None else round(mt, 2)} s ({s.get('end_reason')}), plan cost "
            f"{cost if cost is None else round(cost, 2)} s, min clearance "
            f"{mc if mc is None else round(mc, 2)} m, collisions {s['collisions']}, robots "
            f"alive {s.get('robots_alive')}, dropped messages {s.get('drops_total', 0)}; "
            f"run dir {run_dir}")
