"""The messages between robots, one struct each (see :mod:`core.wire.messages`).

Every tick a robot tells its two neighbours its :class:`State`. Team-wide relays are the four
messages of Algorithm 3 (:class:`PlanMsg`, :class:`Bid` in :class:`BidBundle` s,
:class:`Winner`, :class:`ObstaclesMsg`) plus membership (:class:`Failure`).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Self, get_args

from msgspec import Meta

from core.wire.fields import (
    MAX_ROBOTS,
    Attestations,
    Body,
    Count,
    CountOrUnset,
    Ctx,
    Digest,
    Finite,
    Obstacles,
    PlanField,
    PlanId,
    Positive,
    RobotId,
    bad,
    set_obstacles,
    set_plan,
)

PlanReason = Literal["first", "improve", "estop", "hold"]  # hold: rest at x_0, searching
FailureCause = Literal["delete", "missing", "vanished"]
PLAN_REASONS: tuple[str, ...] = get_args(PlanReason)
FAILURE_CAUSES: tuple[str, ...] = get_args(FailureCause)


class State(Body, frozen=True):
    """A neighbour's per-tick state: its tick (-1 before the mission), its estimated angle φ
    and its plan."""

    KIND = "state"
    k: CountOrUnset
    phi: Annotated[float, Meta(ge=-8 * math.pi, le=8 * math.pi)] | None
    plan: PlanId | None

    def validate(self, ctx: Ctx) -> Self:
        ctx.plan_id(self.plan)
        return self


class PlanMsg(Body, frozen=True):
    """τ_new: it equals ``base`` before ``t_switch``; a robot adopts it only if ``id`` is newer
    than its own. ``k``: the tick it was committed in (-1: before the mission); a lockstep
    robot applies it only once it took its own tick ``k``."""

    KIND = "plan"
    id: PlanId
    digest: Digest
    base: PlanId | None
    t_switch: Finite
    cost: Finite
    reason: PlanReason
    plan: PlanField
    k: CountOrUnset = -1

    def __post_init__(self) -> None:
        set_plan(self, "plan")

    def validate(self, ctx: Ctx) -> Self:
        ctx.plan(self.plan, self.digest)
        if abs(self.cost - self.plan.cost()) > 1e-6 * (1.0 + abs(self.cost)):
            raise bad("plan cost does not match the plan")
        ctx.plan_id(self.id)
        ctx.plan_id(self.base)
        return self


class Winner(Body, frozen=True):
    """The token passes to ``winner`` (as a bid's ``holder``, round -1 names the token's first
    holder; a winner message names a round >= 0)."""

    KIND = "winner"
    epoch: Count
    round: CountOrUnset
    winner: RobotId

    def validate(self, ctx: Ctx) -> Self:
        if self.round < 0:
            raise bad(f"winner round={self.round} out of range")
        ctx.robot(self.winner, "winner")
        return self


class Bid(Body, frozen=True):
    """``bid = cost(τ) − cost(τ*)`` and ``cost = cost(τ*)``, both None for "no bid"
    (Algorithm 2, lines 12 and 15); ``bid`` is None too when ``τ`` does not reach the goal
    (after an e-stop ``cost(τ)`` is infinite): the holder ranks by ``cost``, which for bids
    grown on one ``base`` is the same order. ``holder`` is the newest winner the bidder saw:
    a robot that missed it learns it from the others' bids."""

    epoch: Count
    round: Count
    base: PlanId
    bid: Positive | None
    cost: Positive | None
    holder: Winner | None

    def __post_init__(self) -> None:
        if self.bid is not None and self.cost is None:
            raise ValueError("a bid needs the cost of its plan")

    def validate(self, ctx: Ctx) -> Self:
        ctx.plan_id(self.base)
        if self.holder is not None:
            ctx.robot(self.holder.winner, "holder")
        return self


class BidBundle(Body, frozen=True):
    """Bids on their way to the token holder ``to``: ``(robot, its bid)``, one per robot, told by
    one robot to its neighbour toward the holder, which adds its own and those of the robots
    behind it (a convergecast: ``N − 1`` messages a round instead of one per bid per hop)."""

    KIND = "bids"
    to: RobotId
    bids: Annotated[tuple[tuple[RobotId, Bid], ...], Meta(min_length=1, max_length=MAX_ROBOTS)]

    def validate(self, ctx: Ctx) -> Self:
        if len(self.bids) > len(ctx.roster):
            raise bad("bids is not a list of 1 to N entries")
        if len({r for r, _ in self.bids}) != len(self.bids):
            raise bad("two bids of one robot in a bundle")
        for r, b in self.bids:
            ctx.robot(r)
            b.validate(ctx)
        ctx.robot(self.to, "to")
        return self


class ObstaclesMsg(Body, frozen=True):
    """O_new: obstacles a robot sensed that the team did not know, in its tick ``k`` (applied
    as a :class:`PlanMsg` tagged ``k`` is). ``att``: the world's attestation of each of
    ``obs``, added by the origin's shell from the world's ticks (the core leaves it empty and
    never reads it); a receiver's shell drops an ``O_new`` without a valid one for each."""

    KIND = "obstacles"
    obs: Obstacles
    k: CountOrUnset = -1
    att: Attestations = ()

    def __post_init__(self) -> None:
        set_obstacles(self, "obs")


class Failure(Body, frozen=True):
    """A neighbour's token went away."""

    KIND = "failure"
    robot: RobotId
    cause: FailureCause

    def validate(self, ctx: Ctx) -> Self:
        ctx.robot(self.robot)
        return self
