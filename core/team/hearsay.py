"""A robot's obstacle hearsay: which relayed obstacles (``O_new``) it learns and which it
refuses, and which it forgets once its own sensing shows them absent; pure: it returns its
decisions, the member carries them out (docs/protocol.md, "Receipt checks")."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from core.model.config import Scenario
from core.model.geometry import Obstacle, same_obstacle
from core.model.trajectory import Plan
from core.team.receipt import Refusal, Refused, out_of_sight, unseen


@dataclass(frozen=True)
class Screened:
    """A relayed ``O_new`` screened: the obstacles to learn, and the refusals of the rest."""

    learn: list[Obstacle]
    refusals: list[Refusal]


class Hearsay:
    """What robot ``me`` was told of obstacles, apart from what it sensed itself.

    The obstacles the team knows from the start never change (nobody senses that); one no
    robot of the shape could have sensed (``reach`` from the shape's centre along ``τ``) is
    refused, and so is one my sensing showed absent before. One learnt by relay stays hearsay
    until I sense it, and is forgotten when a field of mine that must show it does not."""

    def __init__(self, scen: Scenario, reach: float) -> None:
        self.reach = reach
        self.known = {o.id: o for o in scen.world.obstacles}  # the team knows from the start
        self._scen = scen
        self._by_relay: dict[int, Obstacle] = {}  # learnt by relay, not sensed by me since
        self._disproved: dict[int, Obstacle] = {}  # forgotten: not learnt again by relay
        self._due: tuple[float, list[int]] | None = None  # learnt by relay: (check at, ids)

    @property
    def heard(self) -> tuple[Obstacle, ...]:
        """The obstacles I hold only because another robot said so."""
        return tuple(self._by_relay.values())

    def screen(self, obs: Sequence[Obstacle], plan: Plan | None, k: int,
               my_k: int) -> Screened:
        """The obstacles of a relay tagged with tick ``k`` that I may learn, and why the rest
        are refused (in the order the checks run); ``plan``: my ``τ``, ``my_k``: my tick."""
        refusals = []
        keep = [o for o in obs if o.id not in self.known or same_obstacle(self.known[o.id], o)]
        if len(keep) < len(obs):  # (the world's obstacles do not move: nobody senses that)
            refusals.append(Refusal(Refused.KNOWN, "changes a known obstacle"))
        far = out_of_sight([o for o in keep if o.id not in self.known],
                           self.centres_until(plan, k, my_k), self.reach)
        if far:  # (where nobody of us could have sensed it: an obstacle over the goal)
            refusals.append(Refusal(Refused.UNSIGHTED, f"{len(far)} out of sight"))
            keep = [o for o in keep if o not in far]
        n = len(keep)
        keep = [o for o in keep if not self._was_disproved(o)]
        if len(keep) < n:
            refusals.append(Refusal(Refused.DISPROVED, "sensed absent before"))
        return Screened(keep, refusals)

    def learnt(self, fresh: Sequence[Obstacle], due: float) -> None:
        """``fresh`` (new to my knowledge) learnt by relay: ``τ`` is checked against them at
        ``due`` (or with those learnt earlier, if their check is still to come)."""
        for o in fresh:
            self._by_relay[o.id] = o
        if fresh:
            at, ids = self._due or (due, [])
            self._due = (at, ids + [o.id for o in fresh])

    def sensed(self, obs: Sequence[Obstacle]) -> None:
        """Obstacles I sensed myself: no longer only hearsay."""
        for o in obs:
            self._by_relay.pop(o.id, None)

    def disproved_by(self, obs: Sequence[Obstacle], p: np.ndarray) -> list[Obstacle]:
        """The obstacles learnt by relay that this tick's full field (``obs``, sensed at my
        noisy position ``p``) must have shown and does not: to forget, never to learn again."""
        w = self._scen.world
        gone = unseen(self._by_relay.values(), {o.id for o in obs}, p, w.sensing_range,
                      self._scen.noise.max_error)
        for o in gone:
            del self._by_relay[o.id]
            self._disproved[o.id] = o
        return gone

    def due(self, t: float | None) -> list[int] | None:
        """The obstacles learnt by relay whose check is due at mission time ``t`` (once)."""
        if self._due is None or t is None or t < self._due[0] - 1e-9:
            return None
        ids, self._due = self._due[1], None
        return ids

    def centres_until(self, plan: Plan | None, k: int, my_k: int) -> np.ndarray:
        """The shape's centre along ``plan`` from its start to tick ``k`` (``my_k`` if unset),
        at every tick: where the robots that sensed anything up to then were."""
        shape, dt = self._scen.shape, self._scen.world.dt
        nc = shape.shape.n_c
        if plan is None:
            return np.asarray(shape.start, float)[None, nc:nc + 2]
        t_k = (k if k >= 0 else max(my_k, 0)) * dt
        times = np.arange(plan.t0, max(t_k, plan.t0) + dt, dt)
        return plan.state(times)[0][:, nc:nc + 2]

    def _was_disproved(self, o: Obstacle) -> bool:
        d = self._disproved.get(o.id)
        return d is not None and same_obstacle(d, o)
