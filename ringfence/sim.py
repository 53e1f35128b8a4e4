"""In-process simulation: the world of a lockstep ``ringfence run`` and its team in one loop.

It is the fast path for tests and batch runs. The world part is the world process's: the same
draws (start positions, noise, planner seed: :func:`core.model.mission.mission_draws`), the
noisy positions drawn in ring order, the obstacles in sensing range, the referee, RK4
integration of the held commands at ``world.dt``, scripted kills. The team is one of
:mod:`ringfence.simteam`'s: by default the robots' own decision cores over an in-process ring
(so sensing, unknown obstacles, e-stops and the convergecast are theirs, and a lockstep run of
one seed commits the same plans), or ``team=False``: one tree for the whole team.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import Scenario
from core.model.mission import at_goal, initial_positions, mission_draws, token_holder
from core.model.referee import Referee
from core.model.trajectory import Plan
from core.planner.planning import first_plan, lower_bound, rrt_settings
from core.team.controller import gains_of
from ringfence.simteam import RobotTeam, SingleTree
from world.ledger import token_summary
from world.motion import step_robots
from world.noise import LocalizationNoise
from world.runfiles import PlanEntry
from world.sensing import Sensor, refresh_due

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
        sc = scen.shape
        self.shape = sc.shape
        truth = CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds,
                                 sc.margin, sc.q_min, sc.q_max)
        self.referee = Referee(sc.shape, truth)
        self.sensor = Sensor(scen.world.obstacles, scen.world.sensing_range)
        self.roster = list(range(scen.team.robots))
        self.holder = token_holder(self.seed, self.roster)
        self.p = draws.positions.copy()
        self.alive = list(self.roster)
        nz = scen.noise
        self.noise = LocalizationNoise(nz.mean_error if noise else 0.0, nz.max_error,
                                       self.rng_noise)
        self.t = 0.0
        self.k = 0
        self.events: list[dict] = []
        self.rows: list[tuple] = []
        self.record = record
        self.faults = sorted(scen.faults, key=lambda f: f.at)
        self._seen: dict[int, tuple[int, ...] | None] = dict.fromkeys(self.roster)
        self.team: RobotTeam | SingleTree
        if team and plan is None:
            self.team = RobotTeam(scen, self.seed, draws.planner_seed, self._event,
                                  lambda: self.t)
        else:
            self.team = SingleTree(scen, self.holder, draws.planner_seed, self._event,
                                   iterations, plan)
        self.planner = self.team.planner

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
        self.team.next_round = t  # (the single tree only)

    @property
    def plans(self) -> list[PlanEntry]:
        """Every committed plan, oldest first (plans.json)."""
        return self.team.plan_entries()

    # ---------- one tick ----------
    def plan_first(self, progress: Callable[[int], None] | None = None) -> bool:
        return self.team.start(progress)

    def step(self) -> None:
        """Tick ``k`` as the lockstep world plays it (see ``world.server``)."""
        scen, dt = self.scen, self.scen.world.dt
        while self.faults and self.faults[0].at <= self.t + 1e-9:
            f = self.faults.pop(0)
            if f.kill in self.alive and len(self.alive) > 1:
                self.alive.remove(f.kill)
                self.team.kill(f.kill)
                self._event({"kind": "robot_failed", "robot": f.kill})
        ring = self.alive
        idx = np.asarray(ring)
        est = self.p[idx] + self.noise.sample(len(idx))
        seen = self.sensor.in_range(self.p[idx])
        obs = [self._sensed(r, seen[i]) for i, r in enumerate(ring)]
        plan = self.plan
        assert plan is not None
        q, _, _ = plan.state(np.array(self.t))
        m = self.referee.measure(self.t, q, self.p, ring)
        if self.record:
            self.rows.extend(m.rows())
        self.team.tick(self.k, self.t, ring, est, obs)
        ring = self.alive
        idx = np.asarray(ring)
        self.p[idx] = step_robots(self.p[idx], self.team.commands(ring), dt, scen.team.v_max)
        self.t = round(self.t + dt, 9)
        self.k += 1

    def _sensed(self, rid: int, seen: list[Any]) -> list[Any] | None:
        """The obstacle field when it changed or is due again (as the world sends it)."""
        ids = tuple(o.id for o in seen)
        if ids != self._seen[rid] or refresh_due(self.k, rid):
            self._seen[rid] = ids
            return seen
        return None

    def at_goal(self) -> bool:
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
            if reached_at is None and self.at_goal():
                reached_at = self.t
                self._event({"kind": "goal_reached"})
            if reached_at is not None and self.t >= reached_at + settle - 1e-9:
                break
        self.team.stop("goal" if reached_at is not None else "time_limit")
        return self.summary(reached_at is not None, reached_at)

    def summary(self, reached: bool, reached_at: float | None = None) -> dict:
        evs = self.events
        commits = [e for e in evs if e["kind"] == "plan_committed"]
        first = next((e for e in commits if e.get("reason") == "first"), {})
        plan = self.plan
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
            "events": evs + self.referee.events,
        }

    @property
    def first_plan_wall(self) -> float:
        return next((e.get("wall", np.nan) for e in self.events
                     if e["kind"] == "plan_committed"), np.nan)

    @property
    def first_plan_iterations(self) -> int:
        return next((e.get("iterations", 0) for e in self.events
                     if e["kind"] == "plan_committed"), 0)
