"""A case's row, and the results file: one CSV row per case, appended as each case finishes.

The row is the case (its id, map, seed, schedule, faults, engine, replay command) and its
summary's figures (:func:`row_of`), or its error (:func:`error_row`: a crash, a time-out).
The file is append-only: each row is one ``write`` of a whole line, flushed, so a batch killed
at any moment leaves every finished row and at most one torn last line, which
:func:`read_rows` drops and :func:`repair` cuts before the next row is appended. A re-run
skips every case whose id has a row (:func:`done_ids`).
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any

from ringfence.batch.cases import Case

#: The columns, in order, and how to read each back (str, int, float, bool).
COLUMNS: dict[str, type] = {
    "case": str, "map": str, "config": str, "seed": int, "schedule": str, "engine": str,
    "faults": str, "status": str, "error": str,
    "reached_goal": bool, "collision_free": bool, "mission_time": float, "plan_cost": float,
    "lower_bound": float, "cost_lb": float, "min_clearance": float, "collisions": int,
    "contacts": int, "robots_alive": int, "failures": int, "rewires": int,
    "rewire_latency_max": float, "estops": int, "improvements": int, "drops": int,
    "failsafes": int, "no_plan": bool, "wall_s": float, "replay": str,
}
STATUSES = ("ok", "error", "timeout")


def _num(x: Any) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


def row_of(case: Case, summary: dict[str, Any], wall: float) -> dict[str, Any]:
    """The row of a finished case from its ``summary.json`` (a sim's or a run's)."""
    events = summary.get("events", [])
    rewires = [e for e in events if e.get("kind") == "rewire"]
    lat = [float(e["latency"]) for e in rewires if e.get("latency") is not None]
    failures = sum(1 for e in events if e.get("kind") in (
        "robot_failed", "robot_killed", "robot_frozen"))
    cost, lb = _num(summary.get("plan_cost")), _num(summary.get("lower_bound"))
    contacts = summary.get("contacts") or {}
    injected = summary.get("injected_drops", 0) + sum(
        int(a.get("injected_drops", 0)) for a in (summary.get("agents") or {}).values()
        if isinstance(a, dict))
    reached, collisions = bool(summary.get("reached_goal")), int(summary.get("collisions", 0))
    return {
        **_case_part(case), "status": "ok", "error": "",
        "reached_goal": reached, "collision_free": collisions == 0,
        "mission_time": _num(summary.get("mission_time")), "plan_cost": cost,
        "lower_bound": lb, "cost_lb": cost / lb if cost is not None and lb else None,
        "min_clearance": _num(summary.get("min_clearance")), "collisions": collisions,
        "contacts": int(contacts.get("obstacle", 0)) + int(contacts.get("robot", 0)),
        "robots_alive": summary.get("robots_alive"), "failures": failures,
        "rewires": len(rewires), "rewire_latency_max": max(lat) if lat else None,
        "estops": int(summary.get("estops", 0)), "improvements": summary.get("improvements"),
        "drops": int(injected) + int(summary.get("drops_total", 0)),
        "failsafes": sum(int(v) for v in (summary.get("failsafes") or {}).values()),
        "no_plan": bool(summary.get("no_plan")), "wall_s": round(wall, 3),
    }


def error_row(case: Case, status: str, error: str, wall: float) -> dict[str, Any]:
    """The row of a case that crashed or hung (``status`` "error" or "timeout")."""
    assert status in STATUSES[1:]
    return {**_case_part(case), "status": status, "error": error, "reached_goal": False,
            "wall_s": round(wall, 3)}


def _case_part(case: Case) -> dict[str, Any]:
    return {"case": case.id, "map": case.map, "config": case.config, "seed": case.seed,
            "schedule": case.schedule, "engine": case.engine, "faults": case.faults_text(),
            "replay": case.replay()}


def line_of(row: dict[str, Any]) -> str:
    """The CSV line of ``row`` (missing fields empty; newlines in text made spaces)."""
    buf = io.StringIO()
    vals = []
    for c in COLUMNS:
        v = row.get(c)
        vals.append("" if v is None else " ".join(str(v).split()) if isinstance(v, str) else v)
    csv.writer(buf, lineterminator="\n").writerow(vals)
    return buf.getvalue()


def header() -> str:
    return ",".join(COLUMNS) + "\n"


def parse_value(kind: type, text: str) -> Any:
    if text == "":
        return "" if kind is str else None
    if kind is bool:
        return text == "True"
    return kind(text)


def rows_of_text(text: str) -> list[dict[str, Any]]:
    """The rows of a results file's text: a torn last line (no newline) and any line that does
    not have every column are dropped."""
    if not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    lines = list(csv.reader(io.StringIO(text)))
    if not lines or lines[0] != list(COLUMNS):
        return []
    out = []
    for vals in lines[1:]:
        if len(vals) != len(COLUMNS):
            continue
        try:
            out.append({c: parse_value(k, v) for (c, k), v in zip(COLUMNS.items(), vals,
                                                                   strict=True)})
        except ValueError:
            continue
    return out


def read_rows(path: str | os.PathLike) -> list[dict[str, Any]]:
    p = Path(path)
    return rows_of_text(p.read_text()) if p.exists() else []


def done_ids(path: str | os.PathLike) -> set[str]:
    return {r["case"] for r in read_rows(path)}


def repair(path: str | os.PathLike) -> None:
    """Make the file end at a whole line with the header first (a new file: the header)."""
    p = Path(path)
    text = p.read_text() if p.exists() else ""
    if text and not text.startswith(header()):
        raise ValueError(f"{p}: not a batch results file (its header differs); move it away")
    keep = text[:text.rfind("\n") + 1] if text else header()
    if keep != text:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(keep)


class Appender:
    """The results file open for appending, a whole line per write, flushed and synced."""

    def __init__(self, path: str | os.PathLike) -> None:
        repair(path)
        self._f = Path(path).open("a")

    def add(self, row: dict[str, Any]) -> None:
        self._f.write(line_of(row))
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()
