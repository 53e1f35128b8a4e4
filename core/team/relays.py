"""Where a robot's relays go: each kind read and handed to the part that takes it; in
lockstep, a plan or ``O_new`` sent at a tick I have not taken yet waits until I take it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from core.team.context import MemberContext
from core.wire import messages as msg
from core.wire.codec import DropReason, WireError

MAX_HELD = 64  # relays held for a tick of mine still to come


@dataclass(frozen=True)
class RelayHandlers:
    """The parts that take each kind of relay (the relay itself and its typed body)."""

    plan: Callable[[Any, msg.PlanMsg], None]
    obstacles: Callable[[Any, msg.ObstaclesMsg], None]
    failure: Callable[[msg.Failure, int], None]  # (the claim, its origin)
    bids: Callable[[msg.BidBundle, int], None]  # (the bundle, the neighbour it came via)
    winner: Callable[[msg.Winner, int], None]  # (the winner, its origin)


class Relays:
    """The relays of robot ``cx.me``: read, held for my tick if need be, handed on."""

    def __init__(self, cx: MemberContext, handlers: RelayHandlers) -> None:
        self.cx, self.handlers = cx, handlers
        self._held: list[tuple[Any, msg.PlanMsg | msg.ObstaclesMsg]] = []  # tagged after k

    @property
    def held(self) -> int:
        """How many relays wait for a tick of mine still to come."""
        return len(self._held)

    def on_relay(self, r: Any) -> None:
        """A relay of the team (a bad one raises :class:`WireError`: dropped and counted)."""
        cx, on = self.cx, self.handlers
        if r.kind in (msg.PLAN, msg.OBSTACLES):
            body = r.msg  # (read once, as its kind's struct, by the transport)
            assert isinstance(body, msg.PlanMsg | msg.ObstaclesMsg)
            if cx.clock.lockstep and body.k > cx.tick.k:
                if len(self._held) >= MAX_HELD:  # (no lockstep robot runs that far ahead)
                    raise WireError(DropReason.QUEUE_FULL, f"relay of tick {body.k}")
                self._held.append((r, body))  # (the sender took tick k before I did)
            else:
                self._apply(r, body)
        elif r.kind == msg.FAILURE:
            on.failure(r.msg, r.origin)
        elif r.kind == msg.BIDS:
            on.bids(r.msg, r.via)
        elif r.kind == msg.WINNER:
            on.winner(r.msg, r.origin)
        else:
            raise WireError(DropReason.UNKNOWN_KIND, r.kind)

    def took_tick(self) -> None:
        """My tick ``k`` is taken: the relays tagged ``<= k`` that waited for it, in order.

        In the sim every robot takes tick ``k`` before any relay sent while taking it reaches
        it; holding them here makes a lockstep run obey the same rule whatever the timing."""
        k = self.cx.tick.k
        due = [(r, b) for r, b in self._held if b.k <= k]
        self._held = [(r, b) for r, b in self._held if b.k > k]
        for r, b in due:
            self._apply(r, b)

    def _apply(self, r: Any, body: msg.PlanMsg | msg.ObstaclesMsg) -> None:
        if isinstance(body, msg.PlanMsg):
            self.handlers.plan(r, body)
        else:
            self.handlers.obstacles(r, body)
