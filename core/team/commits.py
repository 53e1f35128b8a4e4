"""The plans a robot commits and adopts (Algorithm 3; docs/protocol.md): ``τ_new`` relayed and
followed, a won candidate committed if it still applies, a relayed newer plan checked and
adopted, the e-stop rule, and anti-entropy's re-relays of ``τ``."""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

from core.model.trajectory import Plan
from core.planner.knowledge import Knowledge
from core.planner.rounds import RoundPlanner
from core.team.authority import Authority
from core.team.context import MemberContext
from core.team.lead import SwitchLead
from core.team.planbook import PlanBook
from core.team.protocol import TokenState
from core.team.receipt import Receipt, Refusal
from core.team.refusals import Refusals
from core.wire import messages as msg
from core.wire.codec import WireError
from core.wire.events import EventKind
from core.wire.messages import PlanId


class Commits:
    """Robot ``cx.me``'s commits and adoptions over its plan book."""

    def __init__(self, cx: MemberContext, *, book: PlanBook, rounds: RoundPlanner,
                 knowledge: Knowledge, receipt: Receipt, proto: TokenState,
                 refusals: Refusals, lead: SwitchLead, authority: Authority) -> None:
        self.cx, self.book, self.rounds, self.knowledge = cx, book, rounds, knowledge
        self.receipt, self.proto, self.refusals, self.lead = receipt, proto, refusals, lead
        self._checker = knowledge.checker  # O as of my last tick: plans are checked on it
        self._recheck: tuple[str, dict[str, Any]] | None = None  # τ changed by relay
        self._unavoidable: PlanId | None = None  # the plan collision_unavoidable was told for
        self.refused: Counter[int] = Counter()  # plans refused, by author
        self._relay: Any = None  # the relay τ came in (re-sent as its author signed it)
        self.authority = authority
        self._replaced: tuple[PlanId | None, Plan | None] = (None, None)  # what τ replaced

    def hold_knowledge(self) -> None:
        """``O`` as it is now: the plans relayed until my next tick are checked against it."""
        self._checker = self.knowledge.checker

    def take_recheck(self) -> tuple[str, dict[str, Any]] | None:
        """Why ``τ`` is to be checked at this tick (I adopted another robot's plan), once."""
        recheck, self._recheck = self._recheck, None
        return recheck

    def commit(self, plan: Plan, reason: str, *, t_switch: float, **info: Any) -> None:
        """Relay τ_new around the ring and follow it."""
        cx, book = self.cx, self.book
        pid = book.next_id(self.proto.epoch)
        if reason not in msg.PLAN_REASONS:
            raise ValueError(f"reason {reason!r}")
        body = msg.PlanMsg(pid, plan.digest(), book.id, float(t_switch), plan.cost(),
                           reason, plan, cx.tick.k)
        try:  # what the others will check: a plan they would drop is never committed
            msg.read(msg.PlanMsg, body.to_body(), cx.wire)
        except WireError as err:
            cx.event(EventKind.PLAN_INVALID, plan=pid.to_wire(), reason=reason,
                     why=str(err)[:120])
            return
        old = None if book.plan is None else self.rounds.cost(book.plan)
        improvement = None if old is None or not math.isfinite(old) else old - plan.cost()
        cx.net.relay(body)
        cx.stats.commits += 1
        cx.event(EventKind.PLAN_COMMITTED, plan=pid.to_wire(), author=cx.me, cost=plan.cost(),
                 reason=reason, improvement=improvement, t_switch=t_switch, **info)
        self._adopt(pid, plan, body, hops=0, t_switch=t_switch, reason=reason, base=book.id)

    def commit_candidate(self, rnd: int) -> bool:
        """Commit my τ* of round ``rnd`` (I won it) if it still applies; whether I did."""
        cx = self.cx
        cand, why = self.book.take(rnd, cx.tick.t, cx.scen.world.dt, self.knowledge.checker)
        if cand is None:
            if why != "none":
                cx.event(EventKind.CANDIDATE_DROPPED, round=rnd, why=why)
            return False
        reason = "first" if self.book.reason == "hold" else "improve"
        before = self.book.id
        self.commit(cand.plan, reason, t_switch=cand.t_switch, round=rnd)
        return self.book.id != before

    def on_plan(self, r: Any, body: msg.PlanMsg) -> None:
        """A relayed plan: adopted if newer than mine and it passes my checks."""
        if not self.book.newer(body.id):
            return
        bad = self._plan_refusal(body)
        if bad is not None:
            self.refused[body.id.author] += 1  # (a holder waiting for it waits no more)
            self.refusals.refuse(msg.PLAN, bad, body.id, plan=body.id.to_wire(),
                                 author=body.id.author, reason=body.reason)
            return
        self.authority.adopted()
        self._adopt(body.id, body.plan, body, hops=r.hops, t_switch=body.t_switch,
                    reason=body.reason, base=body.base)
        self._relay = r

    def check_blocked(self, why: str, **info: Any) -> None:
        """The e-stop rule (Section III-C; docs/protocol.md): if τ now hits a known obstacle,
        whoever committed it, brake from τ(t_s) and announce it (a newer plan id, so every
        robot ends on it); a stop that still hits is ``collision_unavoidable``."""
        cx = self.cx
        t = cx.tick.t if cx.tick.t is not None else 0.0
        b = self.book.check_blocked(self.knowledge, t, self.lead.seconds, cx.scen.world.dt,
                                    cx.scen.shape.a_max)
        if b is None:
            return
        pid = self.book.id
        if b.unavoidable is not None and pid != self._unavoidable:
            self._unavoidable = pid
            cx.event(EventKind.COLLISION_UNAVOIDABLE, plan=pid.to_wire() if pid else None,
                     collision_at=b.unavoidable, why=why)
        if b.stop is None:  # already braking as hard as it can
            return
        cx.stats.estops += 1
        cx.event(EventKind.ESTOP, why=why, collision_at=b.t_hit, t_switch=b.t_switch, **info)
        self.commit(b.stop, "estop", t_switch=b.t_switch, why=why)

    def sync(self, states: dict[int, msg.State], my_k: int) -> None:
        """Anti-entropy: re-relay τ to a neighbour that missed it (:meth:`PlanBook.resends`)."""
        cx = self.cx
        for _ in range(self.book.resends(states, cx.clock.now(), my_k)):
            cx.stats.resends += 1
            assert self.book.body is not None and self.book.id is not None
            if self.book.id.author == cx.me:
                cx.net.relay(self.book.body)
            elif self._relay is not None:  # (only its author may relay a plan under its id)
                cx.net.resend(self._relay)

    def _adopt(self, pid: PlanId, plan: Plan, body: dict[str, Any], *, hops: int,
               t_switch: float, reason: str, base: PlanId | None) -> None:
        cx, t = self.cx, self.cx.tick.t
        self._replaced = (self.book.id, self.book.plan)
        self.book.adopt(pid, plan, body, reason, t_switch, base)
        self.receipt.adopted(t or 0.0)
        cx.stats.plans_adopted += 1
        report = msg.PlanReport(pid, plan, float(t_switch), float(cx.clock.now()), int(hops),
                                plan.digest())
        cx.net.send_world(report)
        if t is not None and t_switch < t - 1e-9:
            cx.stats.plans_late += 1
            cx.event(EventKind.PLAN_LATE, plan=pid.to_wire(), late=t - t_switch)
        if self.rounds.rnd >= 0:  # my tree was rooted on the old τ: restart the round on τ_new
            self.rounds.start(plan, pid, self.rounds.t_round, self.rounds.rnd, self.lead.seconds)
        if pid.author != cx.me:  # checked at my next tick, once the batch is in
            why = "earlier_estop" if math.isfinite(self.book.brake_by) else "plan_adopted"
            self._recheck = (why, {"plan": pid.to_wire()})

    def _plan_refusal(self, pm: msg.PlanMsg) -> Refusal | None:
        """A newer plan of another robot: its author's to commit first
        (:class:`~core.team.authority.Authority`: an e-stop's check sweeps my own τ, not the
        plan), then a plausible id, C1 with τ, free of what I know (the plan's own sweep)."""
        t, book, receipt = self.cx.tick.t, self.book, self.receipt
        return (self.authority.check(pm, book.plan, book.reason, book.id, self._replaced, t,
                                     self.knowledge.checker)
                or receipt.counters(pm.id.epoch, None, book.epoch(self.proto.epoch), t)
                or receipt.plan_id(pm.id, pm.base, book.id, t)
                or receipt.check_plan(pm, book.plan, book.id, t, self.lead.seconds,
                                      self._checker, book.base))
