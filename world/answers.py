"""The robots' answers to the ticks: each robot's held velocity command, the plan it followed
and the newest plan it holds, and the referee of plan agreement (:class:`Divergence`).

Pure state: the world's loop feeds it the commands and plan reports that arrive, the tick gates
(:mod:`world.gate`) read it to decide what a tick still waits for.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.wire.messages import Cmd, PlanId


@dataclass
class Answer:
    """One robot's latest answer. ``doubted``: the plan ids the referee no longer believes
    anyone holds (:class:`world.ledger.Ledger`), shared, so one forged report cannot make a
    robot look as if it held every later plan."""

    w: np.ndarray = field(default_factory=lambda: np.zeros(2))  # held command
    k: int = -1  # the tick it answered
    followed: PlanId | None = None  # the plan it followed for tick ``k``
    heard: set[PlanId] = field(default_factory=set)  # the plans it reported or followed
    doubted: set[PlanId] = field(default_factory=set)

    @property
    def held(self) -> PlanId | None:
        """The newest plan it holds (reported or followed), doubted ones aside."""
        return max((p for p in self.heard if p not in self.doubted), default=None)


class Answers:
    """Every robot's answer; plans named in commands but never reported are not waited for."""

    def __init__(self, roster: list[int], doubted: set[PlanId] | None = None) -> None:
        self.doubted = set() if doubted is None else doubted
        self.of = {r: Answer(doubted=self.doubted) for r in roster}
        self.unreported: set[PlanId] = set()

    def command(self, rid: int, cmd: Cmd, k_now: int) -> None:
        """A live robot's command; kept unless it answers a future or an older tick."""
        a = self.of[rid]
        if k_now >= cmd.k >= a.k:
            a.w, a.k, a.followed = cmd.w, cmd.k, cmd.plan
            self.holds(rid, cmd.plan)

    def holds(self, rid: int, pid: PlanId | None) -> None:
        """``rid`` holds ``pid`` (a report, or a command naming it)."""
        if pid is not None:
            self.of[rid].heard.add(pid)

    def stop(self, rid: int) -> None:
        """A robot that left: its held command is zero from now on."""
        self.of[rid].w = np.zeros(2)

    def commands(self, ring: list[int]) -> np.ndarray:
        """The held commands ``(len(ring), 2)`` in ring order."""
        return np.array([self.of[r].w for r in ring]).reshape(-1, 2)

    def waiting(self, ring: list[int], k: int) -> list[int]:
        """The robots of ``ring`` that have not answered tick ``k``."""
        return [r for r in ring if self.of[r].k < k]

    def behind(self, ring: list[int], pid: PlanId) -> list[int]:
        """The robots of ``ring`` that do not hold ``pid`` yet."""
        return [r for r in ring if (h := self.of[r].held) is None or h < pid]

    def newest_named(self, live: list[int], reported: PlanId | None) -> PlanId | None:
        """The newest plan id reported, or named in a live robot's command."""
        ids = [self.of[r].followed for r in live
               if self.of[r].followed is not None and self.of[r].followed not in self.unreported]
        if reported is not None:
            ids.append(reported)
        return max(ids, default=None)

    def followed(self, ring: list[int], k: int) -> list[PlanId]:
        """The plans the robots of ``ring`` that answered tick ``k`` followed."""
        return [a.followed for r in ring if (a := self.of[r]).k == k and a.followed is not None]


@dataclass
class Divergence:
    """Ticks in which live robots followed different plans.

    ``effective``: some robot still followed an older plan after the newest one's switch time
    (the trajectories really differ then; before it they coincide).
    """

    ticks: int = 0
    effective_ticks: int = 0
    longest_ticks: int = 0
    run: int = 0

    def tick(self, t: float, followed: list[PlanId], switch_of: dict) -> None:
        """One tick at mission time ``t``; ``switch_of`` maps a reported plan id to the
        object holding its ``t_switch`` (the ledger's records)."""
        if len(set(followed)) <= 1:
            self.run = 0
            return
        self.ticks += 1
        rec = switch_of.get(max(followed))
        if rec is not None and t >= rec.t_switch - 1e-9:
            self.effective_ticks += 1
            self.run += 1
            self.longest_ticks = max(self.longest_ticks, self.run)
        else:
            self.run = 0

    def summary(self, dt: float) -> dict[str, float]:
        return {"time_s": self.ticks * dt, "effective_s": self.effective_ticks * dt,
                "longest_s": self.longest_ticks * dt}
