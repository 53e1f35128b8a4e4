"""The referee's verdict on a mission from its truth, not from what the robots report: the goal
(the committed plan at the goal *and* the true robots ringing the goal shape,
:class:`core.model.referee.GoalWatch`) and what each robot really follows
(:class:`world.following.Following`); how well the fence watches its boundary and who crossed
it (:class:`world.watch.BoundaryWatch`, :class:`world.intruders.Intruders`).

Pure, one part for both shells: the world process and ``ringfence sim`` call it at the same
two points of a tick (:meth:`Verdict.answered` once the answers are in, :meth:`Verdict.moved`
once the robots moved), so a lockstep run and the sim judge alike.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from core.model.config import Scenario
from core.model.mission import at_goal
from core.model.referee import GoalRing, GoalWatch
from core.model.trajectory import Plan
from core.wire.events import FAILURE_KINDS, EventKind
from core.wire.messages import PlanId
from world.following import Following, unfollowed_grace
from world.intruders import Intruders
from world.ledger import Ledger
from world.truth import WorldSim
from world.watch import WatchNow, watch_of


class Verdict:
    """The goal and the robots' plans, judged from ``truth`` (see the module docstring)."""

    def __init__(self, scen: Scenario, truth: WorldSim, roster: list[int]) -> None:
        self.scen = scen
        self.truth = truth
        rule = GoalRing.of(scen, noise=truth.noise.sigma > 0)
        self.goal = GoalWatch(rule)
        self.following = Following(scen.shape.shape, truth.checker, roster,
                                   tolerance=rule.tolerance, grace=unfollowed_grace(scen))
        self.watch = watch_of(scen)
        self.intruders = Intruders(scen.intruders, scen.shape.shape, scen.watch_radius,
                                   scen.world.dt)

    @property
    def reached_at(self) -> float | None:
        return self.goal.reached_at

    def answered(self, ring: list[int], plans: dict[int, tuple[PlanId, Plan]],
                 ledger: Ledger | None,
                 known: dict[PlanId, tuple[np.ndarray, float]] | None = None
                 ) -> list[dict[str, Any]]:
        """Tick ``k`` answered: each live robot's followed plan (``plans``) judged at ``t``;
        the anomalies of the plan reports in ``ledger`` (None: a team without reports)."""
        t = self.truth.t
        self.following.tick(t, ring, self.truth.p, plans, known)
        return [] if ledger is None else self.following.reports(t, ledger)

    def watched(self, ring: list[int], q: np.ndarray) -> tuple[WatchNow, list[dict[str, Any]]]:
        """Tick ``k`` sent, the true shape ``q = τ(t)``: the boundary's watch now, and the
        intruders' events."""
        t, p = self.truth.t, self.truth.p
        now = self.watch.observe(t, q, p, ring)
        return now, self.intruders.tick(t, q, p, ring, now)

    def moved(self, ring: list[int], plan: Plan) -> list[dict[str, Any]]:
        """The robots moved to ``t``: the goal's events, if reached now (``plan``: the
        committed plan)."""
        t = self.truth.t
        plan_now, reached = self.goal.tick(t, at_goal(plan, t, self.scen.shape),
                                           self.truth.p[ring])
        out: list[dict[str, Any]] = []
        if plan_now:
            out.append({"t": t, "kind": EventKind.PLAN_AT_GOAL})
        if reached:
            m = self.goal.last
            assert m is not None
            out.append({"t": t, "kind": EventKind.GOAL_REACHED, "radial": m.radial,
                        "gap": m.gap})
        return out

    def summary(self, events: list[dict[str, Any]]) -> dict[str, Any]:
        """The summary's ``goal`` (both facts and the ring rule), ``followed`` (per robot, what
        it followed, :meth:`Following.summary`, and the contacts of its true disc),
        ``plans_unfollowed``, the ``watch`` (with the windows after each e-stop and failure of
        ``events``) and the ``intruders``."""
        followed = self.following.summary()
        for f in followed.values():
            f["contacts"] = {"obstacle": 0, "robot": 0}
        for e in self.truth.referee.events:  # the true robots' own contacts, per robot
            if e.get("kind") == EventKind.CONTACT:
                what = "obstacle" if "obstacle" in e else "robot"
                for r in (e["robot"], e.get("other")):
                    if r is not None and str(r) in followed:
                        followed[str(r)]["contacts"][what] += 1
        return {"goal": self.goal.summary(), "followed": followed,
                "plans_unfollowed": len(self.following.unfollowed),
                "plans_followed": self.following.distinct.summary(),
                "watch": self.watch.summary(marks(events)),
                "intruders": self.intruders.summary()}


def marks(events: list[dict[str, Any]]) -> dict[str, list[float]]:
    """When the team e-stopped (each committed e-stop) and when robots failed (each robot's
    first failure event), from the run's events."""
    estops = {tuple(e["plan"]) if "plan" in e else e["t"]: e["t"] for e in events
              if e.get("kind") == EventKind.PLAN_COMMITTED and e.get("reason") == "estop"}
    failed: dict[Any, float] = {}
    for e in events:
        if e.get("kind") in FAILURE_KINDS:
            failed.setdefault(e.get("robot"), e["t"])
    return {"estop": sorted(estops.values()), "failure": sorted(failed.values())}
