"""The messages between the world and a robot, one struct each (see :mod:`core.wire.messages`).

World -> robot ``i`` on ``world/to/<i>``: :class:`Start`, :class:`Tick`, :class:`Stop`,
:class:`Exit`. Robot ``i`` -> world on ``world/from/<i>``: :class:`Hello`, :class:`Cmd`,
:class:`PlanReport`, :class:`Event` and :class:`Bye`.
"""

from __future__ import annotations

from typing import Annotated, Any, Self

import msgspec
from msgspec import Meta

from core.wire.codec import DropReason, WireError
from core.wire.fields import (
    MAX_ROBOTS,
    Attestations,
    Body,
    Count,
    Ctx,
    Digest,
    Finite,
    Name,
    Obstacles,
    PlanField,
    PlanId,
    RobotId,
    Vec2,
    bad,
    set_obstacles,
    set_plan,
    set_vector,
)

MAX_EVENT_FIELDS = 24


class Start(Body, frozen=True):
    """Every robot is wired; ``holder`` plans the first ``τ``."""

    KIND = "start"
    holder: RobotId
    roster: Annotated[tuple[RobotId, ...], Meta(max_length=MAX_ROBOTS)]

    def validate(self, ctx: Ctx) -> Self:
        if list(self.roster) != list(ctx.roster):
            raise bad("start roster differs from mine")
        ctx.robot(self.holder, "holder")
        return self


class Tick(Body, frozen=True):
    """Tick ``k`` at mission time ``t``: the robot's own noisy position ``p`` and the true
    obstacles within sensing range (None: the same as in the previous tick; the set is sent
    whenever it changes and at least once a second); ``late``: how many robots answered tick
    ``k − 1`` too late. ``att``: the world's attestation of each obstacle of ``obs``
    (:mod:`runtime.attestation`; empty in a run without signatures): the robot's shell keeps
    them for its ``O_new`` relays, the core never reads them."""

    KIND = "tick"
    k: Count
    t: Finite
    p: Vec2
    obs: Obstacles | None
    late: Count = 0
    att: Attestations = ()

    def __post_init__(self) -> None:
        set_vector(self, "p", 2)
        set_obstacles(self, "obs")


class Stop(Body, frozen=True):
    """The mission is over: a robot takes its final report and answers ``bye``."""

    KIND = "stop"
    reason: Name


class Exit(Body, frozen=True):
    """Every live robot said bye (or time is up): close and leave."""

    KIND = "exit"


class Hello(Body, frozen=True):
    """Repeated until the first tick."""

    KIND = "hello"
    inc: Name
    pid: Annotated[int, Meta(ge=1, le=2**31)]
    linked: bool  # both ring links confirmed
    started: bool  # got ``start``


class Cmd(Body, frozen=True):
    """The answer to tick ``k``: the velocity command ``w`` and the plan it follows."""

    KIND = "cmd"
    k: Count
    w: Vec2
    plan: PlanId | None

    def __post_init__(self) -> None:
        set_vector(self, "w", 2)

    def validate(self, ctx: Ctx) -> Self:
        ctx.plan_id(self.plan)
        return self


class PlanReport(Body, frozen=True):
    """The robot adopted this ``τ`` (``at``: host monotonic clock, ``hops``: relay hops it
    took; ``t_switch``: from when it differs from the plan before)."""

    KIND = "plan"
    id: PlanId
    plan: PlanField
    t_switch: Finite
    at: Finite
    hops: Count
    digest: Digest

    def __post_init__(self) -> None:
        set_plan(self, "plan")

    def validate(self, ctx: Ctx) -> Self:
        """A plan ``ctx.known(id)`` already holds with the same digest is not checked again
        (every robot reports each plan, and the world holds it after the first): the known one
        is kept."""
        ctx.plan_id(self.id)
        if self.hops > len(ctx.roster):
            raise WireError(DropReason.BAD_FIELD, f"hops={self.hops} out of range")
        seen = None if ctx.known is None else ctx.known(self.id)
        if seen is not None and self.digest == seen.digest():
            return msgspec.structs.replace(self, plan=seen)
        ctx.plan(self.plan, self.digest)
        return self


class Bye(Body, frozen=True):
    """The answer to ``stop``."""

    KIND = "bye"


_Int = Annotated[int, Meta(ge=-(2**53), le=2**53)]
_Str = Annotated[str, Meta(max_length=128)]
_Flat = None | bool | _Int | Finite | _Str


class Event(Body, frozen=True):
    """Something a robot tells the world (rewire, obstacle sensed, no plan, ...): its kind,
    mission time and flat fields (None, bool, int, finite float, short str or a short list of
    those)."""

    KIND = "event"
    kind: Annotated[str, Meta(min_length=1, max_length=32)]
    t: Finite
    f: Annotated[dict[Name, _Flat | Annotated[list[_Flat], Meta(max_length=16)]],
                 Meta(max_length=MAX_EVENT_FIELDS - 2)]

    def flat(self) -> dict[str, Any]:
        """``{"kind", "t", **fields}``."""
        return {"kind": self.kind, "t": self.t, **self.f}


class Rewire(msgspec.Struct):
    """The fields of a ``rewire`` event the world's ledger reads (the others pass)."""

    robot: RobotId
    cause: Annotated[str, Meta(min_length=1, max_length=16)]
    seen_at: Finite
    done_at: Finite
    latency: Finite
    new: tuple[RobotId | None, RobotId | None]

    def validate(self, ctx: Ctx) -> Self:
        ctx.robot(self.robot)
        for r in self.new:
            if r is not None:
                ctx.robot(r, "new")
        return self
