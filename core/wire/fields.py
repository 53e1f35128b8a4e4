"""The field types of the wire messages, declared once with their ranges, and the typed reader.

Every int on the wire has one declared range (:data:`Count` for ids, epochs, seqs and tick
counters, :data:`CountOrUnset` where -1 says "none yet", :data:`RobotId` for robots), every
float is finite (:data:`Finite`), every list is capped. A message is a :class:`Body` struct read
by :func:`decode_body`, which turns msgspec's errors into :class:`~core.wire.codec.WireError`;
the checks that need the run (roster, plan limits, digests) are a second pass,
``Body.validate(ctx)``.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, NamedTuple, Self, TypeVar

import msgspec
import numpy as np
from msgspec import Meta

from core.model.config import Scenario, ShapeConfig
from core.model.geometry import MAX_OBSTACLES, MAX_VERTICES, Obstacle, circle, polygon
from core.model.trajectory import MAX_SEGMENTS, Plan, PlanError, validate
from core.wire import codec
from core.wire.codec import MAX_COUNT, DropReason, WireError

MAX_SEND_RATE = 100_000  # messages/s a process can send at most (each is an encode and a put)
MAX_ID = 2**31  # robot and obstacle ids
MAX_ROBOTS = 1024  # per roster or bundle
_BIG = sys.float_info.max

Count = Annotated[int, Meta(ge=0, le=MAX_COUNT)]
CountOrUnset = Annotated[int, Meta(ge=-1, le=MAX_COUNT)]  # -1: none yet
RobotId = Annotated[int, Meta(ge=0, le=MAX_ID)]
Finite = Annotated[float, Meta(ge=-_BIG, le=_BIG)]  # (NaN fails both bounds)
Positive = Annotated[float, Meta(gt=0.0, le=_BIG)]
Name = Annotated[str, Meta(min_length=1, max_length=64)]
Digest = Annotated[str, Meta(max_length=64)]  # a plan's content hash (checked against the plan)


def seq_step_ok(step: int, elapsed: float) -> bool:
    """Whether a sender's message seq may have risen by ``step`` in ``elapsed`` s of my clock
    (one per message it sent, at most :data:`MAX_SEND_RATE` a second, and a second's slack)."""
    return step <= MAX_SEND_RATE * (max(0.0, elapsed) + 1.0)


def bad(detail: str) -> WireError:
    """A message that fails its kind's checks."""
    return WireError(DropReason.BAD_BODY, detail)


class PlanId(NamedTuple):
    """``(epoch, seq, author)``; tuple order is "newer than"; ``[epoch, seq, author]`` on the
    wire."""

    epoch: Count
    seq: Count
    author: RobotId

    def to_wire(self) -> list[int]:
        return [self.epoch, self.seq, self.author]

    def __str__(self) -> str:
        return f"{self.epoch}.{self.seq}@{self.author}"


@dataclass(frozen=True)
class PlanLimits:
    """What a plan from the network must respect: dimension, |q̇|, |q̈| and the bounds of q;
    with a scenario's bounds (:meth:`of_scenario`, docs/security.md "Plan bounds"), also that
    it ends at rest, spans at most ``max_span`` s and has at most :meth:`max_segments`."""

    n: int
    v_max: np.ndarray
    a_max: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    max_span: float = math.inf  # s: the longest plan an honest robot commits
    per_step: int = 0  # segments an honest plan has per ``step`` s of its span (0: no cap)
    step: float = 1.0  # s: the planner's tree step

    @staticmethod
    def of(shape: ShapeConfig) -> PlanLimits:
        return PlanLimits(len(shape.start), shape.v_max, shape.a_max, shape.q_min, shape.q_max)

    @staticmethod
    def of_scenario(scen: Scenario) -> PlanLimits:
        """The limits of a scenario's plans: :meth:`of` its shape, and the bounds an honest
        plan keeps (derived in docs/security.md, "Plan bounds"): it spans at most the
        mission's time limit plus the slowest crossing of the shape's box, ``SPAN_CROSSINGS``
        times over; between two tree nodes (at most ``planner.step`` s apart along a path) a
        DIMT path switches each of the ``n`` dimensions at most twice, and a round's splice
        and an e-stop's braking add one per dimension, so at most ``3n + 2`` segments per
        ``step`` s (and one ``step`` more)."""
        sc = scen.shape
        n = len(sc.start)
        cross = float(np.max((np.asarray(sc.q_max) - np.asarray(sc.q_min))
                             / np.asarray(sc.v_max)))
        span = scen.time_limit + SPAN_CROSSINGS * cross
        return PlanLimits(n, sc.v_max, sc.a_max, sc.q_min, sc.q_max, max_span=span,
                          per_step=3 * n + 2, step=float(scen.planner.step))

    def max_segments(self, span: float) -> int:
        """The most segments an honest plan of ``span`` s has (:data:`MAX_SEGMENTS` at most)."""
        if self.per_step <= 0:
            return MAX_SEGMENTS
        steps = math.ceil(max(0.0, min(span, self.max_span)) / self.step) + 1
        return min(MAX_SEGMENTS, self.per_step * steps)

    def bounds(self, plan: Plan) -> str | None:
        """What of the scenario's bounds ``plan`` breaks (None: none; checked in O(1) but the
        end state): its span, its segments, and that it ends at rest."""
        if not math.isfinite(self.max_span):
            return None
        span = plan.duration
        if span > self.max_span:
            return f"spans {span:.6g} s (at most {self.max_span:.6g})"
        if plan.m > self.max_segments(span):
            return f"{plan.m} segments over {span:.6g} s (at most {self.max_segments(span)})"
        _, v = plan.end_state()
        if np.any(np.abs(v) > REST_TOL * (1.0 + np.asarray(self.v_max))):
            return "does not end at rest"
        return None


SPAN_CROSSINGS = 4  # of the shape's box at its speed, on top of the mission's time limit
REST_TOL = 1e-6  # relative to v_max: a plan ends at rest


@dataclass(frozen=True)
class Ctx:
    """What the second pass checks a message against: the run's roster and plan limits."""

    roster: Sequence[int]
    limits: PlanLimits | None = None
    known: Callable[[PlanId], Plan | None] | None = None  # plans the receiver already holds

    def robot(self, rid: int, name: str = "robot") -> int:
        if rid not in self.roster:
            raise bad(f"{name} {rid} is not on the roster")
        return rid

    def plan_id(self, pid: PlanId | None) -> PlanId | None:
        if pid is not None:
            self.robot(pid.author, "author")
        return pid

    def plan(self, plan: Plan, digest: str) -> Plan:
        """:func:`core.model.trajectory.validate` against the limits, and the digest matches."""
        lim = self.limits
        if lim is None:
            raise ValueError("checking a plan needs the plan limits")
        try:
            validate(plan, n=lim.n, v_max=lim.v_max, a_max=lim.a_max, q_min=lim.q_min,
                     q_max=lim.q_max)
        except PlanError as err:
            raise bad(f"plan: {err}") from None
        out = lim.bounds(plan)
        if out is not None:
            raise WireError(DropReason.PLAN_BOUNDS, f"plan {out}")
        if digest != plan.digest():
            raise bad("plan digest does not match")
        return plan


_AS_IS = frozenset({int, float, str, bool, type(None), PlanId})  # (the codec's own wire forms)


class Body(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A message body: a map with exactly its fields. ``KIND`` names it in the envelope."""

    KIND: ClassVar[str]

    def validate(self, ctx: Ctx) -> Self:
        """The checks that need the run (roster, limits, digests); ``self`` when they pass."""
        return self

    def to_body(self) -> dict[str, Any]:
        """The body as a plain dict of wire forms (what the codec encodes)."""
        d = msgspec.structs.asdict(self)
        for k, v in d.items():
            if type(v) not in _AS_IS:
                d[k] = _plain(v)
        return d


def _plain(x: Any) -> Any:
    if isinstance(x, Body):
        return x.to_body()
    if isinstance(x, Plan):
        return x.to_dict()
    if isinstance(x, Obstacle):
        return x.to_wire()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, tuple) and not hasattr(x, "_fields"):  # (a PlanId stays a PlanId)
        return [_plain(v) for v in x]
    if isinstance(x, list):
        return [_plain(v) for v in x]
    return x


# ---------------------------------------------------------------------------------------------
# model values in their wire form: a struct for the reader, the model value once read


class ObstacleWire(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``{"id", "circle": [x, y, r]}`` or ``{"id", "polygon": [[x, y], ...]}``."""

    id: Annotated[int, Meta(ge=0, le=MAX_ID)]
    circle: tuple[Finite, Finite, Positive] | None = None
    polygon: Annotated[list[tuple[Finite, Finite]],
                       Meta(min_length=3, max_length=MAX_VERTICES)] | None = None

    def obstacle(self) -> Obstacle:
        """The obstacle (it counts as known); raises ValueError."""
        if (self.circle is None) == (self.polygon is None):
            raise ValueError("obstacle is neither a circle nor a polygon")
        if self.circle is not None:
            return circle(self.id, *self.circle)
        v = np.array(self.polygon, dtype=np.float64)
        area2 = np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
        if abs(area2) < 1e-12:
            raise ValueError("polygon encloses no area")
        return polygon(self.id, v)


class PlanWire(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """:meth:`core.model.trajectory.Plan.to_dict`: float64 arrays as raw little-endian bytes."""

    v: int
    n: Annotated[int, Meta(ge=1, le=64)]
    m: Annotated[int, Meta(ge=1, le=MAX_SEGMENTS)]
    t: bytes
    q: bytes
    vel: bytes
    a: bytes

    def plan(self) -> Plan:
        """The plan; raises ValueError (:class:`PlanError`)."""
        return Plan.from_dict(msgspec.structs.asdict(self))


# The field types of model values: msgspec reads the wire form, the struct's ``__post_init__``
# puts the model value in its place (``set_*`` below); a type checker sees the model type.
if TYPE_CHECKING:
    PlanField = Plan
    ObstacleField = Obstacle
    Vec2 = np.ndarray
else:
    PlanField = PlanWire
    ObstacleField = ObstacleWire
    Vec2 = tuple[Finite, Finite]
Obstacles = Annotated[tuple[ObstacleField, ...], Meta(max_length=MAX_OBSTACLES)]
# the world's signature of each obstacle of an ``obs`` field, in its order (runtime.attestation)
Attestations = Annotated[tuple[Annotated[bytes, Meta(max_length=64)], ...],
                         Meta(max_length=MAX_OBSTACLES)]


def set_plan(body: msgspec.Struct, name: str) -> None:
    """Field ``name`` as a :class:`Plan` (read from its wire form, or as given)."""
    x = getattr(body, name)
    if isinstance(x, PlanWire):
        msgspec.structs.force_setattr(body, name, x.plan())


def set_obstacles(body: msgspec.Struct, name: str) -> None:
    """Field ``name`` (None or a sequence) as a tuple of :class:`Obstacle`."""
    x = getattr(body, name)
    if x is not None:
        obs = tuple(o.obstacle() if isinstance(o, ObstacleWire) else o for o in x)
        msgspec.structs.force_setattr(body, name, obs)


def set_vector(body: msgspec.Struct, name: str, n: int) -> None:
    """Field ``name`` as a float64 vector of length ``n``."""
    x = np.asarray(getattr(body, name), dtype=np.float64)
    if x.shape != (n,):
        raise ValueError(f"{name} has shape {x.shape}, want ({n},)")
    msgspec.structs.force_setattr(body, name, x)


# ---------------------------------------------------------------------------------------------
# the typed reader

B = TypeVar("B")


@cache
def decoder(tp: type[B]) -> msgspec.msgpack.Decoder[B]:
    """The msgpack decoder of one body type (arrays through the codec's ext hook)."""
    return msgspec.msgpack.Decoder(tp, ext_hook=codec.ext_hook)


ARRAY_FIELDS = frozenset({"p", "w", "circle", "polygon"})  # the vectors and point lists
_CHECK = re.compile(
    r"Expected `(int|str|float|bool|bytes)( \| null)?`(, got| of length| ([<>]=?) (\S+))")


def reason_of(detail: str) -> DropReason:
    """The drop reason of a msgspec validation error (its message says what failed where):
    a float out of ±max (NaN, ±inf); a float out of its domain (φ range, positive bids and
    radii) or the body's shape (fields missing or unexpected, lengths, enum values, a struct's
    own check); a vector or point list; a field of the wrong type or an int out of range."""
    what, _, path = detail.partition(" - at `")
    m = _CHECK.match(what)
    if m is not None and m[1] == "float" and m[5] is not None:
        return (DropReason.NONFINITE if abs(float(m[5])) == _BIG else DropReason.BAD_BODY)
    if path and ARRAY_FIELDS.intersection(re.findall(r"\.(\w+)", path)):
        return DropReason.BAD_ARRAY
    return DropReason.BAD_FIELD if m is not None and path else DropReason.BAD_BODY


def decode_body(tp: type[B], data: Any) -> B:
    """Read ``data`` (msgpack bytes or an already decoded plain body) as a ``tp``; raises
    :class:`WireError` (the reason from :func:`reason_of` with msgspec's exact message and
    path, ``MALFORMED`` for bytes that are no msgpack, or an ``EXT_F64`` array's own)."""
    try:
        if isinstance(data, bytes | bytearray | memoryview | msgspec.Raw):
            return decoder(tp).decode(data)
        return msgspec.convert(data, tp)
    except msgspec.ValidationError as exc:
        raise WireError(reason_of(str(exc)), str(exc)) from None
    except (msgspec.DecodeError, RecursionError) as exc:
        raise WireError(DropReason.MALFORMED, f"{type(exc).__name__}: {exc}") from None
