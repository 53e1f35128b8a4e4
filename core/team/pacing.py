"""Realtime pacing of a robot's tree: how much of a tick it may grow for, and when.

A robot's per-tick work (the world's tick in, its state out, its neighbours' states in, the
controller, its command out) cannot wait; its DIMT-RRT tree can. In ``realtime`` the tree
grows, after the robot answered tick ``k``:

- for ``share · s · dt`` of CPU time: :func:`grow_share` (the team's trees together take at
  most a share ``f`` of the cores), scaled by ``s`` (:class:`Yield`: halved after each tick
  some robot answered late);
- in the window that :class:`TickPhase` gives: the end of the tick period, before tick
  ``k + 1`` is due. The start of every period is thus left to the answers of the whole team,
  which share the same cores.
"""

from __future__ import annotations

import math
import os
from collections import deque

CPU_SHARE = 0.25  # f, the share of the cores the team's trees may take together
GROW_FRACTION = 0.4  # the longest part of a tick a tree may grow in (its window)
PHASE_MARGIN = 0.1  # of dt: the tree stops this long before the next tick is due
PHASE_WINDOW = 40  # ticks over which the earliest arrival is taken


def usable_cores() -> int:
    """Cores this process may run on (its affinity mask; ``os.cpu_count()`` without one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def grow_share(grow_fraction: float, cpu_share: float, cores: int, team: int) -> float:
    """Realtime: the share of a tick ``dt`` a robot's tree may grow for,
    ``min(grow_fraction, f · cores / N)``.

    The ``N`` robots of a run share ``cores`` cores with the world, so their trees together
    take at most ``f`` of the machine (``N · share · dt <= f · cores · dt``); the rest is
    headroom for every robot's per-tick work (messages, controller, sensing), the world's tick
    and the Zenoh threads. With few robots per core the cap ``grow_fraction`` applies.
    """
    return min(grow_fraction, cpu_share * cores / max(1, team))


class Yield:
    """Realtime: the trees give way when the team falls behind.

    Every tick tells how many robots answered the previous one too late (the world counts
    them). A late tick halves the scale ``s`` of every robot's tree share; each tick without
    one gives back ``dt / planner.round`` of it (a full share again after a round of prompt
    answers). Whatever made the team late (its trees, a burst of messages, another program on
    the machine), the one part of a robot's work that can wait waits.
    """

    def __init__(self, recover_per_tick: float) -> None:
        if not recover_per_tick > 0:
            raise ValueError(f"recover_per_tick must be > 0, got {recover_per_tick}")
        self.recover = recover_per_tick
        self.scale = 1.0
        self.backoffs = 0

    def tick(self, late: int) -> float:
        """The scale after a tick that reports ``late`` robots late."""
        if late > 0:
            self.scale *= 0.5
            self.backoffs += 1
        else:
            self.scale = min(1.0, self.scale + self.recover)
        return self.scale


class TickPhase:
    """When the world's ticks arrive at this robot, and so when its tree may grow.

    The world sends tick ``k`` at ``t_0 + k·dt`` of its clock; it is taken here ``d_k >= 0``
    later (``d_k`` grows with the machine's load). The least ``arrival_k − k·dt`` over the
    last ``window`` ticks estimates ``t_0 + min d`` on this robot's clock, so tick ``k`` is
    due at ``due(k) = offset + k·dt``. After the answer to tick ``k`` the tree grows in
    :meth:`grow_window`: the last ``fraction`` of the period before ``due(k + 1)``, less a
    ``margin`` (both in units of ``dt``), never before ``now``.
    """

    def __init__(self, dt: float, *, fraction: float = GROW_FRACTION,
                 margin: float = PHASE_MARGIN, window: int = PHASE_WINDOW) -> None:
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        if not (0 <= margin < 1 and 0 < fraction <= 1 - margin):
            raise ValueError(f"need 0 <= margin < 1 and 0 < fraction <= 1 - margin, got "
                             f"fraction={fraction}, margin={margin}")
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.dt, self.fraction, self.margin = dt, fraction, margin
        self._offsets: deque[float] = deque(maxlen=window)
        self.offset = math.nan  # (no tick seen yet)

    def observe(self, k: int, arrival: float) -> None:
        """Tick ``k`` was taken at ``arrival`` (this robot's monotonic clock)."""
        self._offsets.append(arrival - k * self.dt)
        self.offset = min(self._offsets)

    def due(self, k: int) -> float:
        """When tick ``k`` is due here (nan before any tick)."""
        return self.offset + k * self.dt

    def grow_window(self, k: int, now: float) -> tuple[float, float]:
        """``(start, end)``: when the tree may grow after answering tick ``k``; ``start >=
        end`` when it may not (the answer came too late). Before any tick: from ``now`` on
        for ``fraction · dt``."""
        if math.isnan(self.offset):
            return now, now + self.fraction * self.dt
        end = self.due(k + 1) - self.margin * self.dt
        return max(now, end - self.fraction * self.dt), end
