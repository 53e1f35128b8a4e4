"""A robot's part in the bid convergecast (docs/protocol.md, "Bids"): my bid sent toward the
holder, a bundle from behind checked bid by bid and passed on, bundles that waited long enough
sent on without the rest (the routing itself is :mod:`core.team.convergecast`'s)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable

from core.team.context import MemberContext
from core.team.convergecast import Convergecast, TellBids
from core.team.planbook import PlanBook
from core.team.protocol import Action, SendBid, TokenState
from core.team.receipt import Receipt
from core.team.refusals import Refusals
from core.wire import messages as msg


class Bidding:
    """Robot ``cx.me``'s bids on their way to the holder; ``do`` carries out the token
    protocol's actions a bid brings."""

    def __init__(self, cx: MemberContext, roster: list[int], *, book: PlanBook,
                 proto: TokenState, receipt: Receipt, refusals: Refusals,
                 do: Callable[[list[Action]], None]) -> None:
        self.cx, self.book, self.proto, self.receipt = cx, book, proto, receipt
        self.refusals, self.do = refusals, do
        self.cast = Convergecast(cx.me, roster)

    def send(self, a: SendBid) -> None:
        """My bid, toward the holder it is for (none named: nobody to send it to)."""
        if a.to is not None:
            self._tell(self.cast.send(a.bid.round, a.to, a.bid, self.cx.net.neighbours,
                                      self._deadline()))

    def on_bundle(self, bundle: msg.BidBundle, via: int) -> None:
        """A bundle from the neighbour behind me: every bid in it is for the holder and for
        the robots on the way (they learn the newest winner from it); then it goes on."""
        cx, book = self.cx, self.book
        bids = {}
        for sender, bid in bundle.bids:
            bad = self.receipt.bid(bid, book.plan, book.id, book.epoch(self.proto.epoch),
                                   cx.tick.t)
            if bad is not None:
                self.refusals.refuse(msg.BIDS, bad, (sender, bid.epoch, bid.round), robot=sender)
                continue
            bids[sender] = bid
            self.do(self.proto.on_bid(bid, sender))
        if bundle.to == cx.me or not bids:
            return
        rounds = {bid.round for bid in bids.values()}
        self._tell(self.cast.on_bundle(bundle.to, bids, rounds, via, cx.net.neighbours,
                                       self._deadline()))

    def expire(self, now: float) -> None:
        """Bundles that waited long enough go on (lockstep: a failsafe, counted)."""
        self._tell(self.cast.expire(now, self.cx.net.neighbours))
        self.cx.stats.bundle_timeouts = self.cast.timeouts
        if self.cx.clock.lockstep:
            self.cx.stats.failsafes["bundle_wait"] = self.cast.timeouts

    def rewired(self, gone: set[int]) -> None:
        """The ring routes around ``gone``: what I told them goes to their replacements
        (:meth:`Convergecast.rewired`)."""
        net = self.cx.net
        self._tell(self.cast.rewired(net.neighbours, gone, net.link_confirmed))

    def relink(self) -> None:
        """Bundles told again once the new neighbour is wired to me
        (:meth:`Convergecast.retell`)."""
        net = self.cx.net
        self._tell(self.cast.retell(net.neighbours, net.link_confirmed))

    def _deadline(self) -> float:
        clock = self.cx.clock
        return clock.now() + clock.bundle_wait()

    def _tell(self, tells: list[TellBids]) -> None:
        for tb in tells:
            with contextlib.suppress(ValueError):  # (a rewire took it away just now)
                bundle = msg.BidBundle(tb.to, tuple(tb.bids.items()))
                self.cx.net.tell(tb.nb, bundle)
