"""What a robot checks of what another robot says, pure: plausible counters, plans, bids.

A message that passed the wire's checks (its schema, ranges, the run's roster, the plan's own
limits: :mod:`core.wire.fields`) still comes from a robot that may be wrong or lying, even an
authenticated one. So the receiver checks it against what it knows itself (docs/protocol.md,
"Receipt checks"):

- **counters** (plan ids, token epochs, rounds) may only advance by steps the mission time
  since the receiver's own last one explains (:meth:`Receipt.epoch_ok`, :meth:`Receipt.seq_ok`,
  :meth:`Receipt.round_ok`);
- **a plan** must agree with the receiver's ``τ`` where it takes over (C1: position and velocity
  within what ``lead + dt`` of diverging at the shape's limits explains) and be free of every
  obstacle the receiver knows; an e-stop (maximum braking from its switch, checked as such) is
  not refused for where its braking ends (:meth:`Receipt.check_plan`);
- **a bid** must not claim an arrival before the fastest the shape's limits allow from ``τ``
  at the round's start (:meth:`Receipt.bid_ok`);
- **an obstacle learnt by relay** must lie where a robot of the shape could have sensed it: within
  :meth:`Receipt.sighting_reach` of the shape's centre at some time of the receiver's ``τ`` up
  to the relay's tick (:func:`out_of_sight`); one the receiver's own sensing covers without
  seeing it is forgotten (:func:`unseen`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import StrEnum, unique

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import Scenario
from core.model.geometry import Obstacle
from core.model.mission import plan_cost
from core.model.trajectory import Plan, emergency_stop
from core.wire.fields import MAX_COUNT, PlanId
from core.wire.team_msgs import Bid, PlanMsg

ESTOP_SAMPLES = 8  # times after an e-stop's switch at which it must be maximum braking


@unique
class Refused(StrEnum):
    """Why a robot refused what another said (the ``why`` of its refusal events)."""

    C1 = "c1"  # the plan does not join the receiver's τ where it takes over
    BLOCKED = "blocked"  # the plan hits an obstacle the receiver knows
    NOT_ESTOP = "not_estop"  # a plan sent as an e-stop that is not maximum braking
    FAR_SWITCH = "far_switch"  # an e-stop that brakes later than any lead explains
    EPOCH = "epoch"  # a token epoch further ahead than the mission time explains
    SEQ = "seq"  # a plan seq further ahead than the mission time explains
    ROUND = "round"  # a round the mission has not reached
    COST = "cost"  # a bid below the fastest arrival, or an "improvement" that does not improve
    STALE_BASE = "stale_base"  # a plan grown on a plan older than mine (and not my base)
    NO_EVIDENCE = "no_evidence"  # a failure claim for a robot whose token is still up
    DISPROVED = "disproved"  # an obstacle my own sensing found absent
    KNOWN = "known"  # an O_new that changes an obstacle the team knows from the start
    UNSIGHTED = "unsighted"  # an O_new further from the shape than any robot of it senses
    NOT_START = "not_start"  # a first or hold plan after the start (core/team/authority.py)
    NOT_WINNER = "not_winner"  # an improvement of a robot no holder announced a winner
    UNBLOCKED = "unblocked"  # an e-stop of a plan no obstacle I know blocks
    REPEATED = "repeated"  # a second e-stop of one origin for one obstacle


@dataclass(frozen=True)
class Refusal:
    """A refusal: ``why``, a short ``detail``, and the obstacles that block a plan."""

    why: Refused
    detail: str
    blocking: tuple[Obstacle, ...] = ()


class Receipt:
    """The receipt checks of one robot in a team of ``n`` (see the module docstring).

    ``lead_max``: the latest a switch follows its commit (``planner.round`` plus the robots'
    extra switch lead)."""

    def __init__(self, scen: Scenario, n: int, lead_max: float) -> None:
        sc = scen.shape
        self.n = n
        self.dt = scen.world.dt
        self.round_s = scen.planner.round
        self.lead_max = lead_max
        self.v_max = np.asarray(sc.v_max, float)
        self.a_max = np.asarray(sc.a_max, float)
        self.start = np.asarray(sc.start, float)
        self.goal = np.asarray(sc.goal, float)
        self.shape = sc
        self._epoch, self._epoch_at = 0, 0.0  # my epoch as last checked, since when
        self.plan_at = 0.0  # mission time I adopted my plan (:meth:`adopted`)
        self._claims: dict[int, float] = {}  # failure claims refused: re-checked until then

    def adopted(self, t: float) -> None:
        """I adopted a plan at mission time ``t`` (plan ids are checked against the time since)."""
        self.plan_at = t

    def sighting_reach(self, rho_max: float, sensing_range: float, max_error: float,
                       k_rho: float) -> float:
        """How far from the shape's centre a robot of it senses: a robot tracks ``ρ`` from
        positions off by at most ``max_error`` and lags a boundary moving at the shape's speed
        ``v`` by at most ``v / K_ρ``, so it is within ``rho_max + max_error + v / K_ρ`` of the
        centre; it senses ``sensing_range`` around; and the plan it follows differs from mine
        for at most ``lead_max`` at the shape's speed."""
        nc = self.shape.shape.n_c
        v_xy = float(np.hypot(*self.v_max[nc:nc + 2]))
        return rho_max + max_error + v_xy / k_rho + sensing_range + v_xy * self.lead_max

    # ------------------------------------------------------------------ counters

    def steps(self, since: float) -> int:
        """How many commits (or regenerations) ``since`` s of mission time can explain: every
        robot a few per tick (an improvement, an e-stop, a re-braking), and one round more."""
        ticks = math.ceil(max(0.0, since) / self.dt) + math.ceil(self.round_s / self.dt)
        return 4 * self.n * (1 + ticks)

    def epoch_ok(self, epoch: int, mine: int, since: float) -> bool:
        """A token epoch: a regeneration adds less than ``2N`` (``next_epoch``); at most ``N``
        of them in a chain at once (each for a holder lost with a robot), and one a round
        since my own epoch last rose."""
        regenerations = self.n + math.ceil(max(0.0, since) / self.round_s)
        return epoch <= min(MAX_COUNT // 2, mine + 2 * self.n * regenerations)

    def seq_ok(self, pid: PlanId, mine: PlanId | None, since: float) -> bool:
        """A plan id's seq: at most the steps since my own plan, above mine in my epoch."""
        base = mine.seq if mine is not None and mine.epoch == pid.epoch else 0
        return pid.seq <= min(MAX_COUNT // 2, base + self.steps(since))

    def counters(self, epoch: int, rnd: int | None, mine: int,
                 t: float | None) -> Refusal | None:
        """An epoch (and round) said at mission time ``t``, my epoch being ``mine``."""
        now = 0.0 if t is None else t
        if mine != self._epoch:
            self._epoch, self._epoch_at = mine, now
        if not self.epoch_ok(epoch, mine, now - self._epoch_at):
            return Refusal(Refused.EPOCH, f"epoch {epoch} after {mine}")
        if rnd is not None and not self.round_ok(rnd, t):
            return Refusal(Refused.ROUND, f"round {rnd} at t={now:.3f}")
        return None

    def plan_id(self, pid: PlanId, base: PlanId | None, mine: PlanId | None,
                t: float | None) -> Refusal | None:
        """A plan id after mine: its seq within the steps since I adopted mine, above its
        base."""
        if not self.seq_ok(pid, mine, (0.0 if t is None else t) - self.plan_at):
            return Refusal(Refused.SEQ, f"plan {pid} after {mine}")
        if base is not None and base > pid:
            return Refusal(Refused.SEQ, f"plan {pid} on a newer base {base}")
        return None

    def round_ok(self, rnd: int, t: float | None) -> bool:
        """A round the mission time ``t`` (None: before the mission) has reached, or the next."""
        now = 0 if t is None else math.floor(t / self.round_s + 1e-9)
        return rnd <= now + 1

    # ------------------------------------------------------------------ plans

    def tolerance(self, lead: float) -> tuple[np.ndarray, np.ndarray]:
        """``(Δq, Δq̇)`` two honest plans may differ by where one takes over from the other: each
        at the shape's limits for ``lead + dt`` from a common state (a sibling e-stop, a late
        plan), and at most what ``2·v_max`` explains."""
        w = lead + self.dt
        dv = np.minimum(2 * self.a_max * w, 2 * self.v_max)
        dq = np.minimum(self.a_max * w * w, 2 * self.v_max * w)
        return dq, dv

    def check_plan(self, pm: PlanMsg, mine: Plan | None, my_id: PlanId | None,
                   t: float | None, lead: float, checker: CollisionChecker,
                   my_base: PlanId | None = None) -> Refusal | None:
        """A relayed plan, against my ``τ`` (``mine``, id ``my_id``, grown on ``my_base``), at
        mission time ``t`` (None: before the mission), with my ``lead`` and my knowledge's
        ``checker``. It must grow on my plan, on my plan's base (a sibling) or on a plan newer
        than mine (one I missed); an improvement on my plan must lower its cost."""
        plan, ts = pm.plan, pm.t_switch
        now = 0.0 if t is None else t
        if (my_id is not None and pm.base is not None and pm.base < my_id
                and pm.base != my_base):
            return Refusal(Refused.STALE_BASE, f"grown on {pm.base}, older than my {my_id}")
        if pm.reason == "improve" and pm.base == my_id and mine is not None:
            old = plan_cost(mine, self.shape)
            if math.isfinite(old) and not plan_cost(plan, self.shape) < old:
                return Refusal(Refused.COST, f"cost {plan.cost():.3f} does not improve {old:.3f}")
        if pm.reason == "estop":
            bad = self._not_estop(pm, now)
            if bad is not None:
                return bad
        bad = self._c1(pm, mine, my_id, t, lead)
        if bad is not None:
            return bad
        t_from = max(now, plan.t0)
        hit = checker.first_collision(plan, t_from=t_from)
        if hit is None:
            return None
        if pm.reason == "estop":  # its braking is physics, not a choice: only what it follows
            mine_hit = None if mine is None else checker.first_collision(mine, t_from=t_from)
            if hit >= ts - 1e-9 or (mine_hit is not None and mine_hit <= hit + 1e-9):
                return None
        return Refusal(Refused.BLOCKED, f"hits a known obstacle at t={hit:.3f}",
                       blocking(checker, plan, hit))

    def _not_estop(self, pm: PlanMsg, now: float) -> Refusal | None:
        plan, ts = pm.plan, pm.t_switch
        if ts > now + self.lead_max + 2 * self.dt:
            return Refusal(Refused.FAR_SWITCH, f"e-stop switch t={ts:.3f} at t={now:.3f}")
        stop = emergency_stop(plan, ts, self.a_max)
        times = np.linspace(ts, max(ts, stop.tf), ESTOP_SAMPLES)
        q1, v1, _ = plan.state(times)
        q2, v2, _ = stop.state(times)
        tol = 1e-6 * (1.0 + np.abs(q2))
        if (abs(plan.tf - stop.tf) > 1e-6 * (1.0 + abs(stop.tf))
                or np.any(np.abs(q1 - q2) > tol) or np.any(np.abs(v1 - v2) > tol)):
            return Refusal(Refused.NOT_ESTOP, "not maximum braking from its switch")
        return None

    def _c1(self, pm: PlanMsg, mine: Plan | None, my_id: PlanId | None, t: float | None,
            lead: float) -> Refusal | None:
        """Where ``pm`` takes over from my ``τ``: at its switch if it grew on my ``τ`` (its
        base is mine), and at my next tick if that comes first (it follows my ``τ`` until
        its switch); before the mission, the first plan starts at the scenario's start."""
        plan = pm.plan
        dq, dv = self.tolerance(lead)
        if mine is None:
            if t is not None:
                return None  # (a robot that holds no plan mid-mission has nothing to check)
            q, v, _ = plan.state(np.array(plan.t0))
            if np.any(np.abs(q - self.start) > dq) or np.any(np.abs(v) > dv):
                return Refusal(Refused.C1, "the first plan does not start at the start")
            return None
        t_next = (0.0 if t is None else t) + self.dt
        times = {min(pm.t_switch, t_next)}
        if pm.base == my_id:
            times.add(pm.t_switch)
        for tc in sorted(times):
            q1, v1, _ = plan.state(np.array(tc))
            q0, v0, _ = mine.state(np.array(tc))
            eq, ev = np.abs(q1 - q0), np.abs(v1 - v0)
            if np.any(eq > dq + 1e-6 * (1 + np.abs(q0))) or np.any(ev > dv + 1e-6):
                return Refusal(Refused.C1, f"off my plan at t={tc:.3f} by |Δq|={eq.max():.3g}, "
                                           f"|Δq̇|={ev.max():.3g}")
        return None

    # ------------------------------------------------------------------ bids

    def cost_bound(self, plan: Plan, t_round: float) -> float:
        """The earliest arrival at the goal of any plan that follows ``plan`` until
        ``t_round`` or later: each dimension at ``v_max`` from ``τ(t_round)``."""
        q, _, _ = plan.state(np.array(t_round))
        return t_round + float(np.max(np.abs(self.goal - q) / self.v_max))

    def bid_ok(self, cost: float | None, bound: float) -> bool:
        return cost is None or cost >= bound - 1e-6 * (1.0 + abs(bound))

    def bid(self, bid: Bid, mine: Plan | None, my_id: PlanId | None, epoch: int,
            t: float | None) -> Refusal | None:
        """A bid (and the winner it names) as far as the mission has come, claiming no
        arrival before the fastest one from my ``τ`` at its round's start (if grown on it)."""
        bad = self.counters(bid.epoch, bid.round, epoch, t)
        h = bid.holder
        if bad is None and h is not None:
            bad = self.counters(h.epoch, h.round, epoch, t)
        if bad is None and bid.base == my_id and mine is not None:
            bound = self.cost_bound(mine, bid.round * self.round_s)
            if not self.bid_ok(bid.cost, bound):
                bad = Refusal(Refused.COST, f"cost {bid.cost:.3f} below {bound:.3f}")
        return bad

    # ------------------------------------------------------------------ failure claims

    def claim(self, rid: int, me: int, t: float | None,
              token_up: Callable[[int], bool]) -> bool:
        """Whether to believe a claim that robot ``rid`` failed: only if its token is gone
        (``token_up``: a liveliness query). One refused is re-checked at my ticks for a round
        (a router may not have heard of a death yet); claims meanwhile cost no query."""
        if rid == me:
            return False
        if rid not in self._claims and not token_up(rid):
            return True
        self._claims.setdefault(rid, (0.0 if t is None else t) + self.round_s)
        return False

    def recheck_claims(self, t: float | None, failed: set[int],
                       token_up: Callable[[int], bool]) -> list[int]:
        """The refused claims whose token is gone by now: believed."""
        now, out = 0.0 if t is None else t, []
        for rid, until in list(self._claims.items()):
            if rid in failed or not token_up(rid):
                out.append(rid)
                del self._claims[rid]
            elif now > until:
                del self._claims[rid]
        return out


def blocking(checker: CollisionChecker, plan: Plan, t_hit: float) -> tuple[Obstacle, ...]:
    """The obstacles of ``checker`` the shape along ``plan`` hits at ``t_hit``."""
    q = plan.state(np.array([t_hit]))[0]
    return tuple(o for o in checker.obstacles if checker.with_obstacles((o,)).collides(q)[0])


def out_of_sight(obs: Iterable[Obstacle], centres: np.ndarray, reach: float) -> list[Obstacle]:
    """The obstacles of ``obs`` further than ``reach`` from every one of ``centres`` (the
    shape's centre along ``τ`` up to the sighting): no robot of the shape could have sensed
    them, whoever says so."""
    c = np.asarray(centres, float).reshape(-1, 2)
    return [o for o in obs if float(np.min(o.distance(c))) > reach]


def unseen(learnt: Iterable[Obstacle], seen_ids: set[int], p: np.ndarray, sensing_range: float,
           max_error: float) -> list[Obstacle]:
    """The obstacles of ``learnt`` my own sensing must have seen and did not: the world tells a
    robot every obstacle within ``sensing_range`` of its true position, which lies within
    ``max_error`` of its noisy ``p``; so one within ``sensing_range − max_error`` of ``p`` is
    in the tick's field if it exists (world/sensing.py)."""
    reach = sensing_range - max_error
    return [o for o in learnt if o.id not in seen_ids and reach > 0
            and float(np.min(o.distance(np.asarray(p, float)[None, :]))) < reach - 1e-9]
