"""The world's record of a distributed run: plans seen, their spread, failures and rewires.

Kept apart from the Zenoh loop (:mod:`world.server`) so it is plain data and testable.
Times named ``at``/``seen_at``/``done_at`` are the host's monotonic clock (one clock for every
process on one machine); ``t`` is mission time.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.model.trajectory import Plan
from core.wire.events import EventKind, declared
from core.wire.messages import FAILURE_CAUSES, PlanId, PlanReport

CONTINUITY = 1e-6  # relative and absolute: a τ_new joins its base exactly, up to rounding
MAX_PLANS_PER_AUTHOR = 64  # plan records kept per author (its oldest go first)
MAX_UNDEFINED = 64  # plans per robot it adopted and their author has not reported yet
MAX_REWIRES = 64  # rewire events kept per robot for failures the world has not seen


@dataclass
class PlanRecord:
    """One committed plan and who adopted it when."""

    id: PlanId
    plan: Plan
    t_switch: float
    adopted: dict[int, tuple[float, int]] = field(default_factory=dict)  # robot -> (at, hops)
    everywhere_at: float | None = None  # monotonic time the last live robot adopted it

    @property
    def committed_at(self) -> float | None:
        """When the author adopted (committed) it."""
        got = self.adopted.get(self.id.author)
        return None if got is None else got[0]

    def spread(self) -> float | None:
        """Seconds from the commit until every live robot (then) held it."""
        c = self.committed_at
        return None if c is None or self.everywhere_at is None else self.everywhere_at - c


@dataclass
class FailureRecord:
    """A robot that failed (signalled by the world, or whose token vanished)."""

    robot: int
    kind: str  # "kill" | "freeze" | "lost" | "missing"
    t: float
    at: float | None  # monotonic time of the signal (None if not signalled)
    rewires: list[dict[str, Any]] = field(default_factory=list)  # neighbours' rewire events

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"robot": self.robot, "kind": self.kind, "t": self.t,
                               "rewired_by": {}}
        for ev in self.rewires:
            item = {"cause": ev.get("cause"), "latency": ev.get("latency"),
                    "new": ev.get("new")}
            if self.at is not None:
                item["detect"] = ev["seen_at"] - self.at
                item["rewired"] = ev["done_at"] - self.at
            out["rewired_by"][str(ev["robot_from"])] = item
        return out


class EventLog(list):
    """The run's events in arrival order; each kind not in :class:`EventKind` is counted in
    ``undeclared`` (kept, not refused: a peer of another version must not crash the world)."""

    def __init__(self) -> None:
        super().__init__()
        self.undeclared: Counter[str] = Counter()

    def append(self, ev: dict[str, Any]) -> None:
        if not declared(ev.get("kind")):
            self.undeclared[str(ev.get("kind"))] += 1
        super().append(ev)


def undeclared_kinds(events: list[dict[str, Any]]) -> dict[str, int]:
    """How often each undeclared kind occurs in ``events`` (a summary's, say)."""
    return dict(Counter(str(e.get("kind")) for e in events if not declared(e.get("kind"))))


class Ledger:
    """Plans by id, failures by robot, and the events of the run in arrival order."""

    def __init__(self) -> None:
        self.plans: dict[PlanId, PlanRecord] = {}
        self.doubted: set[PlanId] = set()  # reported, but not a plan anyone follows
        self.failures: dict[int, FailureRecord] = {}
        self.events = EventLog()
        self.conflicts = 0
        self._undefined: dict[PlanId, dict[int, tuple[str, float, int]]] = {}  # id -> adopters
        self._rewires: dict[int, list[dict[str, Any]]] = {}  # robot -> rewires, unconfirmed
        self.evicted = 0  # plan records dropped for an author over MAX_PLANS_PER_AUTHOR

    def plan_report(self, rid: int, rep: PlanReport,
                    quorum: int | None = None) -> PlanRecord | None:
        """Record that robot ``rid`` adopted ``rep.id``; returns the record (None: its author
        has not defined it yet). Only a plan's author defines the plan under its id, or
        ``quorum`` robots reporting one digest (its author died before its report came); the
        others confirm it by digest (one under another's id with another digest is a conflict,
        and one whose author has not reported it yet waits for it, :data:`MAX_UNDEFINED` a
        robot)."""
        rec, digest = self.plans.get(rep.id), rep.plan.digest()
        doubted_other = (rec is not None and rep.id in self.doubted
                         and rec.plan.digest() != digest)
        if (rec is None or doubted_other) and rid != rep.id.author:  # (its author's may come)
            held = sorted(p for p, w in self._undefined.items() if rid in w)
            for pid in held[:max(0, len(held) + 1 - MAX_UNDEFINED)]:  # (its oldest go first)
                del self._undefined[pid][rid]
                if not self._undefined[pid]:
                    del self._undefined[pid]
            waiting = self._undefined.setdefault(rep.id, {})
            waiting[rid] = (digest, rep.at, rep.hops)
            if quorum is None or sum(d == digest for d, _, _ in waiting.values()) < quorum:
                return None
        if rec is None:
            rec = self.plans[rep.id] = PlanRecord(rep.id, rep.plan, rep.t_switch)
            if not self._continues(rec):
                self.doubted.add(rep.id)  # (a plan that continues none of ours)
            self._confirm(rec, digest)
            self._evict(rep.id.author)
        elif rec.plan.digest() != digest:
            self.conflicts += 1  # two different plans under one id
            if rid != rep.id.author and not doubted_other:
                return rec  # (not the author's: it confirms nothing)
            if rep.id in self.doubted:  # a doubted one does not keep the id from a real one
                rec = self._replace(rec, PlanRecord(rep.id, rep.plan, rep.t_switch))
                self._confirm(rec, rec.plan.digest())
        rec.adopted.setdefault(rid, (rep.at, rep.hops))
        return rec

    def _confirm(self, rec: PlanRecord, digest: str) -> None:
        """The robots that reported ``rec``'s id before its author did: adopters if their
        digest is its, else a conflict each."""
        for r, (d, at, hops) in self._undefined.pop(rec.id, {}).items():
            if d == digest:
                rec.adopted.setdefault(r, (at, hops))
            else:
                self.conflicts += 1

    def _evict(self, author: int) -> None:
        """Keep the newest :data:`MAX_PLANS_PER_AUTHOR` records of ``author`` (bounded memory
        whatever one robot reports)."""
        mine = sorted(p for p in self.plans if p.author == author)
        for pid in mine[:max(0, len(mine) - MAX_PLANS_PER_AUTHOR)]:
            del self.plans[pid]
            self.doubted.discard(pid)
            self.evicted += 1

    def _replace(self, old: PlanRecord, new: PlanRecord) -> PlanRecord:
        """``new`` instead of the doubted ``old`` under one id, if it continues a believed
        plan; else ``old``."""
        if not self._continues(new):
            return old
        self.doubted.discard(new.id)
        self.plans[new.id] = new
        return new

    def _continues(self, rec: PlanRecord) -> bool:
        """Whether ``rec`` continues a plan already believed: at its switch time it is where
        some such plan is, at the same velocity (a τ_new equals its base before ``t_switch``
        and joins it C1 there; an e-stop brakes from it). The first plan continues nothing."""
        base = [r for pid, r in self.plans.items() if pid not in self.doubted and r is not rec]
        if not base:
            return True
        t = np.array(rec.t_switch)
        q, qd, _ = rec.plan.state(t)
        for r in base:
            q0, qd0, _ = r.plan.state(t)
            if np.allclose(q, q0, rtol=CONTINUITY, atol=CONTINUITY) and np.allclose(
                    qd, qd0, rtol=CONTINUITY, atol=CONTINUITY):
                return True
        return False

    def doubt(self, pid: PlanId) -> None:
        """``pid`` is not a plan anyone follows: never the newest again."""
        self.doubted.add(pid)

    @property
    def newest(self) -> PlanId | None:
        """The newest plan reported and not doubted."""
        return self.newest_except(())

    def newest_except(self, skip: Iterable[PlanId]) -> PlanId | None:
        """The newest plan reported, not doubted and not in ``skip``."""
        skip = set(skip)
        return max((p for p in self.plans if p not in self.doubted and p not in skip),
                   default=None)

    def known(self, pid: PlanId) -> Plan | None:
        """The plan recorded under ``pid``, if any."""
        rec = self.plans.get(pid)
        return None if rec is None else rec.plan

    @property
    def newest_record(self) -> PlanRecord | None:
        """The record of the newest committed plan, if any."""
        return None if self.newest is None else self.plans[self.newest]

    @property
    def plan(self) -> Plan | None:
        """The newest committed plan: the true shape τ(t) the referee evaluates."""
        rec = self.newest_record
        return None if rec is None else rec.plan

    def check_everywhere(self, rec: PlanRecord, live: list[int], now: float) -> bool:
        """Mark ``rec`` as held by every live robot if so (first time only)."""
        if rec.everywhere_at is None and all(r in rec.adopted for r in live):
            rec.everywhere_at = max((rec.adopted[r][0] for r in live), default=now)
            return True
        return False

    def failure(self, rid: int, kind: str, t: float, at: float | None) -> FailureRecord:
        """Robot ``rid`` failed, as the world's own signals say (a fault it applied, the
        robot's liveliness token gone): never as the robots' events say."""
        if rid not in self.failures:
            self.failures[rid] = FailureRecord(rid, kind, t, at, self._rewires.pop(rid, []))
        return self.failures[rid]

    def rewire(self, rid: int, ev: dict[str, Any]) -> None:
        """A robot's rewire event; filed under the robot it routed around."""
        failed = ev.get("robot")
        if ev.get("cause") in FAILURE_CAUSES and isinstance(failed, int):
            rec = self.failures.get(failed)
            if rec is None:  # the robots saw it before the world did: filed once it does
                kept = self._rewires.setdefault(failed, [])
                if len(kept) < MAX_REWIRES:
                    kept.append({**ev, "robot_from": rid})
                return
            rec.rewires.append({**ev, "robot_from": rid})

    def plans_summary(self) -> list[dict[str, Any]]:
        """The plans believed (doubted ones are the summary's ``plan_unfollowed`` events)."""
        out = []
        for pid in sorted(p for p in self.plans if p not in self.doubted):
            rec = self.plans[pid]
            hops = [h for _, h in rec.adopted.values()]
            out.append({"id": pid.to_wire(), "cost": rec.plan.cost(), "t_switch": rec.t_switch,
                        "adopted_by": len(rec.adopted), "spread": rec.spread(),
                        "max_hops": max(hops, default=0)})
        return out


def token_summary(events: list[dict[str, Any]], holder0: int) -> dict[str, Any]:
    """Who held the token in which epoch, from the robots' events.

    Epoch 0 starts with ``holder0``; ``token_regenerated`` opens a higher epoch and
    ``token_taken`` moves the token within one. ``conflicts`` counts the epochs that were
    opened twice, or in which a robot took the token from someone who did not hold it: it must
    be 0 (never more than one token per epoch).
    """
    epochs: dict[int, dict[str, Any]] = {0: {"by": holder0, "holders": [holder0]}}
    conflicts = 0
    passes: dict[tuple[int, int], int] = {}  # (epoch, round) -> to, as announced by a holder
    for e in events:
        kind, who = e.get("kind"), e.get("robot_from")
        if kind == EventKind.TOKEN_REGENERATED:
            ep = e.get("epoch")
            if ep in epochs:
                conflicts += 1
            else:
                epochs[ep] = {"by": who, "lost": e.get("lost"), "t": e.get("t"),
                              "holders": [who]}
        elif kind == EventKind.TOKEN_PASSED:
            key = (e.get("epoch"), e.get("round"))
            if key in passes and passes[key] != e.get("to"):
                conflicts += 1
            passes[key] = e.get("to")
        elif kind == EventKind.TOKEN_TAKEN:
            ep = epochs.setdefault(e.get("epoch"), {"by": None, "holders": []})
            if passes.get((e.get("epoch"), e.get("round")), who) != who:
                conflicts += 1
            ep["holders"].append(who)
    return {"epochs": {str(k): v for k, v in sorted(epochs.items())},
            "regenerations": len(epochs) - 1, "passes": len(passes), "conflicts": conflicts}
