"""The messages of a distributed run: one struct per message, the table of kinds, the typed reader.

Each message is one :mod:`core.wire.codec` envelope (msgpack, version, kind, sender, seq, body)
whose body is the struct its kind names in a table: :data:`TO_ROBOT` (the world to robot ``i``
on ``world/to/<i>``, sender :data:`WORLD`), :data:`TO_WORLD` (robot ``i`` to the world on
``world/from/<i>``) and :data:`RELAYS` (team-wide relays, ``RingNode.relay(kind, body)``; the
bids go by convergecast, ``RingNode.tell``). A robot's per-tick :class:`State` travels to its two
neighbours inside the ring's state header. The structs are declared in
:mod:`core.wire.world_msgs` and :mod:`core.wire.team_msgs`, their field types in
:mod:`core.wire.fields`.

Reading a body is two passes: the struct's types and ranges (msgspec), then ``validate(ctx)``
against the run (roster, plan limits, digests). Either raises
:class:`~core.wire.codec.WireError`; the receiver then drops the message and counts it, so a bad
message never crashes a process and never changes a plan. The format lives in the core, below
both processes, so the world reads it without importing robot code.

``PlanId = [epoch, seq, author]``, ordered lexicographically: the epoch rises when the token is
regenerated, ``seq`` with every commit in an epoch, and the author breaks ties. An obstacle is
``{"id": int, "circle": [x, y, r]}`` or ``{"id": int, "polygon": [[x, y], ...]}``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np

from core.model.geometry import Obstacle
from core.model.trajectory import Plan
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


def encode(body: Body, *, sender: int, seq: int) -> bytes:
    """One envelope of ``body`` under its kind."""
    return codec.encode(body.KIND, body.to_body(), sender=sender, seq=seq)


# ---------------------------------------------------------------------------------------------
# transitional: callers convert after the redesign merge
#
# Today's names for the robot, the world and the ring node: builders return plain dicts (the
# bodies those callers hand to ``RingNode`` and ``codec.encode``), parsers read plain dicts
# (``Message.body`` of :func:`core.wire.codec.decode`) into the structs above.


_ANY_RUN = Ctx(())  # (for the messages whose checks need no roster)


def plan_body(pid: PlanId, plan: Plan, *, base: PlanId | None, t_switch: float,
              reason: str) -> dict[str, Any]:
    if reason not in PLAN_REASONS:
        raise ValueError(f"reason {reason!r}")
    return PlanMsg(pid, plan.digest(), base, float(t_switch), plan.cost(), reason,
                   plan).to_body()


def parse_plan_msg(body: Any, roster: Sequence[int], limits: PlanLimits) -> PlanMsg:
    return read(PlanMsg, body, Ctx(roster, limits))


def plan_report_body(pid: PlanId, plan: Plan, *, t_switch: float, at: float,
                     hops: int) -> dict[str, Any]:
    return PlanReport(pid, plan, float(t_switch), float(at), int(hops), plan.digest()).to_body()


def parse_plan_report(body: Any, roster: Sequence[int], limits: PlanLimits,
                      known: Callable[[PlanId], Plan | None] | None = None) -> PlanReport:
    return read(PlanReport, body, Ctx(roster, limits, known))


def tick_body(k: int, t: float, p: np.ndarray, obs: Sequence[Obstacle] | None,
              late: int = 0) -> dict[str, Any]:
    return Tick(int(k), float(t), np.asarray(p, float), None if obs is None else tuple(obs),
                int(late)).to_body()


def parse_tick(body: Any) -> Tick:
    return read(Tick, body, _ANY_RUN)


def start_body(holder: int, roster: Sequence[int]) -> dict[str, Any]:
    return Start(int(holder), tuple(int(r) for r in roster)).to_body()


def parse_start(body: Any, roster: Sequence[int]) -> Start:
    return read(Start, body, Ctx(roster))


def parse_stop(body: Any) -> str:
    return read(Stop, body, _ANY_RUN).reason


def hello_body(inc: str, pid: int, *, linked: bool, started: bool) -> dict[str, Any]:
    return Hello(inc, int(pid), bool(linked), bool(started)).to_body()


def parse_hello(body: Any) -> Hello:
    return read(Hello, body, _ANY_RUN)


def cmd_body(k: int, w: np.ndarray, pid: PlanId | None) -> dict[str, Any]:
    return Cmd(int(k), np.asarray(w, float), pid).to_body()


def parse_cmd(body: Any, roster: Sequence[int]) -> Cmd:
    return read(Cmd, body, Ctx(roster))


def event_body(kind: str, t: float, **fields: Any) -> dict[str, Any]:
    return Event(kind, float(t), fields).to_body()


def parse_event(body: Any) -> dict[str, Any]:
    return read(Event, body, _ANY_RUN).flat()


def check_rewire(ev: dict[str, Any], roster: Sequence[int]) -> dict[str, Any]:
    decode_body(Rewire, ev).validate(Ctx(roster))
    return ev


def state_body(k: int, phi: float | None, pid: PlanId | None) -> dict[str, Any]:
    return State(int(k), None if phi is None else float(phi), pid).to_body()


def parse_state(body: Any, roster: Sequence[int]) -> State:
    return read(State, body, Ctx(roster))


def bid_body(epoch: int, rnd: int, base: PlanId, bid: float | None,
             cost: float | None = None, holder: Winner | None = None) -> dict[str, Any]:
    return Bid(int(epoch), int(rnd), base, bid, cost, holder).to_body()


def parse_bid(body: Any, roster: Sequence[int]) -> Bid:
    return read(Bid, body, Ctx(roster))


def bids_body(to: int, bids: Sequence[tuple[int, dict[str, Any]]]) -> dict[str, Any]:
    return {"to": int(to), "bids": [[int(r), b] for r, b in bids]}


def parse_bids(body: Any, roster: Sequence[int]) -> BidBundle:
    return read(BidBundle, body, Ctx(roster))


def winner_body(epoch: int, rnd: int, winner: int) -> dict[str, Any]:
    return Winner(int(epoch), int(rnd), int(winner)).to_body()


def parse_winner(body: Any, roster: Sequence[int]) -> Winner:
    return read(Winner, body, Ctx(roster))


def obstacles_body(obs: Sequence[Obstacle]) -> dict[str, Any]:
    return ObstaclesMsg(tuple(obs)).to_body()


def parse_obstacles(body: Any) -> tuple[Obstacle, ...]:
    return read(ObstaclesMsg, body, _ANY_RUN).obs


def failure_body(robot: int, cause: str) -> dict[str, Any]:
    return Failure(int(robot), cause).to_body()


def parse_failure(body: Any, roster: Sequence[int]) -> Failure:
    return read(Failure, body, Ctx(roster))
