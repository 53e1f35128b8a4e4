"""The port a robot's decision core talks through: its two ring links, the relay, the world.

:class:`Transport` is what :class:`core.team.robot.RobotCore` needs of a network; the Zenoh
``agent.net.RingNode`` is one, the in-process :class:`core.team.memnet.MemNet` another. What
a poll hands back (:class:`PollResult` and its items) is plain data, with the names and
fields of ``agent.net``'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from core.wire.codec import DropCounter, Message


@dataclass(frozen=True, slots=True)
class RelayMessage:
    """A team-wide message (or one told to a neighbour only: ``target``)."""

    origin: int
    incarnation: str
    seq: int
    hops: int  # publications it took to reach me (1 = straight from the origin)
    kind: str
    body: dict[str, Any]
    via: int  # the neighbour it came from
    target: int | None = None


@dataclass(frozen=True, slots=True)
class NeighbourState:
    """The latest state message of one neighbour."""

    robot: int
    incarnation: str
    seq: int
    body: dict[str, Any]
    neighbours: tuple[int, ...]  # the sender's current neighbours
    received: float


@dataclass(frozen=True, slots=True)
class RewireEvent:
    """One change of neighbours."""

    cause: str  # "delete" | "missing" | "rejoin"
    robot: int
    old: tuple[int | None, int | None]
    new: tuple[int | None, int | None]
    seen_at: float
    done_at: float
    added: tuple[int, ...]

    @property
    def latency(self) -> float:
        return self.done_at - self.seen_at


@dataclass(slots=True)
class PollResult:
    """What one poll hands back."""

    relays: list[Any] = field(default_factory=list)
    states: dict[int, Any] = field(default_factory=dict)
    world: list[Message] = field(default_factory=list)
    rewires: list[Any] = field(default_factory=list)


class Transport(Protocol):
    """A robot's network: see the module docstring."""

    me: int
    roster: list[int] | tuple[int, ...]
    incarnation: str
    drops: DropCounter

    @property
    def neighbours(self) -> tuple[int | None, int | None]: ...

    @property
    def prev(self) -> int | None: ...

    def publish_state(self, body: dict[str, Any]) -> None: ...

    def relay(self, kind: str, body: dict[str, Any]) -> int: ...

    def tell(self, rid: int, kind: str, body: dict[str, Any]) -> int: ...

    def send_world(self, kind: str, body: dict[str, Any]) -> None: ...

    def poll(self, timeout: float = 0.0) -> Any: ...

    def gap(self) -> list[int]: ...

    def ready(self) -> bool: ...

    def confirmed(self) -> bool: ...

    def link_confirmed(self, rid: int) -> bool: ...
