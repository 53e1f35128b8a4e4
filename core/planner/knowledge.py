"""What one robot knows of the world: the obstacles ``O`` (known at start, sensed, or relayed).

It starts from the scenario's ``known = true`` obstacles only (:func:`core.model.mission.team_view`)
and grows with every obstacle sensed in range or received as ``O_new`` (Algorithm 2, line 7;
Algorithm 3, line 10). Each change rebuilds the collision checker the planner uses.
"""

from __future__ import annotations

from collections.abc import Iterable

from core.model.collision import CollisionChecker
from core.model.config import Scenario
from core.model.geometry import Obstacle, same_obstacle


class Knowledge:
    """The obstacle set ``O`` of one robot and its collision checker."""

    def __init__(self, scen: Scenario) -> None:
        sc = scen.shape
        self._obstacles: dict[int, Obstacle] = {o.id: o for o in scen.world.obstacles}
        self.checker = CollisionChecker(sc.shape, tuple(self._obstacles.values()),
                                        scen.world.bounds, sc.margin, sc.q_min, sc.q_max)

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return tuple(self._obstacles.values())

    def new(self, seen: Iterable[Obstacle]) -> list[Obstacle]:
        """The obstacles in ``seen`` that are not (or not like this) in ``O``."""
        return [o for o in seen
                if o.id not in self._obstacles or not same_obstacle(self._obstacles[o.id], o)]

    def learn(self, seen: Iterable[Obstacle]) -> list[Obstacle]:
        """Add what is new in ``seen`` to ``O``; returns it (the checker is rebuilt if any)."""
        fresh = self.new(seen)
        if fresh:
            for o in fresh:
                self._obstacles[o.id] = o
            self.checker = self.checker.with_obstacles(tuple(self._obstacles.values()))
        return fresh

    def forget(self, ids: Iterable[int]) -> list[int]:
        """Drop the obstacles ``ids`` from ``O`` (learnt by relay, found absent by my own
        sensing: core.team.receipt); returns those dropped (the checker is rebuilt if any)."""
        gone = [i for i in ids if self._obstacles.pop(i, None) is not None]
        if gone:
            self.checker = self.checker.with_obstacles(tuple(self._obstacles.values()))
        return gone
