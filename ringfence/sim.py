"""In-process simulation: the world of a lockstep ``ringfence run`` and its team in one loop.

It is the fast path for tests and batch runs. The world part is the world process's own pure
parts: the truth (:class:`world.truth.WorldSim`: the same draws, noise in ring order, sensing,
referee, RK4 integration of the held commands), the obstacle field each tick carries
(:class:`world.sensing.SenseFeed`), scripted kills. The team is one of
:mod:`ringfence.simteam`'s: by default the robots' own decision cores over an in-process ring
(so sensing, unknown obstacles, e-stops and the convergecast are theirs, and a lockstep run of
one seed commits the same plans), or ``team=False``: one tree for the whole team.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.model.config import Scenario
from core.model.mission import at_goal, initial_positions, mission_draws, token_holder
from core.model.referee import Referee
from core.model.trajectory import Plan
from core.planner.planning import first_plan, lower_bound, rrt_settings
from core.team.controller import gains_of
from core.wire.events import EventKind
from ringfence.simteam import RobotTeam, SingleTree
from world.ledger import token_summary
from world.runfiles import PlanEntry
from world.sensing import SenseFeed
from world.truth import WorldSim
from world.verdict import Verdict

__all__ = ["Simulation", "SimResult", "first_plan", "gains_of", "initial_positions",
           "lower_bound", "rrt_settings"]


@dataclass
class SimResult:
    summary: dict
    rows: list[tuple] = field(default_factory=list)


class Simulation:
    """One mission, stepped tick by tick (``step()``) or run to the end (``run()``).

    ``plan``: fly this plan, no planning (the single-tree team, its rounds off while
    ``next_round`` is infinite).
    """

    def __init__(self, scen: Scenario, seed: int | None = None, *, noise: bool = True,
                 record: bool = True, plan: Plan | None = None, team: bool = True,
                 iterations: int | None = None) -> None:
        self.scen = scen
        self.seed = scen.seed if seed is None else seed
        draws = mission_draws(scen, self.seed)
        self.rng_noise = np.random.default_rng(draws.noise_seed)
        self.truth = WorldSim(scen, draws.positions.copy(), self.rng_noise, noise=noise)
        self.feed = SenseFeed()
        self.roster = list(range(scen.team.robots))
        self.holder = token_holder(self.seed, self.roster)
        self.alive = list(self.roster)
        self.events: list[dict] = []
        self.rows: list[tuple] = []
        self.record = record
        self.faults = sorted(scen.faults, key=lambda f: f.at)
        self.team: RobotTeam | SingleTree
        if team and plan is None:
            self.team = RobotTeam(scen, self.seed, draws.planner_seed, self.holder,
                                  self._event, lambda: self.t)
        else:
            self.team = SingleTree(scen, self.holder, draws.planner_seed, self._event,
                                   iterations, plan)
        self.planner = self.team.planner
        self.verdict = Verdict(scen, self.truth, self.roster)  # the goal, judged from the truth

    @property
    def t(self) -> float:
        return self.truth.t

    @property
    def k(self) -> int:
        return self.truth.k

    @property
    def p(self) -> np.ndarray:
        """The true positions (robot id = row)."""
        return self.truth.p

    @property
    def referee(self) -> Referee:
        return self.truth.referee

    def _event(self, ev: dict[str, Any]) -> None:
        self.events.append({"t": self.t, **ev})

    @property
    def plan(self) -> Plan | None:
        """The newest committed plan: the true shape τ(t) the referee evaluates."""
        return self.team.plan

    @property
    def next_round(self) -> float:
        return getattr(self.team, "next_round", 0.0)

    @next_round.setter
    def next_round(self, t: float) -> None:
        assert isinstance(self.team, SingleTree), "the single tree only"
        self.team.rounds_from(t)

    @property
    def plans(self) -> list[PlanEntry]:
        """Every committed plan, oldest first (plans.json)."""
        return self.team.plan_entries()

    # ---------- one tick ----------
    def plan_first(self, progress: Callable[[int], None] | None = None) -> bool:
        return self.team.start(progress)

    def step(self) -> None:
        """Tick ``k`` as the lockstep world plays it (see ``world.server``)."""
        while self.faults and self.faults[0].at <= self.t + 1e-9:
            f = self.faults.pop(0)
            if f.kill in self.alive and len(self.alive) > 1:
                self.alive.remove(f.kill)
                self.team.kill(f.kill)
                self._event({"kind": EventKind.ROBOT_FAILED, "robot": f.kill})
        ring = list(self.alive)
        sensed = self.truth.sense(ring)
        obs = [self.feed.field(self.k, r, sensed.seen[i]) for i, r in enumerate(ring)]
        plan, pid = self.plan, self.team.plan_id
        assert plan is not None and pid is not None
        q, m = self.truth.judge(ring, plan)
        if self.record:
            self.rows.extend(m.rows())
        self.team.tick(self.k, self.t, ring, sensed.est, obs)
        ring = list(self.alive)
        for ev in self.verdict.answered(ring, self.team.followed(ring, self.k), self.team.ledger,
                                        {pid: (q, m.clearance)}):
            self._event(ev)
        self.truth.advance(ring, self.team.commands(ring))
        assert self.plan is not None
        for ev in self.verdict.moved(ring, self.plan):
            self._event(ev)

    def at_goal(self) -> bool:
        """Whether the committed plan is at the goal now (the plan's fact, not the goal: the
        goal is reached when the true robots ring it too, ``verdict.reached_at``)."""
        return at_goal(self.plan, self.t, self.scen.shape)

    def run(self, progress: Callable[[float, Simulation], None] | None = None,
            settle: float = 0.0) -> dict:
        """Plan, then step until the goal is reached (plus ``settle`` s) or the time limit."""
        if self.plan is None and not self.plan_first():
            return self.summary(False)
        reached_at = None
        while self.t < self.scen.time_limit:
            self.step()
            if progress:
                progress(self.t, self)
            reached_at = self.verdict.reached_at
            if reached_at is not None and self.t >= reached_at + settle - 1e-9:
                break
        self.team.stop("goal" if reached_at is not None else "time_limit")
        return self.summary(reached_at is not None, reached_at)

    def summary(self, reached: bool, reached_at: float | None = None) -> dict:
        evs = self.events
        commits = [e for e in evs if e["kind"] == EventKind.PLAN_COMMITTED]
        first = next((e for e in commits if e.get("reason") == "first"), {})
        plan = self.plan if first else None  # (no plan: the team held x_0 until the end)
        return {
            "scenario": self.scen.name,
            "mode": "sim",
            "seed": self.seed,
            "reached_goal": bool(reached),
            "mission_time": reached_at if reached_at is not None else self.t,
            "min_clearance": float(self.referee.min_clearance),
            "collisions": int(self.referee.collisions),
            "collision_ticks": int(self.referee.collision_ticks),
            "winding": self.referee.last.winding if self.referee.last else None,
            "winding_ticks": int(self.referee.winding_ticks),
            "no_plan": not first,  # no plan to the goal within the time limit
            "plan_cost": None if plan is None else plan.cost(),
            "lower_bound": lower_bound(self.scen),
            "first_plan_wall": first.get("wall"),
            "first_plan_iterations": first.get("iterations"),
            "improvements": sum(1 for e in commits if e.get("reason") == "improve"),
            "estops": sum(1 for e in commits if e.get("reason") == "estop"),
            "plan_authors": sorted({e["author"] for e in commits
                                    if e.get("reason") == "improve"}),
            "token": token_summary(evs, self.holder),
            "robots_alive": len(self.alive),
            "robots": self.referee.final_errors(),
            **self.verdict.summary(),
            **self.referee.safety(evs),
            "events": evs + self.referee.events,
        }

    @property
    def first_plan_wall(self) -> float:
        return next((e.get("wall", np.nan) for e in self._firsts()), np.nan)

    @property
    def first_plan_iterations(self) -> int:
        return next((e.get("iterations", 0) for e in self._firsts()), 0)

    def _firsts(self) -> list[dict]:
        """The commit of the first plan (not of ``hold``, while searching), if any."""
        return [e for e in self.events if e["kind"] == EventKind.PLAN_COMMITTED
                and e.get("reason") == "first"]
