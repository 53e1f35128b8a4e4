"""Which robot knows which sensed obstacle, as the robots' events tell it (pure).

A robot reports an obstacle it sensed and did not know (``obstacle_sensed``) and the obstacles a
relay taught it (``obstacle_learnt``); the lockstep clock's obstacle gate holds the next tick
until every live robot knows every obstacle sensed so far (docs/protocol.md, "Clocks").

The world trusts its truth, not a robot's word: a sighting counts only for an obstacle the world
showed that robot (:meth:`Sightings.shown`), and only of the unknown obstacles that exist (every
robot knows the known ones from the start); so one robot's event cannot make every tick wait
for an obstacle nobody was shown.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from core.wire.events import EventKind


class Sightings:
    """The obstacles sensed by any robot and, per robot, those it knows."""

    def __init__(self, universe: Iterable[int] | None = None) -> None:
        self.sensed: set[int] = set()
        self.known: dict[int, set[int]] = {}
        self.universe = None if universe is None else frozenset(universe)  # the unknown ids
        self._shown: dict[int, set[int]] = {}  # robot -> the obstacles the world showed it
        self.refused = 0  # sightings of an obstacle the robot was not shown

    def shown(self, rid: int, ids: Iterable[int]) -> None:
        """The world showed robot ``rid`` the obstacles ``ids`` (its tick's field)."""
        self._shown.setdefault(rid, set()).update(ids)

    def event(self, rid: int, ev: Mapping[str, Any]) -> None:
        """A robot's event (others are ignored; a malformed id list teaches nothing)."""
        if ev.get("kind") == EventKind.OBSTACLE_SENSED:
            ids = [ev.get("obstacle")]
        elif ev.get("kind") == EventKind.OBSTACLE_LEARNT:
            got = ev.get("obstacles")
            ids = got if isinstance(got, list) else []
        else:
            return
        ids = [i for i in ids if isinstance(i, int) and not isinstance(i, bool)
               and (self.universe is None or i in self.universe)]
        if ev["kind"] == EventKind.OBSTACLE_SENSED and self.universe is not None:
            shown = self._shown.get(rid, set())
            self.refused += sum(i not in shown for i in ids)
            ids = [i for i in ids if i in shown]
        self.known.setdefault(rid, set()).update(ids)
        if ev["kind"] == EventKind.OBSTACLE_SENSED:
            self.sensed.update(ids)

    def unaware(self, ring: Iterable[int]) -> dict[int, list[int]]:
        """The robots of ``ring`` that do not know every sensed obstacle: robot -> those ids."""
        out = {}
        for r in ring:
            missing = self.sensed - self.known.get(r, set())
            if missing:
                out[r] = sorted(missing)
        return out
