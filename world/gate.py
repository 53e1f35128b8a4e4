"""How the world gathers a tick's answers: one tick gate per ``--clock`` (how a robot keeps time
is another thing, its clock: :mod:`core.team.clock`).

``lockstep`` (:class:`LockstepGate`) waits until every live robot answered tick ``k`` (or
``tick_deadline`` passes, so a dead or frozen robot never stalls it), then until every live
robot knows every obstacle sensed so far (the obstacle gate) and holds the newest plan (the plan
gate; not a doubted one, and a plan it timed out on once is not waited for again): what a robot
sent while taking tick ``k`` has reached every robot before tick ``k + 1``, as in the sim.
``realtime`` (:class:`RealtimeGate`) ticks every ``dt`` of wall time and counts the robots that
fall behind; it sleeps through the tick and takes the answers at its end, not one wake-up per
answer.

Pure state: given what has arrived (:class:`~world.answers.Answers`, the ledger's plans) and
the wall time, :meth:`TickGate.next` says how long to wait and whether to handle arrivals while
waiting, or ``None`` when the tick may go on; the events it raises wait in :attr:`events`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

from core.wire.events import EventKind
from core.wire.messages import PlanId
from world.answers import Answers
from world.ledger import Ledger, PlanRecord
from world.sightings import Sightings

BEHIND_STREAK = 3  # realtime: consecutive late ticks before a robot is reported behind
POLL = 0.05  # wall s: the longest single wait, so a stop request is seen soon


@dataclass(frozen=True)
class Wait:
    """Wait up to ``seconds``: handling arrivals as they come (``listen``), or asleep (the
    arrivals wait in the queue until the next listening wait)."""

    seconds: float
    listen: bool = True


class TickGate(ABC):
    """One run's tick gate: :meth:`start` once, then per tick :meth:`begin` and :meth:`next` until
    it returns None."""

    def __init__(self, roster: list[int], dt: float) -> None:
        self.dt = dt
        self.late = {r: 0 for r in roster}  # ticks each robot answered late
        self.late_by_tick: list[tuple[int, int]] = []  # (k, robots late) where any was
        self.late_prev = 0  # robots late with the previous tick (told to all with the next)
        self.overruns = 0  # realtime: ticks the world itself started late
        self.events: list[tuple[str, dict[str, Any]]] = []
        self.k = 0
        self.t = 0.0
        self.wall0: float | None = None  # wall time of tick 0

    def start(self, now: float) -> None:
        """The mission starts at wall time ``now`` (tick 0)."""
        self.wall0 = now

    def begin(self, k: int, t: float, now: float) -> None:
        """Start gathering the answers of tick ``k`` (mission time ``t``) at wall time ``now``."""
        self.k, self.t = k, t

    @abstractmethod
    def next(self, ring: list[int], answers: Answers, ledger: Ledger, now: float,
             stopped: bool, sightings: Sightings | None = None) -> Wait | None:
        """What the tick still waits for, given what arrived; None when it is complete."""

    def settle(self, rec: PlanRecord | None, round_s: float) -> float:
        """Wall s to wait before tick 0, once the first plan is everywhere."""
        return 0.0

    def take_events(self) -> list[tuple[str, dict[str, Any]]]:
        """The events raised since the last call, oldest first."""
        out, self.events = self.events, []
        return out

    def _event(self, kind: str, **fields: Any) -> None:
        self.events.append((kind, fields))

    def _note_late(self, late: list[int]) -> None:
        """``late`` robots answered tick k late: the next tick tells them all; kept if any."""
        for r in late:
            self.late[r] += 1
        self.late_prev = len(late)
        if late:
            self.late_by_tick.append((self.k, len(late)))


class LockstepGate(TickGate):
    """Every answer (up to ``tick_deadline``), then the obstacle and the plan gates, within the
    same deadline."""

    def __init__(self, roster: list[int], dt: float, tick_deadline: float) -> None:
        super().__init__(roster, dt)
        self.tick_deadline = tick_deadline
        self._deadline = 0.0
        self._phase = "answers"
        self._newest: PlanId | None = None
        self._given_up: set[PlanId] = set()  # plans the gate timed out on: not waited for again
        self._unheard: set[tuple[int, int]] = set()  # (robot, obstacle) timed out on: once

    def begin(self, k: int, t: float, now: float) -> None:
        super().begin(k, t, now)
        self._deadline = now + self.tick_deadline
        self._phase = "answers"
        self._newest = None

    def next(self, ring: list[int], answers: Answers, ledger: Ledger, now: float,
             stopped: bool, sightings: Sightings | None = None) -> Wait | None:
        wait = Wait(min(POLL, max(0.0, self._deadline - now)))
        over = now >= self._deadline
        if self._phase == "answers":
            waiting = answers.waiting(ring, self.k)
            if waiting and not (over or stopped):
                return wait
            self._note_late(waiting)
            if waiting:
                self._event(EventKind.TICK_DEADLINE, robots=waiting)
            self._phase = "obstacles"
        if self._phase == "obstacles":
            if self._unaware(ring, sightings, over or stopped):
                return wait
            self._phase = "reported"
        if self._phase == "reported":
            return self._reported(ring, answers, ledger, over, stopped, wait)
        return self._held(ring, answers, over or stopped, wait)

    def _unaware(self, ring: list[int], sightings: Sightings | None, over: bool) -> bool:
        """Whether to wait for a robot that does not know an obstacle sensed at tick ``<= k``
        yet (the robots sense in their tick and learn by relay after it, so without the gate
        whether a robot learns it before its next tick would depend on timing)."""
        unaware = {} if sightings is None else sightings.unaware(ring)
        unaware = {r: ids for r, ids in unaware.items()
                   if any((r, o) not in self._unheard for o in ids)}
        if not unaware:
            return False
        if not over:
            return True
        self._unheard.update((r, o) for r, ids in unaware.items() for o in ids)
        self._event(EventKind.OBSTACLE_GATE_TIMEOUT, robots=sorted(unaware),
                    obstacles=sorted({o for ids in unaware.values() for o in ids}))
        return False

    def _reported(self, ring: list[int], answers: Answers, ledger: Ledger, over: bool,
                  stopped: bool, wait: Wait) -> Wait | None:
        """A plan a robot already follows (its command names it) but has not reported yet is
        waited for too: its switch time is not known."""
        newest = answers.newest_named(ring, ledger.newest_except(self._given_up))
        if newest is None or newest in self._given_up:
            return None
        rec = ledger.plans.get(newest)
        if rec is None:
            if not over:
                return wait
            answers.unreported.add(newest)  # never reported (dropped as invalid?): once
            self._event(EventKind.PLAN_UNREPORTED, plan=newest.to_wire())
            return None
        self._newest, self._phase = newest, "held"
        return self._held(ring, answers, over or stopped, wait)

    def _held(self, ring: list[int], answers: Answers, over: bool, wait: Wait) -> Wait | None:
        """No tick until every live robot holds τ_new (whatever its switch time: a robot that
        adopted it a tick later than the others would grow another tree)."""
        assert self._newest is not None
        behind = answers.behind(ring, self._newest)
        if not behind:
            return None
        if not over:
            return wait
        self._event(EventKind.PLAN_BARRIER_TIMEOUT, plan=self._newest.to_wire(), robots=behind)
        self._given_up.add(self._newest)  # (one the others never get costs one deadline)
        return None


class RealtimeGate(TickGate):
    """Tick ``k`` ends at wall time ``wall0 + (k + 1)·dt``; robots late then are counted."""

    def __init__(self, roster: list[int], dt: float) -> None:
        super().__init__(roster, dt)
        self.streak = {r: 0 for r in roster}  # consecutive late ticks
        self._end = 0.0
        self._drained = False

    def begin(self, k: int, t: float, now: float) -> None:
        super().begin(k, t, now)
        assert self.wall0 is not None, "start() before the first tick"
        self._end = self.wall0 + (k + 1) * self.dt
        self._drained = False
        if now > self._end:
            self.overruns += 1

    def next(self, ring: list[int], answers: Answers, ledger: Ledger, now: float,
             stopped: bool, sightings: Sightings | None = None) -> Wait | None:
        left = self._end - now
        if left > 0 and not stopped:
            return Wait(min(left, POLL), listen=False)
        if not self._drained:  # the answers that waited in the queue
            self._drained = True
            return Wait(0.0)
        late = answers.waiting(ring, self.k)
        for r in ring:
            if r in late:
                self.streak[r] += 1
                if self.streak[r] == BEHIND_STREAK:
                    self._event(EventKind.ROBOT_BEHIND, robot=r, ticks=self.streak[r])
            else:
                if self.streak[r] >= BEHIND_STREAK:
                    self._event(EventKind.ROBOT_CAUGHT_UP, robot=r, ticks=self.streak[r])
                self.streak[r] = 0
        self._note_late(late)
        return None

    def settle(self, rec: PlanRecord | None, round_s: float) -> float:
        """As long again as the first plan took to reach every robot (at least ``2·dt``, at
        most a round): copies of it are still going round the ring then, and a tick sent into
        that tail is answered late by the robots still busy with them."""
        if rec is None:
            return 0.0
        return min(max(2 * self.dt, rec.spread() or 0.0), round_s)


def gate_of(clock: str, roster: list[int], dt: float, tick_deadline: float) -> TickGate:
    """The gate of the clock named on the command line (``--clock lockstep`` or ``realtime``)."""
    if clock == "lockstep":
        return LockstepGate(roster, dt, tick_deadline)
    if clock == "realtime":
        return RealtimeGate(roster, dt)
    raise ValueError(f"unknown clock {clock!r}")
