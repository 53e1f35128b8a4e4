"""The plan book, pure: the committed plan ``τ`` a robot follows, its id and its candidates.

It numbers commits (``PlanId(epoch, seq, author)``: the seq restarts in a new token epoch),
adopts a relayed plan only when its id is newer, decides the emergency stop (Section III-C:
``τ`` now hits a known obstacle, so brake from ``τ(t_s)``), checks a won candidate before it
is committed, and decides the anti-entropy re-relays of ``τ`` to a neighbour that lags behind.
The robot does the I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from core.model.collision import CollisionChecker
from core.model.trajectory import Plan, emergency_stop
from core.planner.knowledge import Knowledge
from core.planner.rounds import Candidate, blocked, estop_switch
from core.wire.messages import PlanId, PlanMsg, State

RESEND_AFTER = 0.3  # s a neighbour must lag behind my plan before I relay it again (no ticks)
RESEND_PERIOD = 1.0  # s between two such re-relays (no ticks)
RESEND_AFTER_TICKS = 3  # of the neighbour's ticks it must lag behind my plan ...
RESEND_AFTER_MIN = 0.1  # ... and this many s (a plan takes ~30 ms to reach 5 robots)
RESEND_EVERY_TICKS = 5  # of mine between two re-relays
KEEP_ROUNDS = 4  # candidates of this many rounds back are kept (a late winner)


@dataclass(frozen=True)
class Blocked:
    """``τ`` hits a known obstacle at ``t_hit``: brake with ``stop`` from ``t_switch`` (None:
    no stop brakes earlier than ``τ`` already does). ``unavoidable``: the time the best stop
    there is still hits a known obstacle (None: ``stop`` is free), ``collision_unavoidable``."""

    t_hit: float
    stop: Plan | None
    t_switch: float
    unavoidable: float | None = None


class PlanBook:
    """What robot ``me`` follows and what it may commit next."""

    def __init__(self, me: int) -> None:
        self.me = me
        self.plan: Plan | None = None
        self.id: PlanId | None = None
        self.body: PlanMsg | None = None  # the relayed message of τ (re-relayed as is)
        self.reason: str | None = None
        self.t_switch = math.inf  # when τ took over from its base (an e-stop: it brakes then)
        self.base: PlanId | None = None  # the plan τ equals before t_switch
        self.brake_by = math.inf  # a sibling e-stop I held braked then: brake by then too
        self._candidates: dict[int, Candidate] = {}
        self._behind_since: dict[int, tuple[int, float]] = {}  # nb -> (its k, wall) lag began
        self._last_resend = -math.inf
        self._last_resend_k = -(10**9)

    # ------------------------------------------------------------------ commit / adopt

    def epoch(self, token: int) -> int:
        """My token epoch ``token``, or τ's if newer: what counters are checked against."""
        return max(token, 0 if self.id is None else self.id.epoch)

    def next_id(self, epoch: int) -> PlanId:
        """The id of my next commit in token epoch ``epoch`` (or later, if τ's is)."""
        epoch = self.epoch(epoch)
        same = self.id is not None and self.id.epoch == epoch
        seq = self.id.seq + 1 if same and self.id is not None else 0
        return PlanId(epoch, seq, self.me)

    def newer(self, pid: PlanId) -> bool:
        """Whether a relayed plan ``pid`` replaces mine (newer id wins)."""
        return self.id is None or pid > self.id

    def adopt(self, pid: PlanId, plan: Plan, body: PlanMsg, reason: str,
              t_switch: float = math.inf, base: PlanId | None = None) -> None:
        """Follow ``pid``. If it replaces a sibling e-stop (one on the same base) that brakes
        earlier than ``pid`` leaves the base, remember when: :meth:`check_blocked` brakes by
        then (an e-stop that brakes earlier supersedes a later one)."""
        sibling = (self.reason == "estop" and self.base == base and self.plan is not None
                   and self.t_switch < t_switch)
        self.brake_by = self.t_switch if sibling else math.inf
        self.plan, self.id, self.body, self.reason = plan, pid, body, reason
        self.t_switch, self.base = t_switch, base

    # ------------------------------------------------------------------ e-stop

    def check_blocked(self, knowledge: Knowledge, t: float, lead: float, dt: float,
                      a_max: Any) -> Blocked | None:
        """The e-stop rule (docs/protocol.md, "Emergency stops and O_new"): if ``τ`` now hits
        an obstacle of ``knowledge`` (whoever committed ``τ``, whatever it was), brake from
        ``τ(t_s)``, ``t_s = estop_switch`` or, if braking from there still hits, from the
        next tick (its braking path is checked, not only ``τ``): the first stop that stays
        free, else the one from the next tick, unavoidable. A held e-stop already braking by
        then cannot brake earlier: no stop, the contact is unavoidable. First, if ``τ``
        replaced a sibling e-stop that braked earlier, brake as it did (unless only that
        stop hits)."""
        assert self.plan is not None
        t_hit = blocked(knowledge, self.plan, t)
        if math.isfinite(self.brake_by):  # a sibling e-stop braked earlier: brake as it did
            t_s, self.brake_by = self.brake_by, math.inf
            stop = emergency_stop(self.plan, t_s, a_max)
            hit = blocked(knowledge, stop, t)
            if hit is None or t_hit is not None:
                return Blocked(t_s if t_hit is None else t_hit, stop, t_s, hit)
        if t_hit is None:
            return None
        braking_from = self.t_switch if self.reason == "estop" else math.inf
        best: Blocked | None = None
        for t_s in dict.fromkeys((estop_switch(t, t_hit, lead, dt), t + dt)):
            if t_s >= braking_from - 1e-9:
                continue  # τ brakes at the maximum by then already
            stop = emergency_stop(self.plan, t_s, a_max)
            hit = blocked(knowledge, stop, t)
            if hit is None:
                return Blocked(t_hit, stop, t_s)
            best = Blocked(t_hit, stop, t_s, hit)  # (the earliest braking sheds the most speed)
        return best or Blocked(t_hit, None, braking_from, t_hit)

    # ------------------------------------------------------------------ candidates

    def offer(self, rnd: int, cand: Candidate | None) -> None:
        """Keep my improvement of round ``rnd`` (committed if I win the round)."""
        if cand is not None:
            self._candidates[rnd] = cand
        self._candidates = {r: c for r, c in self._candidates.items() if r >= rnd - KEEP_ROUNDS}

    def take(self, rnd: int, t: float | None, dt: float,
             checker: CollisionChecker) -> tuple[Candidate | None, str | None]:
        """My candidate of round ``rnd`` (I won it) and why not, if it no longer applies:
        ``none``, ``plan changed``, ``too late`` (its switch is before the next tick) or
        ``blocked`` (by an obstacle learnt since)."""
        cand = self._candidates.pop(rnd, None)
        if cand is None:
            return None, "none"
        if cand.base != self.id:
            return None, "plan changed"
        if t is not None and cand.t_switch < t + dt:
            return None, "too late"
        if not checker.plan_free(cand.plan, t_from=cand.t_switch):
            return None, "blocked"
        if self.plan is None:
            return None, "none"
        return cand, None

    # ------------------------------------------------------------------ anti-entropy

    def resends(self, states: dict[int, State], now: float, my_k: int) -> int:
        """Anti-entropy: how many times to re-relay my τ (0 or 1) for the neighbours whose
        states show an older plan for ``RESEND_AFTER_TICKS`` of their ticks and
        ``RESEND_AFTER_MIN`` s (one missed a relay), at most once every ``RESEND_EVERY_TICKS``
        of mine; before the mission by wall time."""
        if self.id is None or self.body is None:
            return 0
        n = 0
        for r, st in states.items():
            if st.plan is not None and st.plan >= self.id:
                self._behind_since.pop(r, None)
                continue
            k0, t0 = self._behind_since.setdefault(r, (st.k, now))
            lagging = (st.k - k0 >= RESEND_AFTER_TICKS and now - t0 > RESEND_AFTER_MIN
                       if st.k >= 0 else now - t0 > RESEND_AFTER)
            quiet = (my_k - self._last_resend_k >= RESEND_EVERY_TICKS
                     if st.k >= 0 else now - self._last_resend > RESEND_PERIOD)
            if lagging and quiet:
                self._last_resend, self._last_resend_k = now, my_k
                self._behind_since.pop(r, None)
                n += 1
        return n
