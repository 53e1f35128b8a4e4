"""A lockstep run against the in-process sim of the same scenario (docs/protocol.md,
"Clocks"): the sim of a scenario with faults, and the assertions that the two decided the same.

Spacing after failures (:func:`assert_uniform`): after ``--settle 10`` s past the goal, every
survivor's mean ``|e_φ|`` over the last 2 s is below 0.12 rad and its largest below 0.35 rad
(the gap is 2π/(N−k), over 1.5 rad); what remains is the localization noise."""

from __future__ import annotations

import copy
import dataclasses
import json
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from core.model.config import Fault, Scenario, load
from core.wire.events import EventKind
from ringfence.output import read_metrics, write_metrics
from ringfence.sim import Simulation
from tests.helpers.runs import CONFIG, Run
from world.summary import WORLD_FAILSAFES

PHI_MEAN_BOUND = 0.12
PHI_MAX_BOUND = 0.35

SCEN = load(CONFIG)


N = SCEN.team.robots


ROSTER = list(range(N))


def sim_of(tmp: Path, faults: tuple[Fault, ...] = (), settle: float = 0.0,
           scen: Scenario = SCEN) -> tuple[dict, Path]:
    """``ringfence sim`` of a scenario (the small one by default, in-process), with these
    faults. The sim is deterministic: one test session runs each distinct case once (several
    real runs of the small mission compare with the same sim), every caller gets a copy."""
    scen = dataclasses.replace(scen, faults=faults or scen.faults)
    key = (repr(scen), settle)
    if key not in _SIMS:
        sim = Simulation(scen)
        _SIMS[key] = (sim.run(settle=settle), list(sim.rows))
    summary, rows = _SIMS[key]
    path = tmp / f"sim-{uuid.uuid4().hex[:6]}.csv"
    write_metrics(path, rows)
    return copy.deepcopy(summary), path


_SIMS: dict[tuple[str, float], tuple[dict, list[tuple]]] = {}


# Events the robots decide (not the transport's or the world's own), with every field but the
# wall-clock ones: a lockstep run and the sim must have the same, at the same mission times.
DECIDED = {EventKind.PLAN_COMMITTED, EventKind.ESTOP, EventKind.COLLISION_UNAVOIDABLE,
           EventKind.OBSTACLE_SENSED, EventKind.OBSTACLE_LEARNT, EventKind.CANDIDATE_DROPPED,
           EventKind.ROUND,
           EventKind.TOKEN_PASSED, EventKind.TOKEN_TAKEN, EventKind.TOKEN_REGENERATED,
           EventKind.TOKEN_YIELDED}


WALL_FIELDS = {"wall", "iterations", "after_end"}


def decided(events: list[dict[str, Any]]) -> list[str]:
    return sorted(json.dumps({k: v for k, v in e.items() if k not in WALL_FIELDS},
                             sort_keys=True) for e in events if e["kind"] in DECIDED)


def assert_no_failsafe(summary: dict[str, Any], what: str) -> None:
    """No wall-clock failsafe fired (each wait ended by a message or a death): named, if any."""
    fired = {k: v for k, v in summary["failsafes"].items() if v}
    events = [e for e in summary.get("events") or [] if e.get("kind") in WORLD_FAILSAFES]
    assert not fired, f"{what}: failsafes fired: {fired} {events[:5]}"


def rounded(x: Any, digits: int = 9) -> Any:
    """``x`` with every float rounded (a nested summary part, compared whole)."""
    if isinstance(x, float):
        return round(x, digits)
    if isinstance(x, dict):
        return {k: rounded(v, digits) for k, v in x.items()}
    if isinstance(x, list):
        return [rounded(v, digits) for v in x]
    return x


def assert_same_as_sim(run: Run, sim: dict, sim_metrics: Path) -> None:
    s = run.summary
    assert_no_failsafe(sim, "the sim")
    assert_no_failsafe(s, "the run")
    for key in ("reached_goal", "collisions", "improvements", "estops", "robots_alive",
                "plan_authors", "intruders"):
        assert s[key] == sim[key], key
    assert rounded(s["watch"]) == rounded(sim["watch"])  # (judged from the truth)
    # the same committed plans: ids, authors, costs, switch times
    commits = sorted((e["plan"], e["author"], e["cost"], e["t_switch"], e["reason"])
                     for e in sim["events"] if e["kind"] == EventKind.PLAN_COMMITTED)
    assert [(p["id"], p["id"][2], p["cost"], p["t_switch"]) for p in s["plans"]] == [
        c[:4] for c in commits]
    assert decided(s["events"]) == decided(sim["events"])
    for key in ("mission_time", "plan_cost", "min_clearance"):
        assert s[key] == pytest.approx(sim[key], abs=1e-9), key
    assert s["robots"].keys() == sim["robots"].keys()
    for rid, errs in sim["robots"].items():
        for name, v in errs.items():
            assert s["robots"][rid][name] == pytest.approx(v, abs=1e-9), (rid, name)
    got, want = read_metrics(run.metrics), read_metrics(sim_metrics)
    assert got == want  # every robot, every tick (the CSV keeps 6 significant digits)


def assert_rewired(run: Run, failed: int, *, by: set[int], within: float,
                   also: set[int] = frozenset()) -> dict[str, Any]:
    """Robots ``by`` (and maybe ``also``) rewired around ``failed``, within ``within`` s."""
    rec = next(f for f in run.summary["failures"] if f["robot"] == failed)
    assert by <= set(map(int, rec["rewired_by"])) <= by | also, rec
    for item in rec["rewired_by"].values():
        assert item["cause"] == "delete"
        assert 0 <= item["latency"] < 0.5
        assert 0 < item["rewired"] < within, item
    return rec


def assert_uniform(run: Run, survivors: list[int]) -> None:
    """Survivors spread evenly (see the module docstring for the bound)."""
    rows = read_metrics(run.metrics)
    t_end = max(r["t"] for r in rows)
    last = [r for r in rows if r["t"] > t_end - 2.0]
    assert {r["robot"] for r in last} == set(survivors)
    for rid in survivors:
        e = np.abs([r["e_phi"] for r in last if r["robot"] == rid])
        assert e.mean() < PHI_MEAN_BOUND and e.max() < PHI_MAX_BOUND, (rid, e.mean(), e.max())


def ring_neighbours(alive: list[int], rid: int) -> tuple[int, int]:
    k = alive.index(rid)
    return alive[k - 1], alive[(k + 1) % len(alive)]

