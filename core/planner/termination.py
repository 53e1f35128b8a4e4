"""When a DIMT-RRT growth call stops: its iteration budget, its deadline, or a full tree.

An iteration budget makes a tree depend only on its seed (lockstep runs); a deadline on a clock
(wall or CPU time) serves realtime rounds. Either is checked between batches of samples, so
the budget is met exactly and a deadline overrun by at most one batch.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass
class Termination:
    """The stop rule of one :meth:`core.planner.rrt.DimtRRT.grow` call.

    ``iterations``: samples to draw (None: no budget); ``deadline``: stop once ``clock()``
    reaches it (None: none); ``max_nodes``: stop once the tree holds that many; ``batch``:
    samples drawn at a time.
    """

    iterations: int | None
    deadline: float | None
    max_nodes: int
    batch: int
    clock: Callable[[], float] = time.monotonic
    done: int = 0  # samples handed out so far

    def next_batch(self, size: int) -> int:
        """How many samples to draw next for a tree of ``size`` nodes (0: stop)."""
        if self.iterations is not None and self.done >= self.iterations:
            return 0
        if self.deadline is not None and self.clock() >= self.deadline:
            return 0
        if size >= self.max_nodes:
            return 0
        k = self.batch if self.iterations is None else min(self.batch, self.iterations - self.done)
        self.done += k
        return k
