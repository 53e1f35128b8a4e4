"""The token protocol of the extended DMA-RRT (Algorithm 2, lines 9–20; Algorithm 3), pure.

One :class:`TokenState` per robot holds what it believes of the token (epoch, holder, the bids
of the round it decides); the robot feeds it what happened and carries out the :class:`Action`
values it returns. Rounds, winners and epochs: docs/protocol.md ("Winners and the token",
"Token epochs").
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from core.team.quorum import has_quorum, majority
from core.team.ring import walk
from core.wire.events import EventKind
from core.wire.messages import Bid, PlanId, Winner


@dataclass(frozen=True)
class SendBid:
    """Relay my bid for ``round`` to the holder I know: only the robots on its way there see
    it (:func:`core.team.ring.on_way`), not the whole ring."""

    bid: Bid

    @property
    def to(self) -> int | None:
        """The token holder the bid is for (None: every robot)."""
        return None if self.bid.holder is None else self.bid.holder.winner


@dataclass(frozen=True)
class SendWinner:
    """Relay ``winner`` (a decision, a re-send, or a regenerated token)."""

    winner: Winner


@dataclass(frozen=True)
class Commit:
    """Commit my improvement τ* of ``round`` (as holder, or as the announced winner:
    ``taken``, the token passed to me; with nothing to commit I say so, a ``winner`` of my own,
    so the holder that passed it waits no more)."""

    round: int
    taken: bool = False


@dataclass(frozen=True)
class Say:
    """Say something worth an event line (an event ``kind`` with its ``fields``)."""

    kind: str
    fields: dict[str, Any]


Action = SendBid | SendWinner | Commit | Say


@dataclass
class _Collection:
    """The holder's view of the round being decided."""

    epoch: int
    round: int
    base: PlanId | None
    expected: set[int]
    offers: dict[int, float | None] = field(default_factory=dict)
    deadline: float = math.inf


@dataclass
class _Pass:
    """A token I passed and have not yet seen taken."""

    winner: Winner
    next_retry: float


class TokenState:
    """What robot ``me`` believes of the token; see the module docstring.

    ``holder`` is the robot holding the token at the start (drawn from the seed).
    ``retry`` is the mission time between re-sends of an unacknowledged ``winner``.
    """

    def __init__(self, me: int, roster: Sequence[int], holder: int, *,
                 retry: float = 2.0) -> None:
        self.me = me
        self.roster = tuple(roster)
        self.epoch = 0
        self.holder = holder
        self.retry = retry
        self.last = (0, -1)  # (epoch, round) of the newest winner seen
        self.stale = 0  # messages of an older epoch (or round) ignored
        self._collect: _Collection | None = None
        self._early: dict[tuple[int, int], dict[int, Bid]] = {}
        self._pass: _Pass | None = None
        self._taken: set[tuple[int, int]] = set()  # (epoch, round) of tokens passed to me
        self._prev: int | None = None  # my ring predecessor, as last told by check_ring
        self._ring_known = False
        self._rnd = 0  # the newest round I ended

    @property
    def has_token(self) -> bool:
        return self.holder == self.me

    @property
    def collecting(self) -> bool:
        """Whether I hold the token and still wait for bids of a round."""
        return self._collect is not None

    # ------------------------------------------------------------------ round end / bids

    def end_round(self, rnd: int, base: PlanId | None, cost: float | None,
                  base_cost: float, alive: Iterable[int], *, t: float,
                  deadline: float) -> list[Action]:
        """My round ``rnd`` ended with ``cost(τ*)`` (None: no improvement) on plan ``base``.

        ``base_cost = cost(τ)`` (inf for a plan that does not reach the goal, after an
        e-stop). ``alive``: the robots I believe alive; ``deadline``: until when (caller's
        clock) the holder waits for their bids.
        """
        out: list[Action] = []
        self._rnd = max(self._rnd, rnd)
        if self._pass is not None and t >= self._pass.next_retry:
            self._pass.next_retry = t + self.retry
            out.append(SendWinner(self._pass.winner))
            out.append(Say(EventKind.TOKEN_RESENT, {"winner": self._pass.winner.winner,
                                              "epoch": self._pass.winner.epoch}))
        if not self.has_token:
            if base is not None:
                bid = None if cost is None or not math.isfinite(base_cost) else base_cost - cost
                seen = Winner(self.last[0], self.last[1], self.holder)
                out.append(SendBid(Bid(self.epoch, rnd, base, bid, cost, seen)))
            return out
        if self._collect is not None:  # the previous round was never decided: decide it now
            out += self.decide(force=True)
        expected = set(alive) - {self.me}
        col = _Collection(self.epoch, rnd, base, expected, {self.me: cost}, deadline)
        for sender, b in self._early.pop((self.epoch, rnd), {}).items():
            self._offer(col, b, sender)
        self._early = {k: v for k, v in self._early.items() if k[1] > rnd}
        self._collect = col
        return out + self.decide()

    def on_bid(self, bid: Bid, sender: int) -> list[Action]:
        """A relayed bid of robot ``sender`` (and the newest winner it saw, gossiped)."""
        if bid.epoch < self.epoch:
            self.stale += 1
            return []
        out: list[Action] = []
        h = bid.holder
        if h is not None and (h.epoch, h.round) > self.last:
            out += self.on_winner(h)  # a winner I missed (lost relay, or its sender died)
        return out + self._collect_bid(bid, sender)

    def _collect_bid(self, bid: Bid, sender: int) -> list[Action]:
        col = self._collect
        if col is not None and bid.epoch == col.epoch and bid.round == col.round:
            self._offer(col, bid, sender)
            return self.decide()
        if col is None or bid.round > col.round:  # before my own round end: keep it
            self._early.setdefault((bid.epoch, bid.round), {})[sender] = bid
            if len(self._early) > 8:
                self._early.pop(min(self._early))
        return []

    @staticmethod
    def _offer(col: _Collection, bid: Bid, sender: int) -> None:
        """Record ``sender``'s answer; a bid grown on another plan than mine counts as none."""
        ok = bid.cost is not None and bid.base == col.base
        col.offers[sender] = bid.cost if ok else None

    def lost(self, robots: Iterable[int]) -> list[Action]:
        """``robots`` left the team: the round I decide waits for their bids no more (it is
        decided once the others' are in: a death closes the wait, not a clock)."""
        col = self._collect
        if col is None:
            return []
        col.expected -= set(robots)
        return self.decide()

    def expire(self, now: float) -> list[Action]:
        """Decide the collected round if its deadline (caller's clock) has passed: in lockstep
        a failsafe (a frozen robot), in realtime the bid wait."""
        col = self._collect
        if col is not None and now >= col.deadline:
            return self.decide(force=True)
        return []

    def decide(self, force: bool = False) -> list[Action]:
        """Pick the round's winner once every expected bid is in (or ``force``)."""
        col = self._collect
        if col is None or not (force or col.expected <= col.offers.keys()):
            return []
        self._collect = None
        quorate = has_quorum(self.roster, col.offers)  # (docs/protocol.md: no split brain)
        bids = {r: c for r, c in col.offers.items() if c is not None and quorate}
        winner = min(bids, key=lambda r: (bids[r], r)) if bids else self.me
        w = Winner(col.epoch, col.round, winner)
        self.last = max(self.last, (col.epoch, col.round))
        out: list[Action] = [SendWinner(w), Say(EventKind.ROUND, {
            "round": col.round, "epoch": col.epoch, "bids": len(bids),
            "answers": len(col.offers) - 1, "expected": len(col.expected),
            "winner": winner, "cost": bids.get(winner), "timed_out": force})]
        if not quorate:  # a minority side: it keeps the token and follows the last τ
            out.append(Say(EventKind.NO_QUORUM, {
                "round": col.round, "epoch": col.epoch, "answered": sorted(col.offers),
                "needed": majority(self.roster), "roster": len(self.roster)}))
        if winner == self.me:
            if bids:
                out.append(Commit(col.round))
            return out
        self.holder = winner
        self._pass = _Pass(w, -math.inf)
        out.append(Say(EventKind.TOKEN_PASSED, {"to": winner, "epoch": col.epoch,
                                          "round": col.round}))
        return out

    def arm_retry(self, t: float) -> None:
        """Start the re-send clock of a token just passed (mission time ``t``)."""
        if self._pass is not None and self._pass.next_retry == -math.inf:
            self._pass.next_retry = t + self.retry

    # ------------------------------------------------------------------ winners

    def on_winner(self, w: Winner) -> list[Action]:
        """A relayed ``winner`` (a pass, a heartbeat, or a regenerated token)."""
        key = (w.epoch, w.round)
        if w.winner == self.me and key in self._taken:
            return []  # a re-send of a token I already took
        if w.epoch < self.epoch or key < self.last:
            self.stale += 1
            return []
        out: list[Action] = []
        if self._pass is not None and (
                w.epoch > self._pass.winner.epoch or w.round > self._pass.winner.round):
            self._pass = None  # the token moved on
        if w.epoch > self.epoch:
            self.epoch = w.epoch
            self._collect = None
            self._pass = None
        self.last = max(self.last, (w.epoch, w.round))
        was_mine = self.has_token
        self.holder = w.winner
        if w.winner == self.me and not was_mine:
            self._taken.add(key)
            out.append(Say(EventKind.TOKEN_TAKEN, {"epoch": w.epoch, "round": w.round}))
            out.append(Commit(w.round, taken=True))
        elif was_mine and w.winner != self.me:
            self._collect = None  # a newer epoch took the token from me
            out.append(Say(EventKind.TOKEN_YIELDED, {"to": w.winner, "epoch": w.epoch}))
        if self._ring_known and w.winner != self.me:  # passed to a robot the ring skipped?
            out += self.check_ring(self._prev, rnd=max(self._rnd, w.round))
        return out

    # ------------------------------------------------------------------ regeneration

    def check_ring(self, prev: int | None, *, rnd: int) -> list[Action]:
        """After a ring change: regenerate the token if its holder lies in my gap.

        My gap is the robots strictly between ``prev`` and me, walking backwards: the ring
        skipped them, so they are dead, and no other robot has them in its gap.
        """
        self._prev, self._ring_known = prev, True
        self._rnd = max(self._rnd, rnd)
        if self.has_token or self.holder not in gap(self.roster, self.me, prev):
            return []
        lost = self.holder
        self.epoch = next_epoch(self.epoch, self.roster.index(self.me), len(self.roster))
        self.holder = self.me
        self._collect = None
        self._pass = None
        w = Winner(self.epoch, self._rnd, self.me)
        self.last = max(self.last, (self.epoch, self._rnd))
        return [SendWinner(w), Say(EventKind.TOKEN_REGENERATED,
                                     {"epoch": self.epoch, "lost": lost, "round": self._rnd})]


def next_epoch(epoch: int, slot: int, n: int) -> int:
    """The epoch a robot (``slot``: its index on a roster of ``n``) regenerates after ``epoch``.

    ``(⌊epoch/n⌋ + 1)·n + slot``: larger than ``epoch`` and distinct for every robot.
    """
    return (epoch // n + 1) * n + slot


def gap(roster: Sequence[int], me: int, prev: int | None) -> list[int]:
    """Robots strictly between ``prev`` and ``me`` walking backwards (all others if alone)."""
    out = []
    for rid in walk(roster, me, -1):
        if rid == prev:
            break
        out.append(rid)
    return out
