"""``plans.json``: the committed plans of a run, the scenario they were planned in, RRT trees.

Written by the world process (at the end of a distributed run) and by ``ringfence sim
--run-dir``; read by ``ringfence report``. It holds, per committed plan, its id, switch time,
cost, the exact plan (breakpoints ``t``, per-segment ``q``, ``v``, ``a`` as float lists, enough
to rebuild the :class:`~core.model.trajectory.Plan`) and ``q(t)`` sampled every ``SAMPLE_DT`` s for
readers that do not rebuild it. ``scenario`` carries the config file's text (and the team size
actually run), so the run directory alone is enough to redraw the map.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.model.config import Scenario
from core.model.trajectory import Plan
from runtime.files import write_json
from world.ledger import Ledger

PLANS_VERSION = 1
SAMPLE_DT = 0.5  # s between the samples of q(t) in "path"


@dataclass(frozen=True)
class PlanEntry:
    """One committed plan: ``id`` (``[epoch, seq, author]`` or a label), switch time, plan."""

    id: list[Any]
    t_switch: float
    plan: Plan
    reason: str | None = None


def plans_of(ledger: Ledger) -> list[PlanEntry]:
    """The world's committed plans, oldest first (not the doubted: nobody followed them)."""
    return [PlanEntry(pid.to_wire(), rec.t_switch, rec.plan) for pid, rec in
            sorted(ledger.plans.items()) if pid not in ledger.doubted]


def plan_json(e: PlanEntry) -> dict[str, Any]:
    """One entry as JSON-able data (exact plan numbers plus a sampled path)."""
    p = e.plan
    ts, qs = p.sample(SAMPLE_DT)
    return {"id": e.id, "t_switch": float(e.t_switch), "cost": p.cost(), "reason": e.reason,
            "t0": p.t0, "tf": p.tf,
            "plan": {"t": p.t.tolist(), "q": p.q.tolist(), "v": p.v.tolist(), "a": p.a.tolist()},
            "path": {"t": np.round(ts, 6).tolist(), "q": np.round(qs, 6).tolist()}}


def plan_from_json(d: dict[str, Any]) -> Plan:
    """Rebuild the :class:`Plan` of one ``plans.json`` entry (raises ValueError/KeyError)."""
    raw = d["plan"]
    return Plan(t=np.asarray(raw["t"], float), q=np.asarray(raw["q"], float),
                v=np.asarray(raw["v"], float), a=np.asarray(raw["a"], float))


def scenario_json(scen: Scenario) -> dict[str, Any]:
    """Name, config path and text (when readable) and team size of the scenario run."""
    try:
        toml = Path(scen.path).read_text()
    except OSError:
        toml = None
    return {"name": scen.name, "path": str(Path(scen.path).resolve()) if toml else scen.path,
            "robots": scen.team.robots, "toml": toml}


def write_plans(path: str | os.PathLike, scen: Scenario, plans: list[PlanEntry],
                trees: dict[str, np.ndarray] | None = None) -> None:
    """Write ``plans.json`` atomically; ``trees`` maps a label to ``(k, 2, 2)`` edge segments."""
    data = {"version": PLANS_VERSION, "scenario": scenario_json(scen),
            "plans": [plan_json(e) for e in plans],
            "trees": {k: np.round(np.asarray(v, float), 3).tolist()
                      for k, v in (trees or {}).items()}}
    write_json(path, data)
