"""The summary of a mission: one builder for the fields of both shells (:func:`mission_summary`,
``ringfence sim``'s summary), and the world process's, which adds what only a distributed run
has (:func:`world_summary`); the progress lines of a run (:func:`progress`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.model.config import Scenario
from core.model.referee import Referee
from core.model.trajectory import Plan
from core.planner.planning import lower_bound
from core.wire.events import ROBOT_FAILSAFES, EventKind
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


def mission_summary(scen: Scenario, mode: str, *, seed: int, holder: int, reached: bool,
                    mission_time: float, plan: Plan | None, alive: int, referee: Referee,
                    verdict: Verdict, events: list[dict[str, Any]],
                    extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The summary of one mission, the same for ``ringfence sim`` and a distributed run: the
    outcome (goal, mission time, the referee's figures, the verdict), the committed plans (from
    the ``plan_committed`` events; ``plan``: the committed plan now), the token, the survivors'
    errors, every event. ``extra``: the fields only the shell has, before the safety figures and
    the events."""
    commits = [e for e in events if e["kind"] == EventKind.PLAN_COMMITTED]
    first = next((e for e in commits if e.get("reason") == "first"), {})
    return {
        "scenario": scen.name,
        "mode": mode,
        "seed": seed,
        "reached_goal": reached,
        "mission_time": mission_time,
        "min_clearance": finite(referee.min_clearance),
        "collisions": int(referee.collisions),
        "collision_ticks": int(referee.collision_ticks),
        "winding": referee.last.winding if referee.last else None,
        "winding_ticks": int(referee.winding_ticks),
        "no_plan": not first,  # no plan to the goal within the time limit
        "plan_cost": None if plan is None or not first else plan.cost(),  # (else: held x_0)
        "lower_bound": lower_bound(scen),
        "first_plan_wall": first.get("wall"),
        "first_plan_iterations": first.get("iterations"),
        "improvements": sum(1 for e in commits if e.get("reason") == "improve"),
        "estops": sum(1 for e in commits if e.get("reason") == "estop"),
        # the robots that won an improvement: who committed it, as received (the single tree,
        # which sends nothing: its author)
        "plan_authors": sorted({e.get("robot_from", e.get("author")) for e in commits
                                if e.get("reason") == "improve"}),
        "token": token_summary(events, holder),
        "robots_alive": alive,
        "robots": referee.final_errors(),
        **verdict.summary(events),
        **(extra or {}),
        **referee.safety(events),
        "events": events + referee.events,
    }


def world_summary(scen: Scenario, reason: str, facts: RunFacts, referee: Referee,
                  intake: Intake, gate: TickGate, divergence: Divergence,
                  verdict: Verdict) -> dict[str, Any]:
    """The summary written to ``world-summary.json``: :func:`mission_summary` and what only a
    distributed run has (its id and clock, why it ended, the rounds, plan agreement, wall and
    CPU time, late answers, failures, the plans' spread, drops)."""
    ledger = intake.ledger
    evs = ledger.events
    rec = intake.committed()
    wall = facts.mission_wall
    reached = facts.reached_at is not None
    return mission_summary(
        scen, "run", seed=facts.seed, holder=facts.holder, reached=reached,
        mission_time=facts.reached_at if reached else facts.t,
        plan=None if rec is None else rec.plan, alive=len(intake.ring()), referee=referee,
        verdict=verdict, events=evs, extra={
            "failsafes": failsafes(evs, []),  # (the world's; the launcher adds the robots')
            "clock": facts.clock,
            "run_id": facts.run_id,
            "end_reason": reason,
            "rounds": sum(1 for e in evs if e["kind"] == EventKind.ROUND),
            "divergence": divergence.summary(scen.world.dt),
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
            "world_drops_by_robot": {str(r): dict(c) for r, c in intake.robot_drops.items()
                                     if c},
        })


#: The world's lockstep failsafes, by the event each firing raises (:mod:`world.gate`).
WORLD_FAILSAFES = {EventKind.TICK_DEADLINE: "tick_deadline",
                   EventKind.OBSTACLE_GATE_TIMEOUT: "obstacle_gate",
                   EventKind.PLAN_BARRIER_TIMEOUT: "plan_gate"}


def failsafes(events: list[dict[str, Any]],
              robots: list[dict[str, int] | None]) -> dict[str, int]:
    """How often each lockstep failsafe fired: the world's (from its events) and the robots'
    (``robots``: each robot's own counts, as its report says; None: no report). In a healthy
    team every wait ends by a message or a death, so a run equal to its sim has all zero."""
    out = dict.fromkeys((*WORLD_FAILSAFES.values(), *ROBOT_FAILSAFES), 0)
    for e in events:
        name = WORLD_FAILSAFES.get(e.get("kind"))
        if name is not None:
            out[name] += 1
    for counts in robots:
        for name, n in (counts or {}).items():
            out[name] = out.get(name, 0) + int(n)
    return out

