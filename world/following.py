"""What each robot really follows, judged from the truth: its plan against the true obstacles,
its motion against its plan, and the plan reports nobody follows.

Pure: the world (and ``ringfence sim``, the same part) hands it, per tick, the plan each live
robot's command named for that tick and the true positions. Per robot it keeps the clearance of
that plan's shape ``τ(t)`` to every true obstacle (episodes of negative clearance are the
robot's collisions) and whether the robot's true position is where that plan puts it (within
the goal rule's ring tolerance, :class:`core.model.referee.GoalRing`, once it first was: a robot
that says it follows a plan its motion does not show is counted ``off_plan_ticks``). A plan
reported to the world that no live robot follows, nor a newer one, within ``grace`` of mission
time is an anomaly (event ``plan_unfollowed``): counted, doubted (never the committed plan, the
lockstep gate no longer waits for it), never the end of the mission.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import Scenario
from core.model.shapes import Shape
from core.model.trajectory import Plan
from core.wire.events import EventKind
from core.wire.messages import PlanId
from world.answers import Answers
from world.ledger import Ledger


def unfollowed_grace(scen: Scenario) -> float:
    """Mission s a reported plan may go unfollowed: a round (``planner.round``: a committed
    plan reaches every robot within it, the protocol's longest wait for one), and never less
    than two ticks (``2·dt``, the lockstep lead)."""
    return max(scen.planner.round, 2 * scen.world.dt)


@dataclass
class Followed:
    """One robot as the referee sees it follow its plans."""

    plan: PlanId | None = None  # the plan its latest command named
    min_clearance: float = math.inf  # of that plan's shape to the true obstacles
    collisions: int = 0  # episodes of negative clearance of the plan it followed
    collision_ticks: int = 0
    off_plan_ticks: int = 0  # ticks its true position was off the ring of its plan
    on_plan: bool = False  # it was on that ring once (robots start inside the shape)
    _hit: bool = False

    def summary(self) -> dict[str, Any]:
        return {"plan": None if self.plan is None else self.plan.to_wire(),
                "plan_min_clearance": (self.min_clearance if math.isfinite(self.min_clearance)
                                       else None),
                "plan_collisions": self.collisions, "plan_collision_ticks": self.collision_ticks,
                "off_plan_ticks": self.off_plan_ticks}


class Following:
    """Every robot's followed plan, judged per tick (:meth:`tick`), and the anomalies of plan
    reports (:meth:`reports`)."""

    def __init__(self, shape: Shape, truth: CollisionChecker, roster: list[int], *,
                 tolerance: float, grace: float) -> None:
        self.shape = shape
        self.truth = truth
        self.tolerance = tolerance
        self.grace = grace
        self.of = {r: Followed() for r in roster}
        self.followed: set[PlanId] = set()  # every plan some live robot's command named
        self.seen: dict[PlanId, float] = {}  # mission time each reported plan was first seen
        self.settled: set[PlanId] = set()  # followed, superseded, or found unfollowed
        self.unfollowed: list[dict[str, Any]] = []
        self.distinct = PlansFollowed()  # how many distinct plans were followed, per tick

    def tick(self, t: float, ring: list[int], p_true: np.ndarray,
             plans: dict[int, tuple[PlanId, Plan]],
             known: dict[PlanId, tuple[np.ndarray, float]] | None = None) -> None:
        """Tick at ``t``: ``plans`` maps a live robot to the plan its command named (and that
        plan); ``p_true`` the true positions (robot id = row); ``known``: shapes ``τ(t)`` and
        their clearance measured already (the committed plan's, by the referee)."""
        shapes = dict(known or {})
        n_c = self.shape.n_c
        by_plan: dict[PlanId, list[int]] = {}
        for r in ring:
            if r in plans:
                by_plan.setdefault(plans[r][0], []).append(r)
        self.distinct.tick(t, len(by_plan))
        for pid, robots in by_plan.items():  # (one shape, one clearance, per plan followed)
            if pid not in shapes:
                q = plans[robots[0]][1].state(np.array(t))[0]
                shapes[pid] = (q, float(self.truth.clearance(q)))
            q, clearance = shapes[pid]
            rho, phi = self.shape.to_body(p_true[robots], q)
            on = np.abs(rho - self.shape.g(phi, q[:n_c])) <= self.tolerance
            self.followed.add(pid)
            for r, on_r in zip(robots, on.tolist(), strict=True):
                f = self.of[r]
                f.plan = pid
                f.min_clearance = min(f.min_clearance, clearance)
                if clearance < 0:
                    f.collision_ticks += 1
                    f.collisions += not f._hit
                f._hit = clearance < 0
                if f.on_plan and not on_r:
                    f.off_plan_ticks += 1
                f.on_plan = f.on_plan or on_r

    def reports(self, t: float, ledger: Ledger) -> list[dict[str, Any]]:
        """The anomalies found at ``t``: plans reported at least ``grace`` ago that no live
        robot followed, nor a newer plan. Each is doubted in ``ledger`` (events returned)."""
        out = []
        newest_followed = max((p for p in self.followed if p not in ledger.doubted),
                              default=None)  # (one robot naming a doubted plan settles none)
        for pid, rec in ledger.plans.items():
            if pid in self.settled:
                continue
            first = self.seen.setdefault(pid, t)
            if pid in self.followed or (newest_followed is not None and newest_followed > pid):
                self.settled.add(pid)
                continue
            if t < first + self.grace - 1e-9:
                continue
            self.settled.add(pid)
            ledger.doubt(pid)
            ev = {"t": t, "kind": EventKind.PLAN_UNFOLLOWED, "plan": pid.to_wire(),
                  "reported_by": sorted(rec.adopted), "reported_t": first}
            self.unfollowed.append(ev)
            out.append(ev)
        return out

    def summary(self) -> dict[str, dict[str, Any]]:
        """Per robot (id as a string): its followed plan's clearance and collisions, and the
        ticks its motion was off that plan."""
        return {str(r): f.summary() for r, f in self.of.items()}


@dataclass
class PlansFollowed:
    """From the truth, how many distinct plans the live robots followed at each tick: a team
    cut in two whose sides both committed would follow three or more (docs/protocol.md, "No
    split brain"); the spans with more than one."""

    ticks: dict[int, int] = field(default_factory=dict)  # distinct plans -> ticks
    spans: list[list[float]] = field(default_factory=list)  # [from, to (-1: open), most]

    def tick(self, t: float, n: int) -> None:
        self.ticks[n] = self.ticks.get(n, 0) + 1
        last = self.spans[-1] if self.spans else None
        if n > 1 and last is not None and last[1] < 0:
            last[2] = max(last[2], n)
        elif n > 1:
            self.spans.append([t, -1.0, n])
        if n <= 1 and last is not None and last[1] < 0:
            last[1] = t

    def summary(self) -> dict[str, Any]:
        return {"most": max(self.ticks, default=0), "ticks": {str(k): v for k, v in sorted(
            self.ticks.items())}, "spans": self.spans}


def followed_plans(answers: Answers, ledger: Ledger, ring: list[int],
                   k: int) -> dict[int, tuple[PlanId, Plan]]:
    """The plan each live robot's command named for tick ``k``, when it is a recorded one."""
    out = {}
    for r in ring:
        a = answers.of[r]
        if a.k == k and a.followed is not None and a.followed in ledger.plans:
            out[r] = (a.followed, ledger.plans[a.followed].plan)
    return out
