"""Who has left the team, as one robot believes it: a neighbour gone is relayed as ``failure``
(with any robot the ring's walk skipped), another robot's claim is believed only if that
robot's token is gone for me too (:meth:`core.team.receipt.Receipt.claim`)."""

from __future__ import annotations

from typing import Any

from core.team.context import MemberContext
from core.team.receipt import Receipt, Refusal, Refused
from core.team.refusals import Refusals
from core.wire import messages as msg


class Failures:
    """The robots ``cx.me`` holds for failed (``failed``)."""

    def __init__(self, cx: MemberContext, *, receipt: Receipt, refusals: Refusals) -> None:
        self.cx, self.receipt, self.refusals = cx, receipt, refusals
        self.failed: set[int] = set()

    def on_claim(self, f: msg.Failure, origin: int) -> None:
        """Another robot (``origin``) says ``f.robot`` left: believed on my own evidence only."""
        if f.robot in self.failed:
            return
        cx = self.cx
        if self.receipt.claim(f.robot, cx.me, cx.tick.t, cx.net.token_up):
            self.failed.add(f.robot)
            return
        self.refusals.refuse(msg.FAILURE, Refusal(Refused.NO_EVIDENCE, "its token is up"),
                             (f.robot, origin), robot=f.robot, via=origin)

    def recheck(self) -> bool:
        """At my tick: the claims refused before, believed once the token is gone for me;
        whether any was."""
        cx = self.cx
        before = len(self.failed)
        self.failed.update(self.receipt.recheck_claims(cx.tick.t, self.failed, cx.net.token_up))
        return len(self.failed) > before

    def on_rewire(self, ev: Any) -> None:
        """A neighbour is gone (or back): relay ``failure`` for it and any the walk skipped."""
        net = self.cx.net
        if ev.cause in msg.FAILURE_CAUSES:
            # the robot that went, and any the walk skipped: the ring routes around them all
            for rid in dict.fromkeys([ev.robot, *net.gap()]):
                if rid not in self.failed:
                    self.failed.add(rid)
                    net.relay(msg.Failure(rid, ev.cause))
        else:
            self.failed.discard(ev.robot)
