"""One tick of the world, the same for both shells: faults → sense → tick → judge → answers →
verdict → advance.

The world process (:class:`world.server.World`: Zenoh, the tick gate on the wall clock) and
``ringfence sim`` (:class:`ringfence.sim.Simulation`: the robots in process) drive this one
pipeline, :class:`WorldTick`; what differs between them is behind :class:`TickPort`, which each
shell implements: how a fault is applied (a signal to the robot's pid, or a kill in process),
how a tick goes out and its answers come back, and whether the run was stopped. What the robots
answered (the ring, the committed plan, what each follows and commands) is read the same way by
both over the world's intake (:class:`IntakeView`); the sim's single tree answers for itself.

The truth (:class:`~world.truth.WorldSim`), the obstacles each tick carries
(:class:`~world.sensing.SenseFeed`), the referee's rows and the verdict
(:class:`~world.verdict.Verdict`) are this pipeline's, so a lockstep run and the sim play a tick
alike by construction.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from core.model.config import Scenario
from core.model.geometry import Obstacle
from core.model.trajectory import Plan
from core.ports import WorldViz
from core.wire.messages import PlanId
from runtime.faults import FaultSpec
from world.following import followed_plans
from world.intake import Intake
from world.ledger import Ledger
from world.sensing import SenseFeed
from world.truth import WorldSim
from world.verdict import Verdict

Record = Callable[[dict[str, Any]], None]


class TickPort(Protocol):
    """The robots as a world tick reaches them: what each shell implements."""

    def ring(self) -> list[int]:
        """The live robots, in ring (roster) order."""

    def holder_now(self) -> int:
        """The robot that holds the token now (a ``holder@T`` fault names it)."""

    def fault(self, f: FaultSpec) -> None:
        """Apply a fault due now to ``f.robot``, live in a ring of two or more."""

    def fault_skipped(self, f: FaultSpec, why: str) -> None:
        """A fault due now that is not applied (``why``)."""

    def send(self, k: int, t: float, ring: list[int], est: np.ndarray,
             obs: list[list[Obstacle] | None]) -> None:
        """Tick ``k`` (mission time ``t``) out to the ring: each robot's noisy position and the
        obstacles it senses (None: as in its previous tick)."""

    def collect(self, k: int, t: float, ring: list[int]) -> None:
        """Take the answers of tick ``k`` until the tick is complete (as the tick gate says)."""

    def committed(self) -> tuple[PlanId, Plan]:
        """The committed plan ``τ``: the true shape the referee judges the robots against."""

    def followed(self, ring: list[int], k: int) -> dict[int, tuple[PlanId, Plan]]:
        """The plan each live robot followed for tick ``k`` (robots that did not answer it: no
        entry)."""

    @property
    def ledger(self) -> Ledger | None:
        """The plans the robots reported (None: a team without reports)."""

    def commands(self, ring: list[int]) -> np.ndarray:
        """The ring's held velocity commands ``(len(ring), 2)``, in ring order."""

    def stopped(self) -> bool:
        """The run was asked to stop (the world process's SIGTERM or a gone launcher)."""


class IntakeView:
    """What the robots answered, read from the world's intake (``self.intake``): the reading
    half of :class:`TickPort`, shared by the world process and the sim's robot team."""

    intake: Intake

    def ring(self) -> list[int]:
        return self.intake.ring()

    def holder_now(self) -> int:
        return self.intake.token[1]

    def committed(self) -> tuple[PlanId, Plan]:
        rec = self.intake.committed() or self.intake.ledger.newest_record
        if rec is None:  # (the world ticks only once a first plan is everywhere)
            raise RuntimeError("a tick before the first plan")
        return rec.id, rec.plan

    def followed(self, ring: list[int], k: int) -> dict[int, tuple[PlanId, Plan]]:
        return followed_plans(self.intake.answers, self.intake.ledger, ring, k)

    @property
    def ledger(self) -> Ledger:
        return self.intake.ledger

    def commands(self, ring: list[int]) -> np.ndarray:
        return self.intake.answers.commands(ring)


class WorldTick:
    """The world's ticks over ``truth``, through ``port``; the events it raises go to
    ``record``, the truth to ``viz`` and (``rows``) the referee's rows to :attr:`rows`."""

    def __init__(self, scen: Scenario, truth: WorldSim, port: TickPort, record: Record, *,
                 viz: WorldViz | None = None, rows: bool = True) -> None:
        self.truth = truth
        self.port = port
        self.record = record
        self.viz = viz or WorldViz()  # Rerun logging of the truth (a no-op when off)
        self.feed = SenseFeed()
        self.verdict = Verdict(scen, truth, list(range(scen.team.robots)))
        self.keep_rows = rows
        self.rows: list[tuple] = []  # the referee's, per live robot per tick (metrics.csv)

    def play(self, limit: float, settle: float, ticked: Callable[[], None] = lambda: None
             ) -> str:
        """Tick until the goal is reached (and ``settle`` s of mission time more), the time
        limit, or a tick that cannot go on; returns why (``goal``, ``time_limit``, or as
        :meth:`step`). ``ticked`` is called after every tick."""
        truth = self.truth
        while True:
            why = self.step()
            if why is not None:
                return why
            ticked()
            reached = self.verdict.reached_at
            if reached is not None and truth.t >= reached + settle - 1e-9:
                return "goal"
            if truth.t >= limit:
                return "time_limit"

    def step(self) -> str | None:
        """Tick ``k``; None, or why the mission cannot go on (``no_robots``, ``terminated``)."""
        truth, port = self.truth, self.port
        self._faults()
        ring = port.ring()
        if not ring:
            return "no_robots"
        pid, plan = port.committed()
        sensed = truth.sense(ring)
        obs = [self.feed.field(truth.k, r, sensed.seen[i]) for i, r in enumerate(ring)]
        port.send(truth.k, truth.t, ring, sensed.est, obs)
        q, m = truth.judge(ring, plan)
        watch, caught = self.verdict.watched(ring, q)
        self._record(caught)
        if self.keep_rows:
            extra = (watch.age_max, watch.arc, watch.ideal)
            self.rows.extend(r + extra for r in m.rows())
        self.viz.tick(truth.t, q, truth.p, ring, m, plan, sensed.seen)
        self.viz.watch(truth.t, watch, self.verdict.intruders.positions())
        port.collect(truth.k, truth.t, ring)
        ring = port.ring()
        self._record(self.verdict.answered(ring, port.followed(ring, truth.k), port.ledger,
                                           {pid: (q, m.clearance)}))
        if port.stopped():
            return "terminated"
        truth.advance(ring, port.commands(ring))
        self._record(self.verdict.moved(ring, port.committed()[1]))
        return None

    def _faults(self) -> None:
        """The scripted faults due now: applied to a live robot unless it is the last one."""
        port = self.port
        for f in self.truth.due_faults(port.holder_now()):
            ring = port.ring()
            if f.robot not in ring or len(ring) <= 1:
                port.fault_skipped(f, "not live")
            else:
                port.fault(f)

    def _record(self, events: list[dict[str, Any]]) -> None:
        for ev in events:
            self.record(ev)
