"""What a robot knows of its two ring neighbours' states, pure.

A neighbour's latest state (its angle ``φ``, its tick and its plan id) comes read and checked
by the transport (:func:`core.wire.relay.parse_state`: a bad one never gets here). For a tick's
answer, a neighbour is waited for until its state of that tick is in, unless it timed out
before and stayed silent since (a stale neighbour is not waited for again until it speaks).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

from core.wire import messages as msg

Latest = tuple[int, msg.State | None]  # (state seq, its state)


class Neighbourhood:
    """The neighbours' latest states as one robot reads them."""

    def __init__(self, roster: Sequence[int]) -> None:
        self.roster = list(roster)
        self._last: dict[int, Any] = {}  # neighbour -> its latest NeighbourState
        self._stale: dict[int, int | None] = {}  # neighbour -> state seq when it timed out
        self._confirmed: set[int] = set()

    def update(self, states: dict[int, Any]) -> None:
        """The latest states a poll handed back."""
        self._last = states

    def latest(self, rid: int) -> Latest | None:
        """``(seq, state)`` of a neighbour's latest state."""
        ns = self._last.get(rid)
        return None if ns is None else (ns.seq, ns.state)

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
