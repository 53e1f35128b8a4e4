"""The ring's own envelopes: a robot's per-tick state and a relayed team-wide message.

Both travel as :mod:`core.wire.codec` envelopes on the sender's own keys (``robot/<id>/state``
and ``robot/<id>/relay``); this module fixes their bodies and checks them, so a receiver drops
(and counts) a bad one instead of acting on it:

- state ``{"nb": [int], "i": incarnation, "b": body}``: ``nb`` the sender's current neighbours
  (at most two), so a neighbour can tell that it is heard.
- relay ``{"o": origin, "i": incarnation, "q": seq, "h": hops, "k": kind, "b": body[, "t":
  target]}``: ``hops`` the publications it took so far (0 at the origin); ``target`` set, it is
  for that neighbour of the origin only and nobody forwards it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from core.wire import codec as wire
from core.wire.codec import DropReason, Message, WireError

RELAY_KIND = "relay"
STATE_KIND = "state"
MAX_INCARNATION_LEN = 64


@dataclass(frozen=True, slots=True)
class RelayMessage:
    """A team-wide message, delivered once per (origin, incarnation, seq)."""

    origin: int
    incarnation: str
    seq: int
    hops: int  # publications it took to reach me (1 = straight from the origin)
    kind: str
    body: dict[str, Any]
    via: int  # the neighbour it came from
    target: int | None = None  # None: every robot; else that neighbour of the sender only


@dataclass(frozen=True, slots=True)
class NeighbourState:
    """The latest state message of one neighbour."""

    robot: int
    incarnation: str
    seq: int
    body: dict[str, Any]
    neighbours: tuple[int, ...]  # the sender's current neighbours
    received: float  # node clock


def check_sender(rid: int, msg: Message, kind: str) -> None:
    """Raise WireError unless ``msg`` is a ``kind`` envelope sent by ``rid`` (whose key it came
    on)."""
    if msg.sender != rid:
        raise WireError(DropReason.WRONG_SENDER, f"{msg.sender} on robot {rid}'s key")
    if msg.kind != kind:
        raise WireError(DropReason.UNKNOWN_KIND, msg.kind)


def state_body(incarnation: str, neighbours: Sequence[int | None],
               body: dict[str, Any]) -> dict[str, Any]:
    """The body of my state message; ``None`` and repeated neighbours are left out."""
    nb = [r for r in dict.fromkeys(neighbours) if r is not None]
    return {"nb": nb, "i": incarnation, "b": body}


def parse_state(rid: int, msg: Message, received: float) -> NeighbourState:
    """Validate a state envelope from neighbour ``rid``; raises WireError."""
    check_sender(rid, msg, STATE_KIND)
    nb = wire.require(msg.body, "nb")
    inc = wire.str_field(wire.require(msg.body, "i"), max_len=MAX_INCARNATION_LEN,
                         name="incarnation")
    body = wire.require(msg.body, "b")
    if not isinstance(nb, list) or len(nb) > 2 or not all(map(wire.is_int, nb)):
        raise WireError(DropReason.BAD_BODY, "state nb")
    if not isinstance(body, dict):
        raise WireError(DropReason.BAD_BODY, "state body")
    return NeighbourState(rid, inc, msg.seq, body, tuple(nb), received)


def relay_body(origin: int, incarnation: str, seq: int, hops: int, kind: str,
               body: dict[str, Any], target: int | None = None) -> dict[str, Any]:
    """The body of a relay envelope; raises WireError on a bad ``kind``."""
    wire.str_field(kind, max_len=wire.MAX_KIND_LEN, name="kind")
    head = {"o": origin, "i": incarnation, "q": seq, "h": hops, "k": kind, "b": body}
    if target is not None:
        head["t"] = target
    return head


def forward_body(r: RelayMessage) -> dict[str, Any]:
    """The body with which I forward relay ``r`` (its hop count so far; never a told one)."""
    return relay_body(r.origin, r.incarnation, r.seq, r.hops, r.kind, r.body)


def parse_relay(rid: int, msg: Message, roster: Sequence[int]) -> RelayMessage:
    """Validate a relay envelope from neighbour ``rid`` of a ring of ``roster``; raises
    WireError. The hop count is one more than the sender's (the publication that brought it)."""
    check_sender(rid, msg, RELAY_KIND)
    b = msg.body
    origin = wire.int_field(wire.require(b, "o"), name="origin")
    inc = wire.str_field(wire.require(b, "i"), max_len=MAX_INCARNATION_LEN, name="incarnation")
    seq = wire.int_field(wire.require(b, "q"), lo=0, hi=wire.MAX_COUNT, name="relay seq")
    hops = wire.int_field(wire.require(b, "h"), lo=0, hi=len(roster), name="hops")
    kind = wire.str_field(wire.require(b, "k"), max_len=wire.MAX_KIND_LEN, name="kind")
    body = wire.require(b, "b")
    target = b.get("t")
    if target is not None and (not wire.is_int(target) or target not in roster
                               or target == origin or origin != rid):
        raise WireError(DropReason.BAD_BODY, "relay target")
    if origin not in roster or not isinstance(body, dict):
        raise WireError(DropReason.BAD_BODY, "relay origin/body")
    return RelayMessage(origin, inc, seq, hops + 1, kind, body, rid, target)
