"""The robot's clock as a strategy: one object per clock instead of ``if lockstep`` branches.

- :class:`Lockstep`: the world waits for every answer, so a robot waits for its neighbours'
  states of the same tick and for the round's bids, ends a round when it takes the boundary
  tick and grows one tick's share of the round's iterations after each answer: the outcome
  does not depend on scheduling. Every wait is closed by a message (a state, a bid, a plan) or
  by a death the ring sees; the wall-clock waits of :class:`RobotConfig` are failsafes only
  (a frozen robot), each firing counted.
- :class:`Realtime`: the world ticks every ``dt`` of wall time; nobody waits. The round's end,
  the state and the tree's growth wait for the tree's window at the end of the tick period
  (:class:`core.team.pacing.TickPhase`), the tree grows on a CPU credit
  (:func:`core.team.pacing.grow_share`, scaled by :class:`core.team.pacing.Yield`).

Time sources are injected (:class:`SystemTime`, or :class:`VirtualTime` for an in-process team)
so that every wait and deadline is on one clock the caller controls.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

from core.model.config import Scenario
from core.planner.rounds import RoundPlanner
from core.team.pacing import CPU_SHARE, GROW_FRACTION, TickPhase, Yield, grow_share, usable_cores

BID_WAIT_ROUNDS = 0.25  # realtime: the holder waits this many rounds for the bids
CPU_CLOCK = time.thread_time  # a CPU budget is real CPU time, even on a virtual clock
BUNDLE_WAIT = 0.5  # realtime: of the bid wait, a robot's wait for the bids behind it


class TimeSource(Protocol):
    """Where a robot reads the time: wall (monotonic) and the CPU time of its thread."""

    def monotonic(self) -> float: ...

    def thread_time(self) -> float: ...


class SystemTime:
    """The process's own clocks."""

    monotonic = staticmethod(time.monotonic)
    thread_time = staticmethod(time.thread_time)


class VirtualTime:
    """A clock the caller advances (an in-process team): wall and CPU time are the same."""

    def __init__(self, now: float = 0.0) -> None:
        self.now = now

    def monotonic(self) -> float:
        return self.now

    def thread_time(self) -> float:
        return self.now

    def advance_to(self, t: float) -> None:
        self.now = max(self.now, t)


@dataclass
class RobotConfig:
    """Run-time knobs of one robot (the scenario holds the rest)."""

    clock: str = "lockstep"  # "lockstep" | "realtime"
    # lockstep failsafes (wall s; each closes a wait a message closes in a healthy team, and
    # each firing is counted in RobotStats.failsafes: docs/protocol.md, "Clocks")
    state_wait: float = 2.0  # for my neighbours' states of this tick
    bundle_wait: float = 2.0  # for the bids of the robot behind me
    bid_wait: float = 4.0  # (the token holder) for a round's bids
    winner_wait: float = 4.0  # (the token holder) for the winner's τ_new
    switch_lead: float = 0.0  # extra time (s) added to the measured lead of a switch
    grow_fraction: float = GROW_FRACTION  # realtime: most of a tick the tree may grow for
    cpu_share: float = CPU_SHARE  # realtime: share f of the machine the team's trees may use
    cores: int | None = None  # realtime: cores the team shares (default: this process's)
    idle_timeout: float = 60.0  # s without any tick once the mission runs: the world is gone
    parent_pid: int | None = None  # exit when this process is gone
    die_on_win: bool = False  # fault injection: SIGKILL myself when announced a round's winner


class Clock:
    """What both clocks share: the scenario's times and the switch lead."""

    lockstep: bool
    relays_first: bool  # handle a batch's relays before the world's messages

    def __init__(self, scen: Scenario, cfg: RobotConfig, source: TimeSource) -> None:
        self.scen, self.cfg, self.time = scen, cfg, source
        self.dt = scen.world.dt
        self.grow_start = self.grow_deadline = -math.inf  # realtime: grow from, until
        self.round_at: float | None = None  # realtime: mission time of a round still to do
        self.state_k: int | None = None  # realtime: the answered tick whose state is to go

    @property
    def backoffs(self) -> int:
        """Ticks after which the tree gave way (realtime)."""
        return 0

    def defer(self, t: float, k: int) -> None:
        """Tick ``k`` at ``t`` is answered: what of it waits for the tree's window."""

    def window_work(self, now: float) -> bool:
        """Whether the tree's window is open with a state or a round still to do in it."""
        return False

    def now(self) -> float:
        return self.time.monotonic()

    def state_wait(self) -> float:
        """How long a robot waits for its neighbours' states of a tick (s, wall)."""
        raise NotImplementedError

    def bundle_wait(self) -> float:
        """How long a robot holds its bid for the bids of the robot behind it (s, wall)."""
        raise NotImplementedError

    def bid_wait(self) -> float:
        """How long the token holder waits for a round's bids (s, wall)."""
        raise NotImplementedError

    def winner_wait(self) -> float:
        """How long the token holder waits for the winner's τ_new before it answers (s)."""
        raise NotImplementedError

    def lead(self, latencies: list[float]) -> float:
        """Time (s) from a commit to its switch that lets every robot hold the plan first."""
        round_s = self.scen.planner.round
        return min(self.measured_lead(latencies), round_s) + self.cfg.switch_lead

    def measured_lead(self, latencies: list[float]) -> float:
        raise NotImplementedError

    @contextlib.contextmanager
    def on_tree_credit(self) -> Iterator[None]:
        """Planning work done outside the tree's growth (realtime: paid from its credit)."""
        yield

    def take_state(self) -> int | None:
        """The answered tick whose state is to go now (realtime), once (None: none)."""
        k, self.state_k = self.state_k, None
        return k

    def take_round(self) -> float | None:
        """The mission time of a round still to do (realtime), once, if the tree's window is
        still open for it (None: none, or not now)."""
        if self.round_at is None or self.now() >= self.grow_deadline:
            return None
        t, self.round_at = self.round_at, None
        return t


class Lockstep(Clock):
    """The world waits for every answer: wait for neighbours and bids, grow by quota.

    The quota is one tick's share of the round's budget (``[planner] budget``): of its
    ``iterations_per_round`` (deterministic: the tree does not depend on timing), or of
    ``round`` s of this robot's own CPU time (the paper's budget: the thread's CPU clock,
    :data:`CPU_CLOCK`, whatever time source the robot's waits use; mission time dilates)."""

    lockstep = True
    relays_first = True  # (as it always was, so the outcome does not depend on batching)

    def __init__(self, scen: Scenario, cfg: RobotConfig, source: TimeSource) -> None:
        super().__init__(scen, cfg, source)
        self.quota = 0  # chunks to grow before the next tick
        p = scen.planner
        self.cpu_share = (p.round / max(1, round(p.round / self.dt))
                          if p.budget == "cpu" else None)  # CPU s per tick

    def state_wait(self) -> float:
        return self.cfg.state_wait

    def bundle_wait(self) -> float:
        return self.cfg.bundle_wait

    def bid_wait(self) -> float:
        return self.cfg.bid_wait

    def winner_wait(self) -> float:
        return self.cfg.winner_wait

    def measured_lead(self, latencies: list[float]) -> float:
        return 2 * self.dt  # the world holds a switch tick until every robot has the plan

    def observe(self, k: int, late: int, now: float) -> None:
        """A tick arrived (nothing to pace)."""

    def answered(self, k: int, now: float, team: int) -> None:
        """Tick ``k`` is answered: one chunk of the round's budget before the next tick."""
        self.quota = 1

    def can_grow(self, now: float) -> bool:
        return self.quota > 0

    def grow(self, rounds: RoundPlanner) -> int:
        self.quota = 0
        if self.cpu_share is not None:
            return rounds.grow_for(CPU_CLOCK() + self.cpu_share, clock=CPU_CLOCK)
        return rounds.grow_chunk()

    def round_end_growth(self, rounds: RoundPlanner) -> int:
        """What is left of the round's iterations, grown before the round ends (a CPU budget
        was spent tick by tick)."""
        return 0 if self.cpu_share is not None else rounds.grow_rest()


class Realtime(Clock):
    """Ticks at wall speed: the round's end, the state and the growth go in the tree's window."""

    lockstep = False
    relays_first = False  # a tick's answer cannot wait; the relays that came with it can

    def __init__(self, scen: Scenario, cfg: RobotConfig, source: TimeSource) -> None:
        super().__init__(scen, cfg, source)
        self.cores = cfg.cores or usable_cores()
        self.credit = 0.0  # CPU s of growth left (< 0: overrun, paid back)
        self.yield_ = Yield(scen.world.dt / scen.planner.round)
        self.phase = TickPhase(scen.world.dt, fraction=cfg.grow_fraction)

    @property
    def backoffs(self) -> int:
        return self.yield_.backoffs

    def defer(self, t: float, k: int) -> None:
        """The round's end, the next root (and the bids) and the state wait for the window."""
        self.round_at, self.state_k = t, k

    def state_wait(self) -> float:
        return 0.0

    def bundle_wait(self) -> float:
        return BUNDLE_WAIT * self.bid_wait()

    def bid_wait(self) -> float:
        return BID_WAIT_ROUNDS * self.scen.planner.round

    def winner_wait(self) -> float:
        return 0.0  # (nobody answers later for a winner: only a lockstep holder waits)

    def measured_lead(self, latencies: list[float]) -> float:
        if latencies:
            return max(2 * self.dt, 3 * max(latencies))
        return max(2 * self.dt, 0.5 * self.scen.planner.round)

    def observe(self, k: int, late: int, now: float) -> None:
        self.yield_.tick(late)
        self.phase.observe(k, now)

    def share(self, team: int) -> float:
        """The share of a tick my tree grows for, with the live team on the cores."""
        return grow_share(self.cfg.grow_fraction, self.cfg.cpu_share, self.cores, team)

    def answered(self, k: int, now: float, team: int) -> None:
        """This tick's share, less what earlier growth overran it by (on average the tree
        takes exactly its share), in the window before the next tick is due."""
        share = self.share(team) * self.yield_.scale * self.dt
        self.credit = min(share, self.credit + share)
        self.grow_start, self.grow_deadline = self.phase.grow_window(k, now)

    def can_grow(self, now: float) -> bool:
        return self.credit > 0 and self.grow_start <= now < self.grow_deadline

    def window_work(self, now: float) -> bool:
        return now >= self.grow_start and (
            self.state_k is not None
            or (self.round_at is not None and now < self.grow_deadline))

    def grow(self, rounds: RoundPlanner) -> int:
        """My CPU credit (time preempted is not the tree's), within my window of the tick."""
        src = self.time
        cpu = src.thread_time()
        done = rounds.grow_for(cpu + self.credit, clock=src.thread_time,
                               until=self.grow_deadline, wall=src.monotonic)
        self.credit -= src.thread_time() - cpu
        self.grow_deadline = -math.inf
        return done

    def round_end_growth(self, rounds: RoundPlanner) -> int:
        return 0

    @contextlib.contextmanager
    def on_tree_credit(self) -> Iterator[None]:
        cpu = self.time.thread_time()
        try:
            yield
        finally:
            self.credit -= self.time.thread_time() - cpu


def make_clock(scen: Scenario, cfg: RobotConfig, source: TimeSource | None = None
               ) -> Lockstep | Realtime:
    """The strategy for ``cfg.clock``."""
    cls = {"lockstep": Lockstep, "realtime": Realtime}.get(cfg.clock)
    if cls is None:
        raise ValueError(f"unknown clock {cfg.clock!r}")
    return cls(scen, cfg, source or SystemTime())
