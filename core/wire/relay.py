"""The ring's own envelopes: a robot's per-tick state and a relayed team-wide message.

Both travel as :mod:`core.wire.codec` envelopes on the sender's own keys (``robot/<id>/state``
and ``robot/<id>/relay``); this module fixes their bodies and checks them, so a receiver drops
(and counts) a bad one instead of acting on it:

- state ``{"nb": [int], "i": incarnation, "b": body}``: ``nb`` the sender's current neighbours
  (at most two), so a neighbour can tell that it is heard.
- relay ``{"o": origin, "h": hops, "m": signed part[, "g": signature]}``: ``hops`` the
  publications it took so far (0 at the origin); the signed part (:func:`signed_part`) is the
  exact bytes the origin signed, an envelope of the relayed kind from the origin with the
  relay's seq and the body ``{"i": incarnation, "b": body[, "t": target]}``; ``target`` set,
  it is for that neighbour of the origin only and nobody forwards it. The signature
  (:mod:`runtime.signing`; absent in an unsigned run) covers everything but the hop count, so
  forwarders pass the signed part on byte for byte and never re-encode it.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from typing import Any

import msgspec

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
    signed: bytes = b""  # the signed part as it came (forwarded unchanged)
    signature: bytes | None = None  # the origin's signature of it (None: an unsigned run)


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


def signed_part(origin: int, incarnation: str, seq: int, kind: str, body: dict[str, Any],
                target: int | None = None) -> bytes:
    """The bytes an origin signs and every robot forwards unchanged: an envelope of ``kind``
    from ``origin`` with the relay's ``seq``, its body ``{"i": incarnation, "b": body[, "t":
    target]}``. Raises ValueError/TypeError on a body the wire refuses."""
    inner: dict[str, Any] = {"i": incarnation, "b": body}
    if target is not None:
        inner["t"] = target
    return wire.encode(kind, inner, sender=origin, seq=seq)


def relay_body(origin: int, hops: int, signed: bytes,
               signature: bytes | None = None) -> dict[str, Any]:
    """The body of a relay envelope: the origin, the hop count so far, the signed part and its
    signature (None: an unsigned run)."""
    head: dict[str, Any] = {"o": origin, "h": hops, "m": signed}
    if signature is not None:
        head["g"] = signature
    return head


class _SignedOnly(msgspec.Struct):
    """Of a relay body, the signed part alone (the rest is skipped, not read)."""

    m: bytes


_SIGNED_ONLY = msgspec.msgpack.Decoder(_SignedOnly)


def peek_kind(payload: Any, kinds: Collection[str], *,
              max_bytes: int = wire.DEFAULT_MAX_BYTES) -> str | None:
    """The relayed kind of a relay envelope if it is one of ``kinds``, else None (never
    raises): a cheap look at the two headers before anything is checked, for the rate limit of
    a sender's relays of that kind (nothing in the bodies is read)."""
    try:
        kind, _, _, raw = wire.open_envelope(payload, max_bytes=max_bytes)
        if kind != RELAY_KIND:
            return None
        inner, _, _, _ = wire.open_envelope(_SIGNED_ONLY.decode(raw).m, max_bytes=max_bytes)
    except (WireError, msgspec.DecodeError, msgspec.ValidationError, RecursionError):
        return None
    return inner if inner in kinds else None


def forward_body(r: RelayMessage) -> dict[str, Any]:
    """The body with which I forward relay ``r``: its signed part and signature as they came,
    its hop count so far (never a told one)."""
    return relay_body(r.origin, r.hops, r.signed, r.signature)


SealCheck = Callable[[int, bytes, Any], None]  # (origin, signed part, signature): raises


def parse_relay(rid: int, msg: Message, roster: Sequence[int], *,
                check: SealCheck | None = None,
                max_bytes: int = wire.DEFAULT_MAX_BYTES) -> RelayMessage:
    """Validate a relay envelope from neighbour ``rid`` of a ring of ``roster``; raises
    WireError. ``check`` (an unsigned run: None) is given the origin, the signed part and the
    signature before the signed part is read. The hop count is one more than the sender's (the
    publication that brought it)."""
    check_sender(rid, msg, RELAY_KIND)
    b = msg.body
    origin = wire.int_field(wire.require(b, "o"), name="origin")
    hops = wire.int_field(wire.require(b, "h"), lo=0, hi=len(roster), name="hops")
    signed = wire.require(b, "m")
    if origin not in roster or not isinstance(signed, bytes):
        raise WireError(DropReason.BAD_BODY, "relay origin/signed part")
    signature = b.get("g")
    if check is not None:
        check(origin, signed, signature)
    inner = wire.decode(signed, max_bytes=max_bytes)
    if inner.sender != origin:
        raise WireError(DropReason.BAD_BODY, f"signed by {inner.sender}, relayed as {origin}'s")
    ib = inner.body
    inc = wire.str_field(wire.require(ib, "i"), max_len=MAX_INCARNATION_LEN, name="incarnation")
    body = wire.require(ib, "b")
    target = ib.get("t")
    if target is not None and (not wire.is_int(target) or target not in roster
                               or target == origin or origin != rid):
        raise WireError(DropReason.BAD_BODY, "relay target")
    if not isinstance(body, dict):
        raise WireError(DropReason.BAD_BODY, "relay body")
    return RelayMessage(origin, inc, inner.seq, hops + 1, inner.kind, body, rid, target,
                        signed, signature)
