"""Who may commit what, as every receiver checks it, pure (docs/protocol.md, "Authority").

A plan that passed the wire's checks (its bounds, its author the relay's signed origin:
:mod:`core.wire.fields`, :mod:`core.wire.relay`) and the receipt's (C1 with mine, free of what I
know: :mod:`core.team.receipt`) still needs its author's right to commit it:

- ``improve``: only a winner a holder announced commits one: refused if I heard the winner of
  the round of its commit tick and it is not one of the winners I heard for the last
  :data:`KEEP_ROUNDS` rounds (a winner's ``winner`` message goes out before its plan and
  reaches every robot by as few hops as the plan; one I missed, a relay lost, holds nothing
  against it);
- ``first`` and ``hold``: only before my first plan, or while the team holds the start;
- ``estop``: only if the plan it brakes (my ``τ``, or the base my ``τ`` replaced when the e-stop
  grew on that base) hits an obstacle I know from now, and at most one per origin per obstacle
  (or per plan of mine it brakes, when my ``τ`` is itself braking).
"""

from __future__ import annotations

from collections import OrderedDict

from core.model.collision import CollisionChecker
from core.model.trajectory import Plan
from core.team.receipt import Refusal, Refused, blocking
from core.wire.messages import PlanId, PlanMsg

KEEP_ROUNDS = 4  # rounds back whose announced winners may still commit their improvement
MAX_ESTOPS = 256  # (origin, obstacle) e-stops remembered


class Authority:
    """The rights of the other robots' plans, as robot ``me`` has seen them announced."""

    def __init__(self, me: int, dt: float, round_s: float) -> None:
        self.me, self.dt, self.round_s = me, dt, round_s
        self._winners: dict[int, set[int]] = {}  # round -> the winners announced for it
        self._estops: OrderedDict[tuple[int, object], None] = OrderedDict()
        self._checked: tuple[int, object] | None = None  # the e-stop key of the last check

    def announced(self, rnd: int, winner: int) -> None:
        """The holder announced ``winner`` for round ``rnd`` (or I did, as the holder)."""
        self._winners.setdefault(rnd, set()).add(winner)
        newest = max(self._winners)
        for r in [r for r in self._winners if r < newest - KEEP_ROUNDS]:
            del self._winners[r]

    def winner(self, author: int, k: int) -> bool:
        """Whether ``author`` may commit an improvement at tick ``k``: a winner I heard for one
        of the last rounds, or I did not hear the winner of ``k``'s round."""
        rnd = int((max(k, 0) * self.dt + 1e-9) // self.round_s)
        recent = [w for r, w in self._winners.items() if rnd - KEEP_ROUNDS <= r <= rnd + 1]
        return rnd not in self._winners or any(author in w for w in recent)

    def check(self, pm: PlanMsg, mine: Plan | None, my_reason: str | None, my_id: PlanId | None,
              replaced: tuple[PlanId | None, Plan | None], t: float | None,
              checker: CollisionChecker) -> Refusal | None:
        """Whether ``pm``'s author may commit it: see the module docstring. ``replaced``: the
        plan my ``τ`` replaced (its id and plan), ``checker``: what I know now."""
        author, reason = pm.id.author, pm.reason
        self._checked = None
        if reason in ("first", "hold"):
            if mine is not None and my_reason != "hold":
                return Refusal(Refused.NOT_START, f"a {reason} plan after the start")
            return None
        if reason == "improve":
            if not self.winner(author, pm.k):
                return Refusal(Refused.NOT_WINNER, f"robot {author} won no round announced")
            return None
        if reason == "estop":
            return self._estop(pm, mine, my_reason, my_id, replaced, t, checker)
        return None

    def _estop(self, pm: PlanMsg, mine: Plan | None, my_reason: str | None,
               my_id: PlanId | None, replaced: tuple[PlanId | None, Plan | None],
               t: float | None, checker: CollisionChecker) -> Refusal | None:
        if mine is None:
            return None  # (nothing of mine it brakes)
        now = 0.0 if t is None else t
        braked = [mine]
        if replaced[1] is not None and replaced[0] is not None and pm.base == replaced[0]:
            braked.append(replaced[1])  # (a sibling of my τ: it brakes the base mine replaced)
        for plan in braked:
            hit = checker.first_collision(plan, t_from=max(now, plan.t0))
            if hit is not None:
                obs = tuple(sorted(o.id for o in blocking(checker, plan, hit)))
                return self._once(pm.id.author, obs)
        if my_reason == "estop":  # (my τ brakes already: one more, braking earlier, once)
            return self._once(pm.id.author, ("braking", my_id))
        return Refusal(Refused.UNBLOCKED, "an e-stop of a plan no obstacle I know blocks")

    def _once(self, origin: int, what: object) -> Refusal | None:
        key = (origin, what)
        if key in self._estops:
            return Refusal(Refused.REPEATED, f"a second e-stop of robot {origin} for {what}")
        self._checked = key  # (kept once the plan passed every other check: :meth:`adopted`)
        return None

    def adopted(self) -> None:
        """The plan last checked passed every check and is adopted: an e-stop's (origin,
        obstacle) is used up."""
        if self._checked is not None:
            self._estops[self._checked] = None
            self._checked = None
            if len(self._estops) > MAX_ESTOPS:
                self._estops.popitem(last=False)
