"""The messages of a distributed run: the table of kinds per channel and the typed reader.

The structs are declared in :mod:`core.wire.world_msgs` and :mod:`core.wire.team_msgs`, their
field types in :mod:`core.wire.fields`. Reading is two passes (types and ranges, then
``validate(ctx)`` against the run); either raises :class:`~core.wire.codec.WireError`, and the
receiver drops and counts the message. The format is told in docs/protocol.md ("The wire",
"Messages").
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeVar

import msgspec
import numpy as np

from core.wire import codec
from core.wire.codec import DropReason, Message, WireError
from core.wire.fields import (
    MAX_OBSTACLES,
    MAX_VERTICES,
    Body,
    Ctx,
    PlanId,
    PlanLimits,
    decode_body,
)
from core.wire.team_msgs import (
    FAILURE_CAUSES,
    PLAN_REASONS,
    Bid,
    BidBundle,
    Failure,
    ObstaclesMsg,
    PlanMsg,
    State,
    Winner,
)
from core.wire.world_msgs import (
    MAX_EVENT_FIELDS,
    Bye,
    Cmd,
    Event,
    Exit,
    Hello,
    PlanReport,
    Rewire,
    Start,
    Stop,
    Tick,
)

__all__ = [
    "FAILURE_CAUSES", "MAX_EVENT_FIELDS", "MAX_OBSTACLES", "MAX_VERTICES", "PLAN_REASONS",
    "Bid", "BidBundle", "Body", "Bye", "Cmd", "Ctx", "Event", "Exit", "Failure", "Hello",
    "ObstaclesMsg", "PlanId", "PlanLimits", "PlanMsg", "PlanReport", "Rewire", "Start", "State",
    "Stop", "Tick", "Winner"]

WORLD = -1  # the sender id of the world
# A plan of MAX_SEGMENTS segments in n = 4 dimensions is ~400 kB: allow it with headroom.
PLAN_MAX_BYTES = 2 * 1024 * 1024


def _table(*types: type[Body]) -> dict[str, type[Body]]:
    table = {tp.KIND: tp for tp in types}
    if len(table) != len(types):
        raise ValueError("two messages of one kind on one channel")
    return table


#: kind -> struct, per channel (a kind is unique on its channel: ``plan`` is a report to the
#: world and a relay among robots).
TO_ROBOT = _table(Start, Tick, Stop, Exit)
TO_WORLD = _table(Hello, Cmd, PlanReport, Event, Bye)
RELAYS = _table(PlanMsg, BidBundle, Winner, ObstaclesMsg, Failure)

# kinds
START, TICK, STOP, EXIT = Start.KIND, Tick.KIND, Stop.KIND, Exit.KIND
HELLO, CMD, PLAN_REPORT, EVENT, BYE = Hello.KIND, Cmd.KIND, PlanReport.KIND, Event.KIND, Bye.KIND
PLAN, BIDS, WINNER = PlanMsg.KIND, BidBundle.KIND, Winner.KIND
OBSTACLES, FAILURE = ObstaclesMsg.KIND, Failure.KIND
RELAY_KINDS = tuple(RELAYS)

B = TypeVar("B", bound=Body)


def read(tp: type[B], data: Any, ctx: Ctx) -> B:
    """A body (msgpack bytes or a plain decoded body) as a checked ``tp``; raises WireError."""
    return decode_body(tp, data).validate(ctx)


def read_kind(table: Mapping[str, type[Body]], kind: str, data: Any, ctx: Ctx) -> Body:
    """The body of a ``kind`` message on a channel (``table``); raises WireError."""
    tp = table.get(kind)
    if tp is None:
        raise WireError(DropReason.UNKNOWN_KIND, kind)
    return read(tp, data, ctx)


def decode(payload: Any, table: Mapping[str, type[Body]], ctx: Ctx, *,
           max_bytes: int = codec.DEFAULT_MAX_BYTES) -> Message:
    """One envelope whose body is read straight from its bytes as its kind's checked struct;
    raises :class:`WireError` like :func:`core.wire.codec.decode`."""
    kind, sender, seq, raw = codec.open_envelope(payload, max_bytes=max_bytes)
    return Message(kind, sender, seq, read_kind(table, kind, raw, ctx))


def _wire_form(obj: Any) -> Any:
    """The body encoder's fallback: numpy values as ``Body.to_body`` has them."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return codec.encode_default(obj)  # (numpy scalars)


_BODY = msgspec.msgpack.Encoder(enc_hook=_wire_form)
#: bodies holding a plan or obstacles (dataclasses msgspec would write field by field): these
#: go by their plain form (their bulk, a plan's arrays, is bytes already)
_MODEL_VALUES = (PlanMsg, PlanReport, Tick, ObstaclesMsg)


def pack_body(body: Body) -> bytes:
    """The bytes of ``body`` as an envelope's: those of ``codec.encode_body(body.to_body())``,
    most of them encoded straight from the struct (no walk of a plain tree). Its values are
    not checked here: every receiver reads every field against its declared range (a NaN is
    dropped there, as ``nonfinite``)."""
    if isinstance(body, _MODEL_VALUES) and not (type(body) is Tick and body.obs is None):
        return codec.encode_body(body.to_body())  # (a tick without obstacles: most of them)
    return _BODY.encode(body)


def encode(body: Body, *, sender: int, seq: int) -> bytes:
    """One envelope of ``body`` under its kind."""
    return codec.pack(body.KIND, pack_body(body), sender=sender, seq=seq)
