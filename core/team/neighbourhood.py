"""What a robot knows of its two ring neighbours' states, pure: parsed once, checked once.

A neighbour's latest state (its angle ``φ``, its tick and its plan id) is parsed when it
changes (a bad one is counted and read as none). For a tick's answer, a neighbour is waited
for until its state of that tick is in, unless it timed out before and stayed silent since
(a stale neighbour is not waited for again until it speaks).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

from core.wire import messages as msg
from core.wire.codec import DropCounter, WireError

Latest = tuple[int, msg.State | None]  # (state seq, parsed state or None if bad)


class Neighbourhood:
    """The neighbours' latest states as one robot reads them."""

    def __init__(self, roster: Sequence[int], drops: DropCounter) -> None:
        self.roster = list(roster)
        self._ctx = msg.Ctx(self.roster)
        self.drops = drops
        self._last: dict[int, Any] = {}  # neighbour -> its latest NeighbourState
        self._parsed: dict[int, tuple[int, str, msg.State | None]] = {}
        self._stale: dict[int, int | None] = {}  # neighbour -> state seq when it timed out
        self._confirmed: set[int] = set()

    def update(self, states: dict[int, Any]) -> None:
        """The latest states a poll handed back."""
        self._last = states

    def latest(self, rid: int) -> Latest | None:
        """``(seq, parsed state or None if bad)`` of a neighbour's latest state, cached."""
        ns = self._last.get(rid)
        if ns is None:
            return None
        cached = self._parsed.get(rid)
        if cached is not None and cached[0] == ns.seq and cached[1] == ns.incarnation:
            return ns.seq, cached[2]
        try:
            st: msg.State | None = msg.read(msg.State, ns.body, self._ctx)
        except WireError as err:
            self.drops.add(err.reason)
            st = None
        self._parsed[rid] = (ns.seq, ns.incarnation, st)
        return ns.seq, st

    def states(self, nbs: Iterable[int | None]) -> dict[int, msg.State]:
        """The current neighbours' latest valid states."""
        out = {}
        for r in nbs:
            got = None if r is None else self.latest(r)
            if got is not None and got[1] is not None:
                out[r] = got[1]
        return out

    def waiting(self, nbs: Iterable[int], k: int) -> tuple[list[int], dict[int, Latest | None]]:
        """The neighbours whose state of tick ``k`` is still to come, and the latest of each."""
        latest = {r: self.latest(r) for r in nbs}
        waiting = []
        for r, st in latest.items():
            if st is not None and st[1] is not None and st[1].k >= k:
                self._stale.pop(r, None)  # fresh
            elif not (r in self._stale and self._stale[r] == (st[0] if st else None)):
                waiting.append(r)  # (a neighbour that timed out and stayed silent is not)
        return waiting, latest

    def timed_out(self, waiting: list[int], latest: dict[int, Latest | None]) -> None:
        """These were waited for in vain: stale until they speak again."""
        for r in waiting:
            st = latest[r]
            self._stale[r] = st[0] if st else None

    def forget(self, rid: int) -> None:
        self._stale.pop(rid, None)

    def newly_confirmed(self, nbs: Iterable[int | None],
                        link_confirmed: Callable[[int], bool]) -> bool:
        """Whether a neighbour first showed (in its state) that it is wired to me.

        Its state lists me only after it subscribed to my keys, so a state I publish from now
        on reaches it; the one I published before (for this tick) may have been missed.
        """
        current = {r for r in nbs if r is not None}
        self._confirmed &= current
        fresh = [r for r in current - self._confirmed if link_confirmed(r)]
        self._confirmed.update(fresh)
        return bool(fresh)


def angles(latest: dict[int, Latest | None]) -> dict[int, float]:
    """The neighbours' angles ``φ`` from their latest valid states."""
    return {r: st[1].phi for r, st in latest.items()
            if st is not None and st[1] is not None and st[1].phi is not None}
