"""In-process simulation: the world of a lockstep ``ringfence run`` and its team in one loop.

It is the fast path for tests and batch runs. The world part is the world process's own tick
pipeline (:class:`world.tick.WorldTick`: scripted kills, the truth with the same draws, noise in
ring order, sensing, referee and RK4 integration of the held commands, the obstacle field each
tick carries, the verdict) and its summary (:func:`world.summary.mission_summary`). The team is
one of :mod:`ringfence.simteam`'s, the pipeline's port: by default the robots' own decision
cores over an in-process ring (so sensing, unknown obstacles, e-stops and the convergecast are
theirs, and a lockstep run of one seed commits the same plans), or ``team=False``: one tree for
the whole team.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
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
from ringfence.simloss import SenderLoss
from ringfence.simteam import RobotTeam, SingleTree
from runtime.faults import FaultSpec, scenario_faults
from world.runfiles import PlanEntry
from world.summary import failsafes, mission_summary
from world.tick import WorldTick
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
    ``next_round`` is infinite). ``faults``: scripted kills besides the scenario's (``--kill
    ID@T``; ID ``HOLDER``: the token holder then). ``drop_rate``: each robot loses that fraction
    of its relay publications (:mod:`ringfence.simloss`; the team of robots only).
    """

    def __init__(self, scen: Scenario, seed: int | None = None, *, noise: bool = True,
                 record: bool = True, plan: Plan | None = None, team: bool = True,
                 iterations: int | None = None, faults: Iterable[FaultSpec] = (),
                 drop_rate: float = 0.0) -> None:
        self.scen = scen
        self.seed = scen.seed if seed is None else seed
        draws = mission_draws(scen, self.seed)
        self.rng_noise = np.random.default_rng(draws.noise_seed)
        self.truth = WorldSim(scen, draws.positions.copy(), self.rng_noise, noise=noise,
                              faults=[*scenario_faults(scen), *faults])
        self.roster = list(range(scen.team.robots))
        self.holder = token_holder(self.seed, self.roster)
        self.events: list[dict] = []
        self.team: RobotTeam | SingleTree
        self.loss: SenderLoss | None = None
        if team and plan is None:
            self.team = RobotTeam(scen, self.seed, draws.planner_seed, self.holder,
                                  self._event, lambda: self.t)
            self.loss = SenderLoss(self.team.net, drop_rate, self.seed * 1009 + 17)
            if drop_rate:
                self.team.lose(self.loss)
        else:
            if drop_rate:
                raise ValueError("a drop rate needs the team of robots (the single tree has "
                                 "no network)")
            self.team = SingleTree(scen, self.holder, draws.planner_seed, self._event,
                                   iterations, plan)
        self.planner = self.team.planner
        self.world_tick = WorldTick(scen, self.truth, self.team, self._event, rows=record)
        self.verdict: Verdict = self.world_tick.verdict  # the goal, judged from the truth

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

    @property
    def alive(self) -> list[int]:
        """The live robots, in ring order."""
        return self.team.ring()

    @property
    def rows(self) -> list[tuple]:
        """The referee's rows, per live robot per tick (metrics.csv; none if not ``record``)."""
        return self.world_tick.rows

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
        """Tick ``k`` as the lockstep world plays it (:meth:`world.tick.WorldTick.step`)."""
        self.world_tick.step()

    def at_goal(self) -> bool:
        """Whether the committed plan is at the goal now (the plan's fact, not the goal: the
        goal is reached when the true robots ring it too, ``verdict.reached_at``)."""
        return at_goal(self.plan, self.t, self.scen.shape)

    def run(self, progress: Callable[[float, Simulation], None] | None = None,
            settle: float = 0.0) -> dict:
        """Plan, then step until the goal is reached (plus ``settle`` s) or the time limit."""
        if self.plan is None and not self.plan_first():
            return self.summary(False)
        self.world_tick.play(self.scen.time_limit, settle,
                             (lambda: None) if progress is None else lambda: progress(self.t, self))
        reached_at = self.verdict.reached_at
        self.team.stop("goal" if reached_at is not None else "time_limit")
        return self.summary(reached_at is not None, reached_at)

    def summary(self, reached: bool, reached_at: float | None = None) -> dict:
        """The mission's summary (:func:`world.summary.mission_summary`; nothing only the sim
        has but its ``mode``)."""
        return mission_summary(
            self.scen, "sim", seed=self.seed, holder=self.holder, reached=bool(reached),
            mission_time=reached_at if reached_at is not None else self.t, plan=self.plan,
            alive=len(self.alive), referee=self.referee, verdict=self.verdict,
            events=self.events, extra={
                "failsafes": failsafes(self.events, self.team.failsafes()),
                **({"injected_drops": self.loss.lost} if self.loss and self.loss.rate
                   else {})})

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
