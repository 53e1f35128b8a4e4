"""Load a run directory for ``ringfence report``, with a clear error for anything missing.

A run directory (``ringfence run --run-dir``, or ``ringfence sim --run-dir``) holds

- ``summary.json`` (the merged summary; a distributed run's ``world-summary.json`` is accepted
  too when the launcher did not get to write it, the lower bound is then recomputed),
- ``metrics.csv`` (per robot per tick: ``t, robot, e_rho, e_drho, e_phi, clearance, x, y``),
- ``plans.json`` (the committed plans and the scenario text, :mod:`world.runfiles`),
- optionally ``agent-<id>.json`` per robot, whose ``tree`` holds a sample of its RRT edges.
"""

from __future__ import annotations

import csv
import json
import logging
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.model.config import ConfigError, Scenario, parse
from core.model.mission import with_robots
from core.model.trajectory import Plan
from world.runfiles import PLANS_VERSION, plan_from_json

METRICS_COLUMNS = ("t", "robot", "e_rho", "e_drho", "e_phi", "clearance", "x", "y")
WATCH_COLUMNS = ("watch_age_max", "unwatched_arc", "watch_ideal")  # (a run before them: none)
SUMMARY_KEYS = ("reached_goal", "mission_time", "collisions", "min_clearance", "plan_cost",
                "events")
log = logging.getLogger("ringfence report")
HINT = ("`ringfence run CONFIG --run-dir DIR` or `ringfence sim CONFIG --run-dir DIR` "
        "writes a complete one")


class ReportError(Exception):
    """The run directory lacks something the report needs; the message names file and why."""


@dataclass
class CommittedPlan:
    """One entry of ``plans.json`` with its plan rebuilt."""

    id: list[Any]
    t_switch: float
    cost: float
    reason: str | None
    plan: Plan


@dataclass
class RunData:
    """Everything the figures and the table are drawn from."""

    run_dir: Path
    summary: dict[str, Any]
    metrics: dict[str, np.ndarray]  # column -> values, one entry per row
    scen: Scenario
    plans: list[CommittedPlan]
    trees: dict[str, np.ndarray] = field(default_factory=dict)  # label -> (k, 2, 2) edges
    summary_file: str = "summary.json"

    @property
    def robots(self) -> list[int]:
        """Robot ids present in the metrics, ascending."""
        return sorted({int(r) for r in self.metrics["robot"]})


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except OSError as e:
        raise ReportError(f"{path}: cannot read it ({e.strerror or e})") from None
    except ValueError as e:
        raise ReportError(f"{path}: not valid JSON ({e}); was the run cut off while "
                          "writing it?") from None


def load_summary(run_dir: Path) -> tuple[dict[str, Any], str]:
    """The summary and the name of the file it came from."""
    for name in ("summary.json", "world-summary.json"):
        path = run_dir / name
        if path.exists():
            data = _json(path)
            if not isinstance(data, dict):
                raise ReportError(f"{path}: expected a JSON object, got {type(data).__name__}")
            missing = [k for k in SUMMARY_KEYS if k not in data]
            if missing:
                raise ReportError(f"{path}: the summary lacks {', '.join(missing)}")
            if not isinstance(data["events"], list):
                raise ReportError(f"{path}: 'events' must be a list")
            return data, name
    raise ReportError(f"{run_dir / 'summary.json'}: missing (nor world-summary.json): "
                      f"not a finished run directory; {HINT}")


def load_metrics(path: Path) -> dict[str, np.ndarray]:
    """``metrics.csv`` as float columns (``robot`` as int)."""
    if not path.exists():
        raise ReportError(f"{path}: missing; the per-tick errors and robot paths come from it; "
                          f"{HINT}")
    try:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except OSError as e:
        raise ReportError(f"{path}: cannot read it ({e.strerror or e})") from None
    if not rows:
        raise ReportError(f"{path}: empty file (no header)")
    header = rows[0]
    missing = [c for c in METRICS_COLUMNS if c not in header]
    if missing:
        raise ReportError(f"{path}: lacks the column(s) {', '.join(missing)} (header "
                          f"{','.join(header)}); written by an older version? re-run it")
    names = [*METRICS_COLUMNS, *(c for c in WATCH_COLUMNS if c in header)]
    idx = [header.index(c) for c in names]
    try:
        arr = np.array([[float(r[i]) for i in idx] for r in rows[1:]], float).reshape(
            -1, len(idx))  # ("inf": an ideal refresh with nobody going round)
    except (ValueError, IndexError):
        bad = next(n for n, r in enumerate(rows[1:], 2) if not _row_ok(r, idx))
        raise ReportError(f"{path}: line {bad} is not a row of numbers") from None
    cols = {c: arr[:, k] for k, c in enumerate(names)}
    cols["robot"] = cols["robot"].astype(int)
    return cols


def _row_ok(row: list[str], idx: list[int]) -> bool:
    try:
        [float(row[i]) for i in idx]
    except (ValueError, IndexError):
        return False
    return True


def _scenario(path: Path, raw: Any) -> Scenario:
    if not isinstance(raw, dict):
        raise ReportError(f"{path}: lacks the 'scenario' object")
    text = raw.get("toml")
    src = str(raw.get("path", "<plans.json>"))
    if not isinstance(text, str):  # the config's text could not be read at run time
        try:
            text = Path(src).read_text()
        except OSError:
            raise ReportError(f"{path}: holds no scenario text and its config {src} cannot "
                              "be read") from None
    try:
        scen = parse(tomllib.loads(text), src)
        robots = raw.get("robots")
        return with_robots(scen, int(robots) if isinstance(robots, int) else None)
    except (tomllib.TOMLDecodeError, ConfigError) as e:
        raise ReportError(f"{path}: its scenario does not load: {e}") from None


def load_plans(path: Path) -> tuple[Scenario, list[CommittedPlan], dict[str, np.ndarray]]:
    """Scenario, committed plans and trees of ``plans.json``."""
    if not path.exists():
        raise ReportError(f"{path}: missing; the map and the committed trajectory come from "
                          f"it; {HINT}")
    data = _json(path)
    if not isinstance(data, dict) or data.get("version") != PLANS_VERSION:
        got = data.get("version") if isinstance(data, dict) else type(data).__name__
        raise ReportError(f"{path}: not a plans file of version {PLANS_VERSION} (got {got!r})")
    scen = _scenario(path, data.get("scenario"))
    plans = []
    for k, e in enumerate(data.get("plans") or []):
        try:
            plan = plan_from_json(e)
            plans.append(CommittedPlan(list(e.get("id") or [k]), float(e["t_switch"]),
                                       float(e["cost"]), e.get("reason"), plan))
        except (KeyError, TypeError, ValueError) as err:
            raise ReportError(f"{path}: plan #{k} is malformed ({err!r})") from None
    trees = {}
    for label, edges in (data.get("trees") or {}).items():
        t = _edges(edges)
        if t is not None:
            trees[str(label)] = t
    return scen, plans, trees


def _edges(raw: Any) -> np.ndarray | None:
    try:
        a = np.asarray(raw, float)
    except (TypeError, ValueError):
        return None
    if a.size == 0:
        return np.zeros((0, 2, 2))
    return a if a.ndim == 3 and a.shape[1:] == (2, 2) else None


def agent_trees(run_dir: Path) -> dict[str, np.ndarray]:
    """``robot <id>`` -> tree edges from the ``agent-<id>.json`` reports (skips bad ones)."""
    out: dict[str, np.ndarray] = {}
    for path in sorted(run_dir.glob("agent-*.json")):
        try:
            rep = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            log.warning("skipping %s (%s)", path, e)
            continue
        t = _edges(rep.get("tree")) if isinstance(rep, dict) else None
        if t is not None:
            out[f"robot {path.stem.removeprefix('agent-')}"] = t
    return out


def load_run(run_dir: str | Path) -> RunData:
    """Read and check every file the report needs; raises :class:`ReportError`."""
    d = Path(run_dir)
    if not d.is_dir():
        raise ReportError(f"{d}: no such run directory")
    summary, name = load_summary(d)
    metrics = load_metrics(d / "metrics.csv")
    scen, plans, trees = load_plans(d / "plans.json")
    trees.update(agent_trees(d))
    if summary.get("lower_bound") is None:
        from core.planner.planning import lower_bound

        summary = {**summary, "lower_bound": lower_bound(scen)}
    return RunData(d, summary, metrics, scen, plans, trees, name)
