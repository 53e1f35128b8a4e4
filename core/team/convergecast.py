"""The bid convergecast, pure: a round's bids travel to the holder as one bundle per robot.

A bid goes to the holder along the shorter way round the ring. When a neighbour's bids come
through me, one bundle goes on with theirs and mine: I hold mine for theirs (bounded), or
theirs came first and wait for mine. Every method returns the :class:`TellBids` to send to a
neighbour; the caller does the I/O. Neighbours are passed in (they change with rewires).

Nothing here waits on a clock to be correct: a bundle told to a neighbour that then died is
told again to the new neighbour on that side (:meth:`Convergecast.rewired`), and a bundle
held for the bids of a neighbour that died now waits for the new one, whose bundle comes the
same way. The deadline a bundle carries is a failsafe (a frozen neighbour), counted in
``timeouts``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from core.team.ring import on_way
from core.wire.team_msgs import Bid

Neighbours = tuple[int | None, int | None]
Bodies = dict[int, Bid]  # robot -> its bid


@dataclass(frozen=True)
class TellBids:
    """Tell ``bids`` (for holder ``to``) to my neighbour ``nb``."""

    nb: int
    to: int
    bids: Bodies


@dataclass
class _Bundle:
    """Bids of a round on their way to holder ``to``, held until ``deadline``: mine, waiting
    for the bundle of the neighbour ``behind`` me, or that bundle, come before my own bid."""

    to: int
    bids: Bodies
    behind: int
    deadline: float


class Convergecast:
    """The bundles robot ``me`` holds, by round."""

    def __init__(self, me: int, roster: Sequence[int]) -> None:
        self.me = me
        self.roster = list(roster)
        self._bundles: dict[int, _Bundle] = {}
        self._told: dict[int, list[TellBids]] = {}  # round -> bundles I told (told again if
        # their neighbour dies before the round is decided: :meth:`rewired`)
        self.bid_round = -1  # the last round I bid in
        self.timeouts = 0  # bundles that went on without the bids behind them (a failsafe)
        self.retold = 0  # bundles told again after the neighbour they went to died
        self._retell: list[tuple[int, TellBids]] = []  # (round, tell) for a neighbour not yet
        # wired to me (its subscription to my keys may not be up yet: told once it is)

    def behind(self, to: int, nbs: Neighbours) -> int | None:
        """My neighbour whose way to robot ``to`` passes through me, if any."""
        for nb in nbs:
            if nb is not None and nb != to and on_way(self.roster, nb, to, self.me):
                return nb
        return None

    def _pass(self, rnd: int | None, to: int, bids: Bodies, nbs: Neighbours) -> list[TellBids]:
        """To my neighbour toward holder ``to`` (the holder itself, at the end); remembered
        by round, for :meth:`rewired`. The neighbour on the way's side goes first: with dead
        robots on the other arc the holder can be my neighbour that way too, and the robot
        that expects my bids behind it (:meth:`behind`) is on the way's side."""
        n = len(self.roster)
        ahead = (self.roster.index(to) - self.roster.index(self.me)) % n
        side = nbs[1] if ahead <= n - ahead else nbs[0]  # (next on the increasing way)
        for nb in (side, *(nb for nb in nbs if nb != side)):
            if nb is not None and (nb == to or on_way(self.roster, self.me, to, nb)):
                tell = TellBids(nb, to, bids)
                if rnd is not None:
                    self._told.setdefault(rnd, []).append(tell)
                    for old in [r for r in self._told if r < rnd - 1]:
                        del self._told[old]  # (a round is decided within its tick)
                return [tell]
        return []

    def send(self, rnd: int, to: int, mine: Bid, nbs: Neighbours,
             deadline: float) -> list[TellBids]:
        """My bid of round ``rnd`` for holder ``to``."""
        self.bid_round = max(self.bid_round, rnd)
        own = {self.me: mine}
        behind = self.behind(to, nbs)
        held = self._bundles.pop(rnd, None)
        if held is not None and held.to == to and held.behind == behind:
            return self._pass(rnd, to, {**held.bids, **own}, nbs)  # theirs came first
        out = [] if held is None else self._pass(rnd, held.to, held.bids, nbs)
        if behind is None:  # nobody's bids come through me
            return out + self._pass(rnd, to, own, nbs)
        self._bundles[rnd] = _Bundle(to, own, behind, deadline)
        return out

    def on_bundle(self, to: int, bodies: Bodies, rounds: set[int], via: int, nbs: Neighbours,
                  deadline: float) -> list[TellBids]:
        """A bundle for holder ``to`` (not me) from neighbour ``via``: on it goes, with my own
        bids when I was waiting for it, or held for mine when it came first."""
        rnd = next(iter(rounds)) if len(rounds) == 1 else None
        held = None if rnd is None else self._bundles.get(rnd)
        if (held is not None and rnd is not None and held.behind == via and held.to == to
                and self.me in held.bids):
            del self._bundles[rnd]  # I was waiting for it
            return self._pass(rnd, to, {**bodies, **held.bids}, nbs)
        if (held is None and rnd is not None and rnd > self.bid_round
                and via == self.behind(to, nbs)):
            # here before my own bid of that round (my tick is behind theirs): wait for it
            self._bundles[rnd] = _Bundle(to, bodies, via, deadline)
            return []
        return self._pass(rnd, to, bodies, nbs)

    def expire(self, now: float, nbs: Neighbours) -> list[TellBids]:
        """Bundles whose wait is over go on without the bids behind them (they are late)."""
        out: list[TellBids] = []
        for rnd in [r for r, b in self._bundles.items() if now >= b.deadline]:
            b = self._bundles.pop(rnd)
            self.timeouts += 1
            out += self._pass(rnd, b.to, b.bids, nbs)
        return out

    def rewired(self, nbs: Neighbours, gone: set[int],
                wired: Callable[[int], bool] = lambda _nb: True) -> list[TellBids]:
        """The ring routes around ``gone`` now (my neighbours are ``nbs``): what I told a
        robot of ``gone`` is told again, to the neighbour that took its place; a bundle I hold
        for the bids of a robot of ``gone`` waits for the new neighbour behind me (whose
        bundle, told to the dead robot, comes again the same way), or goes on when nobody's
        bids come through me any more. Bundles for a holder of ``gone`` are dropped: its
        token is regenerated in a new epoch, and the round with it. A bundle for a neighbour
        not yet ``wired`` to me (its state does not name me yet) waits for :meth:`retell`."""
        out: list[TellBids] = []
        for rnd in sorted(self._told):
            lost = [tb for tb in self._told[rnd] if tb.nb in gone]
            self._told[rnd] = [tb for tb in self._told[rnd] if tb.nb not in gone]
            for tb in lost:
                if tb.to not in gone:
                    self.retold += 1
                    self._retell.append((rnd, tb))
        out += self.retell(nbs, wired)
        for rnd in sorted(self._bundles):
            b = self._bundles[rnd]
            if b.to in gone:
                del self._bundles[rnd]
            elif b.behind in gone and self.me in b.bids:  # (else it waits for my own bid)
                behind = self.behind(b.to, nbs)
                if behind is None:
                    del self._bundles[rnd]
                    out += self._pass(rnd, b.to, b.bids, nbs)
                else:
                    b.behind = behind
        return out

    def retell(self, nbs: Neighbours, wired: Callable[[int], bool]) -> list[TellBids]:
        """The bundles :meth:`rewired` holds for the neighbour that took a dead one's place,
        told once that neighbour is wired to me (its state names me)."""
        out: list[TellBids] = []
        keep: list[tuple[int, TellBids]] = []
        for rnd, tb in self._retell:
            if rnd < self.bid_round - 1:
                continue  # (long decided)
            nb = next((n for n in nbs if n is not None
                       and (n == tb.to or on_way(self.roster, self.me, tb.to, n))), None)
            if nb is None:
                continue
            if wired(nb):
                out += self._pass(rnd, tb.to, tb.bids, nbs)
            else:
                keep.append((rnd, tb))
        self._retell = keep
        return out

