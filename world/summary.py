"""The world's summary of a distributed run: the summary of ``ringfence sim`` plus what only a
distributed run has (the token, plan spread and agreement, late answers, failures, drops)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.model.config import Scenario
from core.model.referee import Referee
from core.model.trajectory import Plan
from core.wire.events import EventKind
from world.answers import Divergence
from world.gate import TickGate
from world.intake import Intake
from world.ledger import token_summary
from world.verdict import Verdict


@dataclass(frozen=True)
class RunFacts:
    """What the world process itself measured of the run."""

    run_id: str
    seed: int
    clock: str
    holder: int
    t: float
    ticks: int
    reached_at: float | None
    mission_wall: float | None
    cpu_s: float
    mission_cpu_s: float | None


def finite(x: float) -> float | None:
    """``x`` as a float, or None when it is not finite (JSON has no infinity)."""
    return float(x) if math.isfinite(x) else None


def progress(phase: str, scen: Scenario, plan: Plan | None, t: float, referee: Referee, *,
             alive: int, wall: float) -> dict[str, Any]:
    """A progress line: the shape's distance to the goal, the plan's cost, who is alive."""
    dist = cost = None
    if plan is not None:
        nc = scen.shape.shape.n_c
        q = plan.state(np.array(t))[0]
        dist = float(np.hypot(*(q - scen.shape.goal)[nc:nc + 2]))
        cost = plan.cost()
    return {"phase": phase, "t": t, "dist": dist, "cost": cost, "alive": alive,
            "robots": scen.team.robots, "min_clearance": finite(referee.min_clearance),
            "wall": wall}


def world_summary(scen: Scenario, reason: str, facts: RunFacts, referee: Referee,
                  intake: Intake, gate: TickGate, divergence: Divergence,
                  verdict: Verdict) -> dict[str, Any]:
    """The summary written to ``world-summary.json``."""
    ledger = intake.ledger
    evs = ledger.events
    commits = [e for e in evs if e["kind"] == EventKind.PLAN_COMMITTED]
    first = next((e for e in commits if e.get("reason") == "first"), {})
    rec = intake.committed()
    plan = None if rec is None or not first else rec.plan  # (no plan: the team held x_0)
    wall = facts.mission_wall
    return {
        "scenario": scen.name,
        "mode": "run",
        "clock": facts.clock,
        "run_id": facts.run_id,
        "seed": facts.seed,
        "reached_goal": facts.reached_at is not None,
        "end_reason": reason,
        "mission_time": facts.reached_at if facts.reached_at is not None else facts.t,
        "min_clearance": finite(referee.min_clearance),
        "collisions": int(referee.collisions),
        "collision_ticks": int(referee.collision_ticks),
        "winding": referee.last.winding if referee.last else None,
        "winding_ticks": int(referee.winding_ticks),
        "no_plan": not first,  # no plan to the goal within the time limit
        "plan_cost": None if plan is None else plan.cost(),
        "first_plan_wall": first.get("wall"),
        "first_plan_iterations": first.get("iterations"),
        "improvements": sum(1 for e in commits if e.get("reason") == "improve"),
        "estops": sum(1 for e in commits if e.get("reason") == "estop"),
        "plan_authors": sorted({e["robot_from"] for e in commits
                                if e.get("reason") == "improve" and "robot_from" in e}),
        "rounds": sum(1 for e in evs if e["kind"] == EventKind.ROUND),
        "token": token_summary(evs, facts.holder),
        "divergence": divergence.summary(scen.world.dt),
        "robots_alive": len(intake.ring()),
        "robots": referee.final_errors(),
        **verdict.summary(),
        "token_holder": facts.holder,
        "ticks": facts.ticks,
        "mission_wall": wall,
        "realtime_factor": (facts.t / wall) if wall else None,
        "world_overruns": gate.overruns,
        "world_cpu_s": facts.cpu_s,
        "world_mission_cpu_s": facts.mission_cpu_s,
        "late_ticks": {str(r): n for r, n in gate.late.items()},
        "late_by_tick": [list(x) for x in gate.late_by_tick],
        "failures": [f.summary() for f in ledger.failures.values()],
        "plans": ledger.plans_summary(),
        "plan_conflicts": ledger.conflicts,
        "world_drops": intake.drops.as_dict(),
        "world_drops_by_robot": {str(r): dict(c) for r, c in intake.robot_drops.items() if c},
        **referee.safety(evs),
        "events": evs + referee.events,
    }
