"""Event kinds are declared once (:mod:`core.wire.events`): the world's ledger counts any kind
that is not, and every kind the team actually emits in a mission is declared."""

from __future__ import annotations

import json
from pathlib import Path

from core.model.config import load
from core.wire.events import FAILURE_KINDS, EventKind, declared
from ringfence.sim import Simulation
from world.ledger import Ledger, undeclared_kinds

ROOT = Path(__file__).resolve().parents[2]


def test_a_kind_equals_its_string_and_is_json_as_the_string() -> None:
    assert EventKind.PLAN_COMMITTED == "plan_committed"
    assert "robot_killed" in FAILURE_KINDS and {EventKind.ROUND: 1}.get("round") == 1
    assert json.loads(json.dumps({"kind": EventKind.ESTOP})) == {"kind": "estop"}
    assert declared("rewire") and not declared("rewired") and not declared(None)
    assert len({k.value for k in EventKind}) == len(EventKind)  # (@unique: no aliases)


def test_the_ledger_counts_undeclared_kinds_and_keeps_every_event() -> None:
    led = Ledger()
    for kind in ("plan_committed", "teleported", EventKind.GOAL_REACHED, "teleported", 7):
        led.events.append({"t": 0.0, "kind": kind})
    assert len(led.events) == 5
    assert dict(led.events.undeclared) == {"teleported": 2, "7": 1}
    assert undeclared_kinds(led.events) == {"teleported": 2, "7": 1}


def test_every_kind_a_team_mission_emits_is_declared() -> None:
    """The in-process team (the token protocol's events, commits, failures, the referee's):
    a kind added to the code without a declaration fails here."""
    scen = load(ROOT / "configs" / "small.toml")
    sim = Simulation(scen, seed=3, team=True)
    s = sim.run()
    kinds = {e["kind"] for e in s["events"]}
    assert {"plan_committed", "round", "goal_reached"} <= kinds  # (it did emit events)
    assert undeclared_kinds(s["events"]) == {}
