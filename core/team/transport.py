"""The port a robot's decision core talks through: its two ring links, the relay, the world.

:class:`Transport` is what :class:`core.team.robot.RobotCore` needs of a network; the Zenoh
``agent.net.RingNode`` is one, the in-process :class:`core.team.memnet.MemNode` another. What
a poll hands back (:class:`PollResult`: relays, states, world messages, rewires) is plain
data, the same as ``agent.net``'s: a relay (:class:`~core.wire.relay.RelayMessage`) and a
neighbour's state (:class:`~core.wire.relay.NeighbourState`) hold their message struct, read
once by the transport with its ``Ctx``; the core hands the transport structs, which it encodes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from core.team.membership import RewireEvent
from core.wire.codec import DropCounter, Message
from core.wire.fields import Body
from core.wire.relay import NeighbourState, RelayMessage

__all__ = ["NeighbourState", "PollResult", "RelayMessage", "RewireEvent", "Transport"]


@dataclass(slots=True)
class PollResult:
    """What one poll hands back."""

    relays: list[RelayMessage] = field(default_factory=list)
    states: dict[int, NeighbourState] = field(default_factory=dict)
    world: list[Message] = field(default_factory=list)
    rewires: list[RewireEvent] = field(default_factory=list)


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

    def publish_state(self, state: Body) -> None: ...

    def relay(self, body: Body) -> int: ...

    def tell(self, rid: int, body: Body) -> int: ...

    def resend(self, r: RelayMessage) -> None:
        """Publish another robot's relay ``r`` again as its origin signed it (anti-entropy:
        only a plan's author relays it under its id)."""
        ...

    def send_world(self, body: Body) -> None: ...

    def poll(self, timeout: float = 0.0) -> Any: ...

    def gap(self) -> list[int]: ...

    def hold_losses(self, on: bool) -> None:
        """Lockstep, between ticks (``on``): a neighbour's death seen now takes effect once
        released, after the next tick is taken (:meth:`core.team.membership.Membership.hold`)."""
        ...

    def token_up(self, rid: int) -> bool:
        """Whether robot ``rid``'s liveliness token answers now (the evidence a failure claim
        needs: it is believed only if not)."""
        ...

    def ready(self) -> bool: ...

    def confirmed(self) -> bool: ...

    def link_confirmed(self, rid: int) -> bool: ...
