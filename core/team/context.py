"""What every part of a team member shares: the scenario, the transport, the clock, the
counters, the event sink, the wire context, and the last tick taken (set by the member only)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from core.model.config import Scenario
from core.team.clock import Lockstep, Realtime
from core.team.stats import RobotStats
from core.team.transport import Transport
from core.wire import messages as msg


class LastTick:
    """The last tick a robot took: its count ``k`` (-1: none yet) and mission time ``t``."""

    def __init__(self) -> None:
        self.t: float | None = None
        self.k = -1

    def take(self, k: int, t: float) -> None:
        self.k, self.t = k, t


@dataclass(frozen=True)
class MemberContext:
    """The surroundings of robot ``net.me``'s team parts (each reads them, none replaces them)."""

    scen: Scenario
    net: Transport
    clock: Lockstep | Realtime
    stats: RobotStats
    event: Callable[..., None]
    wire: msg.Ctx  # what a message may hold (roster, plan limits)
    tick: LastTick

    @property
    def me(self) -> int:
        return self.net.me
