"""The messages of a distributed run: bodies, builders and strict parsers.

Each message is one :mod:`core.wire.codec` envelope (msgpack, version, kind, sender, seq, body);
this
module fixes the bodies. A parser either returns a typed value or raises
:class:`~core.wire.codec.WireError`; the receiver then drops the message and counts it, so a bad
message never crashes a process and never changes a plan. The world owns the format (as it owns
the keys) because it must read it without importing robot code.

World -> robot ``i`` (``world/to/<i>``, sender :data:`WORLD`):

- ``start {"holder": int, "roster": [int]}``: every robot is wired; the holder plans ``τ``.
- ``tick {"k": int, "t": float, "p": [x, y], "obs": [obstacle] | None, "late": int}``: tick
  ``k`` at mission time ``t``: the robot's own noisy position and the true obstacles within
  ``sensing_range`` (None: the same as in the previous tick; the set is sent whenever it
  changes and at least once a second); ``late``: how many robots answered tick ``k − 1`` too
  late (optional, default 0).
- ``stop {"reason": str}``: the mission is over: a robot takes its final report (so it shows
  the ring as the mission ended) and answers ``bye``.
- ``exit {}``: every live robot said bye (or time is up): close and leave.

Robot ``i`` -> world (``world/from/<i>``):

- ``hello {"inc": str, "pid": int, "linked": bool, "started": bool}``: repeated until the
  first tick (``linked``: both ring links confirmed; ``started``: got ``start``).
- ``cmd {"k": int, "w": [wx, wy], "plan": PlanId | None}``: the answer to tick ``k``.
- ``plan {"id": PlanId, "digest": str, "plan": PlanDict, "t_switch": float, "at": float,
  "hops": int}``: the robot adopted this ``τ`` (``at``: host monotonic clock, ``hops``: relay
  hops it took; ``t_switch``: from when it differs from the plan before).
- ``event {"kind": str, "t": float, ...}``: rewire, obstacle sensed, no plan, ... (flat fields).
- ``bye {}``: the answer to ``stop``.

Robot -> its two neighbours every tick (``RingNode.publish_state``):
``{"k": int, "phi": float | None, "plan": PlanId | None}`` (its own estimated angle φ_i).

Team-wide relays (``RingNode.relay(kind, body)``), the four messages of Algorithm 3 plus
membership:

- ``plan`` (τ_new) ``{"id", "digest", "base": PlanId | None, "t_switch": float, "cost": float,
  "reason": "first" | "improve" | "estop", "plan": PlanDict}``: ``τ`` equals ``base`` before
  ``t_switch``; a robot adopts it only if ``id`` is newer than its own.
- ``bid {"epoch": int, "round": int, "base": PlanId, "bid": float | None, "cost": float |
  None, "holder": [epoch, round, robot]}``: ``bid = cost(τ) − cost(τ*)`` and
  ``cost = cost(τ*)``, both None for "no bid" (Algorithm 2, lines 12 and 15); ``bid`` is None
  too when ``τ`` does not reach the goal (after an e-stop ``cost(τ)`` is infinite): the holder
  ranks by ``cost``, which for bids grown on one ``base`` is the same order. ``holder`` is the
  newest ``winner`` the bidder saw: a robot that missed it learns it from the others' bids.
  Bids are not flooded: they travel to the holder in ``bids {"to": holder, "bids": [[robot,
  bid], ...]}`` bundles, each told by one robot to its neighbour toward the holder
  (``RingNode.tell``), which adds its own and those of the robots behind it (a convergecast:
  ``N − 1`` messages a round instead of one per bid per hop).
- ``winner {"epoch": int, "round": int, "winner": int}``: the token passes to ``winner``.
- ``obstacles`` (O_new) ``{"obs": [obstacle]}``.
- ``failure {"robot": int, "cause": "delete" | "missing"}``: a neighbour's token went away.

``PlanId = [epoch, seq, author]``, ordered lexicographically: the epoch rises when the token is
regenerated, ``seq`` with every commit in an epoch, and the author breaks ties. An obstacle is
``{"id": int, "circle": [x, y, r]}`` or ``{"id": int, "polygon": [[x, y], ...]}``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from core.model.config import ShapeConfig
from core.model.geometry import Obstacle, circle, polygon
from core.model.trajectory import MAX_SEGMENTS, Plan, PlanError, validate
from core.wire import codec as wire
from core.wire.codec import DropReason, WireError

WORLD = -1  # the sender id of the world
MAX_OBSTACLES = 256  # per message
MAX_VERTICES = 256  # per polygon
MAX_EVENT_FIELDS = 24
# A plan of MAX_SEGMENTS segments in n = 4 dimensions is ~400 kB: allow it with headroom.
PLAN_MAX_BYTES = 2 * 1024 * 1024
PLAN_REASONS = ("first", "improve", "estop")
FAILURE_CAUSES = ("delete", "missing", "vanished")

# kinds
START, TICK, STOP, EXIT = "start", "tick", "stop", "exit"
HELLO, CMD, PLAN_REPORT, EVENT, BYE = "hello", "cmd", "plan", "event", "bye"
PLAN, BIDS, WINNER, OBSTACLES, FAILURE = "plan", "bids", "winner", "obstacles", "failure"
RELAY_KINDS = (PLAN, BIDS, WINNER, OBSTACLES, FAILURE)


def _bad(detail: str) -> WireError:
    return WireError(DropReason.BAD_BODY, detail)


def _body(body: Any, keys: set[str], optional: frozenset[str] = frozenset()) -> Mapping[str, Any]:
    """``body`` if it is a map holding exactly ``keys`` (plus some of ``optional``)."""
    if not isinstance(body, Mapping):
        raise _bad("body is not a map")
    missing = keys - body.keys()
    extra = body.keys() - keys - optional
    if missing or extra:
        raise _bad(f"fields: missing {sorted(missing)}, unexpected {sorted(extra)}")
    return body


def robot_id(x: Any, roster: Sequence[int], *, name: str = "robot") -> int:
    """``x`` as the id of a robot on ``roster``."""
    rid = wire.int_field(x, lo=0, name=name)
    if rid not in roster:
        raise _bad(f"{name} {rid} is not on the roster")
    return rid


# ---------------------------------------------------------------------------------------------
# plan identity


class PlanId(NamedTuple):
    """``(epoch, seq, author)``; tuple order is "newer than"."""

    epoch: int
    seq: int
    author: int

    def to_wire(self) -> list[int]:
        return [self.epoch, self.seq, self.author]

    def __str__(self) -> str:
        return f"{self.epoch}.{self.seq}@{self.author}"


def plan_id(x: Any, roster: Sequence[int]) -> PlanId:
    """Parse ``[epoch, seq, author]``."""
    if not isinstance(x, list | tuple) or len(x) != 3:
        raise _bad("plan id is not [epoch, seq, author]")
    epoch = wire.int_field(x[0], lo=0, hi=2**53, name="epoch")
    seq = wire.int_field(x[1], lo=0, hi=2**53, name="seq")
    return PlanId(epoch, seq, robot_id(x[2], roster, name="author"))


def opt_plan_id(x: Any, roster: Sequence[int]) -> PlanId | None:
    return None if x is None else plan_id(x, roster)


def _wire_id(pid: PlanId | None) -> list[int] | None:
    return None if pid is None else pid.to_wire()


# ---------------------------------------------------------------------------------------------
# plans


@dataclass(frozen=True)
class PlanLimits:
    """What a plan from the network must respect: dimension, |q̇|, |q̈| and the bounds of q."""

    n: int
    v_max: np.ndarray
    a_max: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray

    @staticmethod
    def of(shape: ShapeConfig) -> PlanLimits:
        return PlanLimits(len(shape.start), shape.v_max, shape.a_max, shape.q_min, shape.q_max)


def parse_plan(d: Any, digest: Any, limits: PlanLimits) -> Plan:
    """``Plan.from_dict`` + :func:`core.model.trajectory.validate` + the digest must match."""
    try:
        plan = Plan.from_dict(d)
        validate(plan, n=limits.n, v_max=limits.v_max, a_max=limits.a_max, q_min=limits.q_min,
                 q_max=limits.q_max)
    except PlanError as err:
        raise _bad(f"plan: {err}") from None
    if plan.m > MAX_SEGMENTS:
        raise _bad("plan too long")
    if not isinstance(digest, str) or digest != plan.digest():
        raise _bad("plan digest does not match")
    return plan


@dataclass(frozen=True)
class PlanMsg:
    """τ_new as relayed around the ring."""

    id: PlanId
    digest: str
    base: PlanId | None
    t_switch: float
    cost: float
    reason: str
    plan: Plan


def plan_body(pid: PlanId, plan: Plan, *, base: PlanId | None, t_switch: float,
              reason: str) -> dict[str, Any]:
    """The ``plan`` relay body of τ_new."""
    if reason not in PLAN_REASONS:
        raise ValueError(f"reason {reason!r}")
    return {"id": pid.to_wire(), "digest": plan.digest(), "base": _wire_id(base),
            "t_switch": float(t_switch), "cost": plan.cost(), "reason": reason,
            "plan": plan.to_dict()}


def parse_plan_msg(body: Any, roster: Sequence[int], limits: PlanLimits) -> PlanMsg:
    b = _body(body, {"id", "digest", "base", "t_switch", "cost", "reason", "plan"})
    reason = wire.str_field(b["reason"], max_len=16, name="reason")
    if reason not in PLAN_REASONS:
        raise _bad(f"plan reason {reason!r}")
    plan = parse_plan(b["plan"], b["digest"], limits)
    cost = wire.finite_float(b["cost"], name="cost")
    if abs(cost - plan.cost()) > 1e-6 * (1.0 + abs(cost)):
        raise _bad("plan cost does not match the plan")
    return PlanMsg(plan_id(b["id"], roster), b["digest"], opt_plan_id(b["base"], roster),
                   wire.finite_float(b["t_switch"], name="t_switch"), cost, reason, plan)


@dataclass(frozen=True)
class PlanReport:
    """A robot tells the world which τ it follows from now on."""

    id: PlanId
    plan: Plan
    t_switch: float
    at: float
    hops: int


def plan_report_body(pid: PlanId, plan: Plan, *, t_switch: float, at: float,
                     hops: int) -> dict[str, Any]:
    return {"id": pid.to_wire(), "digest": plan.digest(), "plan": plan.to_dict(),
            "t_switch": float(t_switch), "at": float(at), "hops": int(hops)}


def parse_plan_report(body: Any, roster: Sequence[int], limits: PlanLimits,
                      known: Callable[[PlanId], Plan | None] | None = None) -> PlanReport:
    """A robot's report of the plan it adopted. A plan ``known(id)`` already holds with the
    same digest is not parsed again (every robot reports each plan, and the world holds it
    after the first): the known one is returned."""
    b = _body(body, {"id", "digest", "plan", "t_switch", "at", "hops"})
    pid = plan_id(b["id"], roster)
    seen = None if known is None else known(pid)
    plan = (seen if seen is not None and b["digest"] == seen.digest()
            else parse_plan(b["plan"], b["digest"], limits))
    return PlanReport(pid, plan, wire.finite_float(b["t_switch"], name="t_switch"),
                      wire.finite_float(b["at"], name="at"),
                      wire.int_field(b["hops"], lo=0, hi=len(roster), name="hops"))


# ---------------------------------------------------------------------------------------------
# obstacles


def obstacle_from_wire(d: Any) -> Obstacle:
    """Inverse of :meth:`core.model.geometry.Obstacle.to_wire` (the result counts as known)."""
    if not isinstance(d, Mapping) or len(d) != 2 or "id" not in d:
        raise _bad("obstacle is not {id, circle | polygon}")
    oid = wire.int_field(d["id"], lo=0, hi=2**31, name="obstacle id")
    if "circle" in d:
        x, y, r = wire.float_array(d["circle"], (3,), name="circle")
        if not r > 0:
            raise _bad("circle radius must be > 0")
        return circle(oid, float(x), float(y), float(r))
    if "polygon" in d:
        v = wire.float_array(d["polygon"], (None, 2), name="polygon")
        if not 3 <= len(v) <= MAX_VERTICES:
            raise _bad(f"polygon has {len(v)} vertices")
        area2 = np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
        if abs(area2) < 1e-12:
            raise _bad("polygon encloses no area")
        return polygon(oid, v)
    raise _bad("obstacle is neither a circle nor a polygon")


def obstacles_from_wire(x: Any) -> tuple[Obstacle, ...]:
    if not isinstance(x, list) or len(x) > MAX_OBSTACLES:
        raise _bad("obstacles is not a short list")
    return tuple(obstacle_from_wire(d) for d in x)


# ---------------------------------------------------------------------------------------------
# world -> robot


@dataclass(frozen=True)
class Tick:
    k: int
    t: float
    p: np.ndarray  # (2,) noisy position
    obs: tuple[Obstacle, ...] | None  # None: unchanged
    late: int = 0  # robots whose answer to the previous tick came too late


def tick_body(k: int, t: float, p: np.ndarray,
              obs: Sequence[Obstacle] | None, late: int = 0) -> dict[str, Any]:
    return {"k": int(k), "t": float(t), "p": [float(p[0]), float(p[1])],
            "obs": None if obs is None else [o.to_wire() for o in obs], "late": int(late)}


def parse_tick(body: Any) -> Tick:
    b = _body(body, {"k", "t", "p", "obs"}, optional=frozenset({"late"}))
    obs = None if b["obs"] is None else obstacles_from_wire(b["obs"])
    return Tick(wire.int_field(b["k"], lo=0, name="k"), wire.finite_float(b["t"], name="t"),
                wire.float_array(b["p"], (2,), name="p"), obs,
                wire.int_field(b.get("late", 0), lo=0, name="late"))


@dataclass(frozen=True)
class Start:
    holder: int
    roster: tuple[int, ...]


def start_body(holder: int, roster: Sequence[int]) -> dict[str, Any]:
    return {"holder": int(holder), "roster": [int(r) for r in roster]}


def parse_start(body: Any, roster: Sequence[int]) -> Start:
    b = _body(body, {"holder", "roster"})
    got = b["roster"]
    if not isinstance(got, list) or [wire.int_field(r, lo=0) for r in got] != list(roster):
        raise _bad("start roster differs from mine")
    return Start(robot_id(b["holder"], roster, name="holder"), tuple(roster))


def parse_stop(body: Any) -> str:
    return wire.str_field(_body(body, {"reason"})["reason"], max_len=64, name="reason")


# ---------------------------------------------------------------------------------------------
# robot -> world


@dataclass(frozen=True)
class Hello:
    inc: str
    pid: int
    linked: bool  # both ring links confirmed
    started: bool  # got ``start``


def hello_body(inc: str, pid: int, *, linked: bool, started: bool) -> dict[str, Any]:
    return {"inc": inc, "pid": int(pid), "linked": bool(linked), "started": bool(started)}


def parse_hello(body: Any) -> Hello:
    b = _body(body, {"inc", "pid", "linked", "started"})
    if not isinstance(b["linked"], bool) or not isinstance(b["started"], bool):
        raise _bad("linked/started is not a bool")
    return Hello(wire.str_field(b["inc"], max_len=64, name="inc"),
                 wire.int_field(b["pid"], lo=1, hi=2**31, name="pid"), b["linked"],
                 b["started"])


@dataclass(frozen=True)
class Cmd:
    k: int
    w: np.ndarray  # (2,)
    plan: PlanId | None


def cmd_body(k: int, w: np.ndarray, pid: PlanId | None) -> dict[str, Any]:
    return {"k": int(k), "w": [float(w[0]), float(w[1])], "plan": _wire_id(pid)}


def parse_cmd(body: Any, roster: Sequence[int]) -> Cmd:
    b = _body(body, {"k", "w", "plan"})
    return Cmd(wire.int_field(b["k"], lo=0, name="k"), wire.float_array(b["w"], (2,), name="w"),
               opt_plan_id(b["plan"], roster))


def _flat_value(v: Any, nested: bool = False) -> Any:
    """Event fields are flat: None, bool, int, finite float, short str, short list of those."""
    if v is None or isinstance(v, bool | int):
        return v
    if isinstance(v, float):
        return wire.finite_float(v)
    if isinstance(v, str):
        return wire.str_field(v, max_len=128) if v else v
    if isinstance(v, list) and len(v) <= 16 and not nested:
        return [_flat_value(x, nested=True) for x in v]
    raise _bad(f"event field of type {type(v).__name__}")


def event_body(kind: str, t: float, **fields: Any) -> dict[str, Any]:
    return {"kind": kind, "t": float(t), **fields}


def parse_event(body: Any) -> dict[str, Any]:
    """An event as a flat dict with ``kind`` and ``t``; other fields are kept as they are."""
    if not isinstance(body, Mapping) or len(body) > MAX_EVENT_FIELDS:
        raise _bad("event is not a small map")
    out = {k: _flat_value(v) for k, v in body.items()}
    wire.str_field(out.get("kind"), max_len=32, name="event kind")
    wire.finite_float(out.get("t"), name="event t")
    return out


def check_rewire(ev: dict[str, Any], roster: Sequence[int]) -> dict[str, Any]:
    """A ``rewire`` event (see :func:`parse_event`) with the fields the world's ledger reads."""
    robot_id(ev.get("robot"), roster)
    wire.str_field(ev.get("cause"), max_len=16, name="cause")
    for key in ("seen_at", "done_at", "latency"):
        wire.finite_float(ev.get(key), name=key)
    new = ev.get("new")
    if not isinstance(new, list) or len(new) != 2 or not all(
            r is None or (wire.is_int(r) and r in roster) for r in new):
        raise _bad("rewire: new is not [prev, next]")
    return ev


# ---------------------------------------------------------------------------------------------
# robot -> neighbours


@dataclass(frozen=True)
class State:
    """A neighbour's per-tick state: its tick, its estimated angle φ and its plan."""

    k: int  # -1 before the mission
    phi: float | None
    plan: PlanId | None


def state_body(k: int, phi: float | None, pid: PlanId | None) -> dict[str, Any]:
    return {"k": int(k), "phi": None if phi is None else float(phi), "plan": _wire_id(pid)}


def parse_state(body: Any, roster: Sequence[int]) -> State:
    b = _body(body, {"k", "phi", "plan"})
    phi = None if b["phi"] is None else wire.finite_float(b["phi"], name="phi")
    if phi is not None and abs(phi) > 8 * math.pi:
        raise _bad("phi out of range")
    return State(wire.int_field(b["k"], lo=-1, name="k"), phi, opt_plan_id(b["plan"], roster))


# ---------------------------------------------------------------------------------------------
# relays of the planning loop (core.team.protocol)


@dataclass(frozen=True)
class Winner:
    epoch: int
    round: int
    winner: int

    def to_body(self) -> dict[str, Any]:
        return winner_body(self.epoch, self.round, self.winner)


@dataclass(frozen=True)
class Bid:
    epoch: int
    round: int
    base: PlanId
    bid: float | None  # cost(τ) − cost(τ*)
    cost: float | None = None  # cost(τ*)
    holder: Winner | None = None  # the newest winner the bidder saw

    def to_body(self) -> dict[str, Any]:
        return bid_body(self.epoch, self.round, self.base, self.bid, self.cost, self.holder)


def bid_body(epoch: int, rnd: int, base: PlanId, bid: float | None,
             cost: float | None = None, holder: Winner | None = None) -> dict[str, Any]:
    if bid is not None and cost is None:
        raise ValueError("a bid needs the cost of its plan")
    return {"epoch": int(epoch), "round": int(rnd), "base": base.to_wire(),
            "bid": None if bid is None else float(bid),
            "cost": None if cost is None else float(cost),
            "holder": None if holder is None else [holder.epoch, holder.round, holder.winner]}


@dataclass(frozen=True)
class BidBundle:
    """Bids on their way to the token holder ``to``: ``(robot, its bid)``, one per robot."""

    to: int
    bids: tuple[tuple[int, Bid], ...]


def bids_body(to: int, bids: Sequence[tuple[int, dict[str, Any]]]) -> dict[str, Any]:
    """A ``bids`` bundle of ``(robot, bid body)`` for holder ``to``."""
    return {"to": int(to), "bids": [[int(r), b] for r, b in bids]}


def parse_bids(body: Any, roster: Sequence[int]) -> BidBundle:
    b = _body(body, {"to", "bids"})
    items = b["bids"]
    if not isinstance(items, list) or not 0 < len(items) <= len(roster):
        raise _bad("bids is not a list of 1 to N entries")
    out = []
    for item in items:
        if not isinstance(item, list) or len(item) != 2:
            raise _bad("a bids entry is not [robot, bid]")
        out.append((robot_id(item[0], roster), parse_bid(item[1], roster)))
    if len({r for r, _ in out}) != len(out):
        raise _bad("two bids of one robot in a bundle")
    return BidBundle(robot_id(b["to"], roster, name="to"), tuple(out))


def parse_bid(body: Any, roster: Sequence[int]) -> Bid:
    b = _body(body, {"epoch", "round", "base", "bid", "cost", "holder"})
    bid = None if b["bid"] is None else wire.finite_float(b["bid"], name="bid")
    cost = None if b["cost"] is None else wire.finite_float(b["cost"], name="cost")
    if bid is not None and bid <= 0:
        raise _bad("a bid is a positive improvement")
    if cost is not None and cost <= 0:
        raise _bad("a plan's cost is positive")
    if bid is not None and cost is None:
        raise _bad("a bid without the cost of its plan")
    holder = None
    if b["holder"] is not None:
        h = b["holder"]
        if not isinstance(h, list) or len(h) != 3:
            raise _bad("bid holder is not [epoch, round, robot]")
        holder = Winner(wire.int_field(h[0], lo=0, name="holder epoch"),
                        wire.int_field(h[1], lo=-1, name="holder round"),
                        robot_id(h[2], roster, name="holder"))
    return Bid(wire.int_field(b["epoch"], lo=0, name="epoch"),
               wire.int_field(b["round"], lo=0, name="round"), plan_id(b["base"], roster), bid,
               cost, holder)


def winner_body(epoch: int, rnd: int, winner: int) -> dict[str, Any]:
    return {"epoch": int(epoch), "round": int(rnd), "winner": int(winner)}


def parse_winner(body: Any, roster: Sequence[int]) -> Winner:
    b = _body(body, {"epoch", "round", "winner"})
    return Winner(wire.int_field(b["epoch"], lo=0, name="epoch"),
                  wire.int_field(b["round"], lo=0, name="round"),
                  robot_id(b["winner"], roster, name="winner"))


def obstacles_body(obs: Sequence[Obstacle]) -> dict[str, Any]:
    return {"obs": [o.to_wire() for o in obs]}


def parse_obstacles(body: Any) -> tuple[Obstacle, ...]:
    return obstacles_from_wire(_body(body, {"obs"})["obs"])


@dataclass(frozen=True)
class Failure:
    robot: int
    cause: str


def failure_body(robot: int, cause: str) -> dict[str, Any]:
    return {"robot": int(robot), "cause": cause}


def parse_failure(body: Any, roster: Sequence[int]) -> Failure:
    b = _body(body, {"robot", "cause"})
    cause = wire.str_field(b["cause"], max_len=16, name="cause")
    if cause not in FAILURE_CAUSES:
        raise _bad(f"failure cause {cause!r}")
    return Failure(robot_id(b["robot"], roster), cause)
