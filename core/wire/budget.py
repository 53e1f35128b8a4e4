"""A CPU budget per relay origin (issue 25): what reading one origin's relays may cost a
receiver, in CPU seconds, refilled at a steady rate (a token bucket of seconds). The relay
reader (:class:`core.wire.relay.RelayReader`) asks it after the origin's signature checked out
and before the body is read, and charges it what the read took; over its budget, an origin's
relays are dropped (``cpu_budget``), neither read nor forwarded, so a flood of plans that are
valid but heavy costs its neighbours a bounded share of a CPU and the rest of the ring nothing.

Pure: the shell gives the clocks (``now``: wall time for the refill, ``cpu``: the thread's CPU
time for the charge); the in-process sim has none (its robots are its own)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

CPU_SHARE = 0.05  # of a CPU one origin's relays may cost a receiver, steadily
CPU_BURST = 0.2  # s of CPU it may take at once (an honest robot's relays take a few ms a second)


@dataclass
class CpuBudget:
    """Per origin: CPU s left, refilled at ``share`` s a second up to ``burst``."""

    now: Callable[[], float]
    cpu: Callable[[], float]
    share: float = CPU_SHARE
    burst: float = CPU_BURST
    _left: dict[int, tuple[float, float]] = field(default_factory=dict)  # origin -> (s, at)
    spent_s: float = 0.0  # CPU s charged in all

    def allow(self, origin: int) -> bool:
        """Whether ``origin`` has CPU left for one more read (refilled first)."""
        return self._refill(origin) > 0.0

    def charge(self, origin: int, seconds: float) -> None:
        left = self._refill(origin)
        self._left[origin] = (left - max(0.0, seconds), self.now())
        self.spent_s += max(0.0, seconds)

    def _refill(self, origin: int) -> float:
        t = self.now()
        left, at = self._left.get(origin, (self.burst, t))
        left = min(self.burst, left + self.share * max(0.0, t - at))
        self._left[origin] = (left, t)
        return left
