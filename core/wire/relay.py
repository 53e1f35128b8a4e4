"""The ring's own envelopes, typed: a robot's per-tick state and a relayed team-wide message.

Both travel as :mod:`core.wire.codec` envelopes on the sender's own keys (``robot/<id>/state``
and ``robot/<id>/relay``); their bodies are the msgspec structs below, read once, straight from
the bytes, so a receiver drops (and counts) a bad one instead of acting on it:

- state (:class:`StateHead`) ``{"nb": [int], "i": incarnation, "b": State}``: ``nb`` the
  sender's current neighbours (at most two), so a neighbour can tell that it is heard.
- relay (:class:`RelayHead`) ``{"o": origin, "h": hops, "m": signed part[, "g": signature]}``:
  ``hops`` the publications it took so far (0 at the origin); the signed part
  (:func:`signed_part`) is the exact bytes the origin signed, an envelope of the relayed kind
  from the origin with the relay's seq and the body (:class:`SignedBody`) ``{"i": incarnation,
  "b": body[, "t": target]}``; ``target`` set, it is for that neighbour of the origin only and
  nobody forwards it. The signature (:mod:`runtime.signing`; absent in an unsigned run) covers
  everything but the hop count, so forwarders pass the signed part on byte for byte and never
  re-encode it.

A struct writes its fields in their order and leaves an unset optional one out: the bytes are
those of the plain maps with these keys (the wire of :data:`~core.wire.codec.WIRE_VERSION`
1). Unknown keys are refused. :class:`RelayReader` is the receive path of a relay in both
transports (``agent.net.RingNode`` and :class:`core.team.memnet.MemNode`): every check once
per relay, the body read once as its kind's struct with the receiver's
:class:`~core.wire.fields.Ctx`.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Annotated, Any

import msgspec
from msgspec import Meta

from core.wire import codec as wire
from core.wire.budget import CpuBudget
from core.wire.codec import DropReason, WireError
from core.wire.fields import Body, Count, Ctx, RobotId, decode_body
from core.wire.messages import RELAYS, PlanId, State, pack_body, read

RELAY_KIND = "relay"
STATE_KIND = "state"
MAX_INCARNATION_LEN = 64
MEMORY = 128  # relays a reader remembers (a later copy of one is neither checked nor read)

Incarnation = Annotated[str, Meta(min_length=1, max_length=MAX_INCARNATION_LEN)]


class StateHead(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The body of a state envelope: the sender's neighbours, its incarnation, its state."""

    nb: Annotated[tuple[RobotId, ...], Meta(max_length=2)]
    i: Incarnation
    b: msgspec.Raw  # a :class:`~core.wire.team_msgs.State`


class _StateHeadWire(StateHead, frozen=True):
    b: State  # (read along with the header)


class _StateWire(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A whole state envelope as one struct (a good one's fast way: one decode)."""

    v: int
    k: str
    s: int
    n: Count
    b: _StateHeadWire


class RelayHead(msgspec.Struct, frozen=True, forbid_unknown_fields=True, omit_defaults=True):
    """The body of a relay envelope: origin, hops so far, the signed part and its signature."""

    o: RobotId
    h: Count
    m: bytes
    g: bytes | None = None


class SignedBody(msgspec.Struct, frozen=True, forbid_unknown_fields=True, omit_defaults=True):
    """The body of a relay's signed part: the origin's incarnation, the message, its target."""

    i: Incarnation
    b: msgspec.Raw  # the relayed kind's struct
    t: RobotId | None = None


@dataclass(frozen=True, slots=True)
class RelayMessage:
    """A team-wide message, delivered once per (origin, incarnation, seq); ``msg`` is its
    kind's struct, read and checked (``validate``) with the receiver's ``Ctx``."""

    origin: int
    incarnation: str
    seq: int
    hops: int  # publications it took to reach me (1 = straight from the origin)
    kind: str
    msg: Any  # the relayed kind's struct (:data:`core.wire.messages.RELAYS`)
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
    state: State
    neighbours: tuple[int, ...]  # the sender's current neighbours
    received: float  # node clock


_ENC = msgspec.msgpack.Encoder()
_STATE_WIRE = msgspec.msgpack.Decoder(_StateWire)


def _open(rid: int, payload: Any, kind: str, max_bytes: int) -> tuple[int, msgspec.Raw]:
    """``(seq, raw body)`` of a ``kind`` envelope sent by ``rid`` (whose key it came on)."""
    k, sender, seq, raw = wire.open_envelope(payload, max_bytes=max_bytes)
    if sender != rid:
        raise WireError(DropReason.WRONG_SENDER, f"{sender} on robot {rid}'s key")
    if k != kind:
        raise WireError(DropReason.UNKNOWN_KIND, k)
    return seq, raw


# ----------------------------------------------------------------------------------- state


def state_payload(sender: int, seq: int, incarnation: str, neighbours: Sequence[int | None],
                  state: Body) -> bytes:
    """My state envelope; ``None`` and repeated neighbours are left out."""
    nb = tuple(r for r in dict.fromkeys(neighbours) if r is not None)
    head = StateHead(nb, incarnation, msgspec.Raw(pack_body(state)))
    return wire.pack(STATE_KIND, _ENC.encode(head), sender=sender, seq=seq)


def state_body(incarnation: str, neighbours: Sequence[int | None],
               body: dict[str, Any]) -> dict[str, Any]:
    """The body of a state envelope as a plain map (a test's or an attacker's)."""
    nb = [r for r in dict.fromkeys(neighbours) if r is not None]
    return {"nb": nb, "i": incarnation, "b": body}


def parse_state(rid: int, payload: Any, received: float, ctx: Ctx, *,
                max_bytes: int = wire.DEFAULT_MAX_BYTES) -> NeighbourState:
    """A state envelope from neighbour ``rid``, its state read with ``ctx``; raises
    WireError."""
    if isinstance(payload, bytes) and len(payload) <= max_bytes:
        try:
            w = _STATE_WIRE.decode(payload)
        except (msgspec.ValidationError, msgspec.DecodeError, RecursionError):
            pass  # (why: the slow way, below)
        else:
            if w.v == wire.WIRE_VERSION and w.k == STATE_KIND and w.s == rid:
                return NeighbourState(rid, w.b.i, w.n, w.b.b.validate(ctx), w.b.nb, received)
    seq, raw = _open(rid, payload, STATE_KIND, max_bytes)
    head = decode_body(StateHead, raw)
    return NeighbourState(rid, head.i, seq, read(State, head.b, ctx), head.nb, received)


# ----------------------------------------------------------------------------------- relay


def signed_part(origin: int, incarnation: str, seq: int, kind: str,
                body: Body | Mapping[str, Any], target: int | None = None) -> bytes:
    """The bytes an origin signs and every robot forwards unchanged: an envelope of ``kind``
    from ``origin`` with the relay's ``seq``, its body ``{"i": incarnation, "b": body[, "t":
    target]}``. Raises ValueError/TypeError on a body the wire refuses."""
    raw = pack_body(body) if isinstance(body, Body) else wire.encode_body(body)
    inner = SignedBody(incarnation, msgspec.Raw(raw), target)
    return wire.pack(kind, _ENC.encode(inner), sender=origin, seq=seq)


def relay_payload(sender: int, seq: int, origin: int, hops: int, signed: bytes,
                  signature: bytes | None = None) -> bytes:
    """A relay envelope of ``sender``'s: the origin, the hop count so far, the signed part and
    its signature (None: an unsigned run)."""
    head = RelayHead(origin, hops, signed, signature)
    return wire.pack(RELAY_KIND, _ENC.encode(head), sender=sender, seq=seq)


def forward_payload(r: RelayMessage, sender: int, seq: int) -> bytes:
    """Relay ``r`` as I forward it: its signed part and signature as they came, its hop count
    so far (never a told one)."""
    return relay_payload(sender, seq, r.origin, r.hops, r.signed, r.signature)


def relay_body(origin: int, hops: int, signed: bytes,
               signature: bytes | None = None) -> dict[str, Any]:
    """The body of a relay envelope as a plain map (a test's or an attacker's)."""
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


SealCheck = Callable[[int, bytes, Any], None]  # (origin, signed part, signature): raises
BodyCheck = Callable[[int, Any], None]  # (origin, the message read): raises


class RelayReader:
    """Reads the relay envelopes robot ``me`` hears from its neighbours, on a ring of
    ``roster``: :meth:`read` checks the headers, gives ``check`` (an unsigned run: None) the
    origin, the signed part and the signature before the body is read, reads the body
    as its kind's struct of ``table`` with ``ctx`` and gives it to ``vet`` (a shell's own check,
    the world's attestations of an ``O_new``; None: none). Each raises WireError. A message
    told to another robot (my neighbour's other neighbour) is neither checked nor read: it is
    None (``me`` None: every told message is read).

    A copy whose signed part and signature are those of one of the last :data:`MEMORY` relays
    read (the other way round's copy, a resend) is neither checked nor read again: the message
    read then comes back with this copy's hops and neighbour (:attr:`reused` counts them)."""

    def __init__(self, roster: Sequence[int], me: int | None, ctx: Ctx, *,
                 table: Mapping[str, type[Body]] = RELAYS, check: SealCheck | None = None,
                 vet: BodyCheck | None = None, max_bytes: int = wire.DEFAULT_MAX_BYTES,
                 memory: int = MEMORY, budget: CpuBudget | None = None) -> None:
        self.roster, self.me = tuple(roster), me
        self.budget = budget  # CPU per origin (core/wire/budget.py; None: unbounded)
        self._on = frozenset(self.roster)
        self.ctx, self.table, self.check, self.vet = ctx, dict(table), check, vet
        self.max_bytes, self.memory = max_bytes, memory
        self.reused = 0
        self._seen: OrderedDict[tuple[bytes, bytes | None], RelayMessage] = OrderedDict()

    def read(self, rid: int, payload: Any) -> RelayMessage | None:
        """A relay envelope from neighbour ``rid``; raises WireError. The hop count is one
        more than the sender's (the publication that brought it)."""
        _, raw = _open(rid, payload, RELAY_KIND, self.max_bytes)
        head = decode_body(RelayHead, raw)
        if head.h > len(self.roster):
            raise WireError(DropReason.BAD_FIELD, f"hops={head.h} out of range")
        if head.o not in self._on:
            raise WireError(DropReason.BAD_BODY, f"relay origin {head.o}")
        key = (head.m, head.g)
        known = self._seen.get(key)
        if known is None:
            first = self._first(rid, head)
            if first is None:
                return None
            known = self._seen[key] = first
            if len(self._seen) > self.memory:
                self._seen.popitem(last=False)
        else:
            self.reused += 1
            if known.origin != head.o:
                raise WireError(DropReason.BAD_BODY,
                                f"signed by {known.origin}, relayed as {head.o}'s")
            _check_target(known.target, head.o, rid, self._on)
        return replace(known, hops=head.h + 1, via=rid)

    def _first(self, rid: int, head: RelayHead) -> RelayMessage | None:
        kind, sender, seq, raw = wire.open_envelope(head.m, max_bytes=self.max_bytes)
        inner = decode_body(SignedBody, raw)
        _check_target(inner.t, head.o, rid, self._on)
        if inner.t is not None and self.me is not None and inner.t != self.me:
            return None  # (told to my neighbour's other neighbour: nothing of mine)
        if self.check is not None:
            self.check(head.o, head.m, head.g)
        if sender != head.o:
            raise WireError(DropReason.BAD_BODY, f"signed by {sender}, relayed as {head.o}'s")
        tp = self.table.get(kind)
        if tp is None:
            raise WireError(DropReason.UNKNOWN_KIND, kind)
        budget = self.budget
        if budget is None:
            body = read(tp, inner.b, self.ctx)
        else:  # (the origin is proved by now: its signature checked out)
            if not budget.allow(head.o):
                raise WireError(DropReason.CPU_BUDGET, f"robot {head.o}'s relays")
            t0 = budget.cpu()
            try:
                body = read(tp, inner.b, self.ctx)
            finally:
                budget.charge(head.o, budget.cpu() - t0)
        author = getattr(body, "id", None)
        if isinstance(author, PlanId) and author.author != head.o:
            raise WireError(DropReason.NOT_AUTHOR, f"plan {author} relayed by {head.o}")
        if self.vet is not None:
            self.vet(head.o, body)
        return RelayMessage(head.o, inner.i, seq, 0, kind, body, rid, inner.t, head.m, head.g)


def _check_target(target: int | None, origin: int, rid: int, roster: Collection[int]) -> None:
    """A told message names a neighbour of its origin, and only the origin publishes it."""
    if target is not None and (target not in roster or target == origin or origin != rid):
        raise WireError(DropReason.BAD_BODY, "relay target")


def parse_relay(rid: int, payload: Any, ctx: Ctx, *, check: SealCheck | None = None,
                table: Mapping[str, type[Body]] = RELAYS,
                max_bytes: int = wire.DEFAULT_MAX_BYTES) -> RelayMessage:
    """One relay envelope from ``rid`` read as a :class:`RelayReader` of ``ctx.roster`` reads
    it (a told one whoever it is for): a test's or a tool's look. Raises WireError."""
    r = RelayReader(ctx.roster, None, ctx, table=table, check=check,
                    max_bytes=max_bytes).read(rid, payload)
    assert r is not None
    return r
