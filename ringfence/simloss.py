"""Message loss in the in-process ring (``ringfence sim --drop-rate P``), as ``ringfence run
--drop-rate P`` injects it: every robot loses a fraction ``P`` of its relay publications at the
sender, originated or forwarded.

A relay of the real ring travels both ways round, each robot publishing it once to both its
neighbours; a publication lost at its sender is lost for everyone beyond it on that side. So a
receiver gets a relay when every robot on one of the two ways from the origin to it (the origin
included, the receiver not) published it. Each publication's fate is one draw of
``(seed, publisher, origin, seq)``, the same whichever receiver asks, so a robot lost for one
receiver is lost for all beyond it. The in-process ring delivers what is not lost at once (its
``delay`` hook: a lost copy is held forever). Tells (to a neighbour only) are not dropped.
"""

from __future__ import annotations

import math
from typing import Any

_MASK = (1 << 64) - 1


def _mix(x: int) -> int:
    """splitmix64's finaliser: a well spread 64-bit hash of ``x``."""
    x = (x + 0x9E3779B97F4A7C15) & _MASK
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK
    return x ^ (x >> 31)


def draw(seed: int, publisher: int, origin: int, seq: int) -> float:
    """The uniform draw in [0, 1) of one publication."""
    h = seed & _MASK
    for v in (publisher, origin, seq):
        h = _mix(h ^ (v & _MASK))
    return h / 2.0 ** 64


class SenderLoss:
    """The ``delay`` hook of a :class:`core.team.memnet.MemNet` that loses relay copies (held
    forever: ``inf``) as lost publications would; ``lost`` counts the lost publications."""

    def __init__(self, net: Any, rate: float, seed: int) -> None:
        if not 0.0 <= rate < 1.0:
            raise ValueError(f"drop rate must be in [0, 1), got {rate}")
        self.net, self.rate, self.seed = net, rate, seed
        self._lost: set[tuple[int, int, int]] = set()

    @property
    def lost(self) -> int:
        return len(self._lost)

    def _published(self, x: int, origin: int, seq: int) -> bool:
        if draw(self.seed, x, origin, seq) < self.rate:
            self._lost.add((x, origin, seq))
            return False
        return True

    def __call__(self, origin: int, receiver: int, kind: str, seq: int) -> float:
        ring = [r for r in self.net.roster if r in self.net.alive or r == origin]
        n, i, j = len(ring), ring.index(origin), ring.index(receiver)
        for step in (1, -1):
            way = [ring[(i + step * h) % n] for h in range((j - i) * step % n)]
            if all([self._published(x, origin, seq) for x in way]):  # (every draw counted)
                return 0.0
        return math.inf
