"""The switch lead: the time from a commit to its switch that lets every robot hold the plan
first, the clock's rule over the round trips I measured (my bid sent -> the winner heard)."""

from __future__ import annotations

from collections import deque

from core.team.clock import Lockstep, Realtime

TRIPS = 8  # round trips remembered


class SwitchLead:
    """Robot's switch lead (s), measured on its last :data:`TRIPS` round trips."""

    def __init__(self, clock: Lockstep | Realtime) -> None:
        self.clock = clock
        self._sent: dict[int, float] = {}  # round -> when my bid went (s, wall)
        self._trips: deque[float] = deque(maxlen=TRIPS)  # s, bid sent -> winner received

    @property
    def seconds(self) -> float:
        return self.clock.lead(list(self._trips))

    def bid_sent(self, rnd: int, now: float) -> None:
        """My bid of round ``rnd`` went at ``now`` (only the last rounds are kept)."""
        self._sent[rnd] = now
        self._sent = {r: w for r, w in self._sent.items() if r >= rnd - 4}

    def winner_heard(self, rnd: int, same_epoch: bool) -> None:
        """The winner of round ``rnd`` is in: a round trip, if it answers my bid's epoch."""
        sent = self._sent.pop(rnd, None)
        if sent is not None and same_epoch:
            self._trips.append(self.clock.now() - sent)
