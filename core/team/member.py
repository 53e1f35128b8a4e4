"""A robot as a member of the planning team (Algorithms 2 and 3), over a transport port.

It ties the pure parts together (rounds, the token, the bid convergecast, the plan book) and
carries out the actions they return; every message is validated, and a bad one is dropped and
counted by the caller. The rules are in docs/protocol.md.
"""

from __future__ import annotations

import contextlib
import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.model.config import Scenario
from core.model.geometry import Obstacle, same_obstacle
from core.model.mission import robot_seed, token_holder
from core.model.trajectory import Plan
from core.planner.knowledge import Knowledge
from core.planner.planning import first_plan
from core.planner.rounds import RoundPlanner
from core.team.clock import Lockstep, Realtime
from core.team.convergecast import Convergecast, TellBids
from core.team.planbook import PlanBook
from core.team.protocol import Action, Commit, Event, SendBid, SendWinner, TokenState
from core.team.receipt import Receipt, Refusal, Refused, out_of_sight, unseen
from core.team.transport import Transport
from core.wire import messages as msg
from core.wire.codec import DropReason, WireError
from core.wire.events import EventKind
from core.wire.messages import PlanId, PlanLimits

MAX_HELD = 64  # relays held for a tick of mine still to come
MAX_TOLD = 256  # refusals remembered as told (a re-sent one is counted, not told again)


@dataclass
class RobotStats:
    ticks: int = 0
    skipped_ticks: int = 0
    nb_timeouts: int = 0
    plans_adopted: int = 0
    plans_late: int = 0
    commits: int = 0
    estops: int = 0
    bids: int = 0  # rounds that ended with an improvement of mine
    rounds: int = 0
    resends: int = 0
    obstacles_sensed: int = 0
    obstacles_learnt: int = 0
    iterations: int = 0
    bundle_timeouts: int = 0  # bids that went on without the rest of their round's bundle
    rejected: Counter[str] = field(default_factory=Counter)  # relays dropped, by kind
    refused: Counter[str] = field(default_factory=Counter)  # receipt checks failed, by why
    obstacles_forgotten: int = 0  # learnt by relay, then not seen where my sensing covers


class Member:
    """Robot ``net.me``'s planning: rounds, token, bids, commits; ``t`` is set per tick."""

    def __init__(self, scen: Scenario, net: Transport, clock: Lockstep | Realtime, *,
                 seed: int, planner_seed: int, stats: RobotStats,
                 event: Callable[..., None]) -> None:
        self.scen, self.net, self.clock, self.stats = scen, net, clock, stats
        self.event = event
        self.me = net.me
        self.roster = list(net.roster)
        self.holder = token_holder(seed, self.roster)
        self.limits = PlanLimits.of(scen.shape)
        self.ctx = msg.Ctx(self.roster, self.limits)
        self.knowledge = Knowledge(scen)
        self.receipt = Receipt(scen, len(self.roster),
                               lead_max=scen.planner.round + clock.cfg.switch_lead)
        self._checker = self.knowledge.checker  # O as of my last tick: plans are checked on it
        self._reach = self.receipt.sighting_reach(self._checker.rho_max, scen.world.sensing_range,
                                                  scen.noise.max_error, scen.team.k_rho)
        self._by_relay: dict[int, Obstacle] = {}  # learnt by relay, not sensed by me since
        self._known = {o.id: o for o in scen.world.obstacles}  # the team knows from the start
        self._disproved: dict[int, Obstacle] = {}  # forgotten: not learnt again by relay
        self._told: set[tuple[str, Any]] = set()  # refusals already told (an event each)
        self._told_obs: dict[int, float] = {}  # obstacles relayed for refused plans: when
        seed_tree = planner_seed if self.holder == self.me else robot_seed(seed, self.me)
        self.rounds = RoundPlanner(scen, seed_tree, self.knowledge)
        self.proto = TokenState(self.me, self.roster, self.holder, retry=2 * scen.planner.round)
        self.book = PlanBook(self.me)
        self.cast = Convergecast(self.me, self.roster)
        self.failed: set[int] = set()
        self.t: float | None = None  # mission time of the last tick
        self.k = -1  # the last tick taken
        self._held: list[tuple[Any, msg.PlanMsg | msg.ObstaclesMsg]] = []  # tagged after k
        self.started = False
        self.on_announced: Callable[[], None] | None = None  # (fault injection: I won)
        self.service: Callable[[int], None] = lambda _done: None  # during a long first plan
        self._next_round = 0.0
        self._bid_wall: dict[int, float] = {}
        self._latency: deque[float] = deque(maxlen=8)  # s, bid sent -> winner received
        self._await: tuple[int, PlanId | None, float] | None = None  # (winner, base, deadline)
        self._recheck: tuple[str, dict[str, Any]] | None = None  # τ changed by relay
        self._learnt: tuple[float, list[int]] | None = None  # O_new by relay: (check at, ids)
        self._unavoidable: PlanId | None = None  # the plan collision_unavoidable was told for

    @property
    def plan(self) -> Plan | None:
        return self.book.plan

    @property
    def lead(self) -> float:
        """Time (s) from a commit to its switch that lets every robot hold the plan first."""
        return self.clock.lead(list(self._latency))

    # ------------------------------------------------------------------ first plan, rounds

    def maybe_first_plan(self) -> None:
        """The token holder plans τ from x_0 and relays it (motion starts once all hold it).

        If ``first_plan_budget`` runs out first (event ``no_plan``), it commits ``hold``: rest
        at x_0. The mission clock then runs (the robots circulate the start shape) while every
        robot's tree keeps searching from x_0, round after round, as after an e-stop (a
        persistent tree; the holder's is the tree it grew so far): the bids rank what they
        found, the winner commits the first τ (reason ``first``); only the time limit ends
        the search (docs/planner.md, "Keep searching")."""
        if not (self.started and self.proto.has_token and self.plan is None):
            return
        t0 = self.clock.now()
        last = [t0]

        def progress(done: int) -> None:
            self.service(done)  # keep the transport serviced
            now = self.clock.now()
            if now - last[0] > 1.0:
                last[0] = now
                self.event(EventKind.PLANNING, iterations=done,
                           nodes=self.rounds.tree.tree.size, elapsed=now - t0)

        plan, iters, wall = first_plan(self.rounds.tree, self.scen, 0.0, progress)
        self.stats.iterations += iters
        if plan is None:
            self.event(EventKind.NO_PLAN, iterations=iters, wall=wall)
            self.commit(Plan.rest(0.0, self.scen.shape.start), "hold", t_switch=0.0,
                        iterations=iters, wall=wall)
            return
        self.commit(plan, "first", t_switch=plan.t0, iterations=iters, wall=wall)

    def _searching(self, t: float) -> None:
        """While the team holds the start: my tree's progress, once a round."""
        if self.book.reason == "hold":
            tree = self.rounds.tree
            self.event(EventKind.PLANNING, iterations=tree.stats.iterations,
                       nodes=tree.tree.size, elapsed=t)

    def round(self, t: float) -> None:
        """Algorithm 2 at a round boundary: end the round (bid), then re-root the tree."""
        round_s = self.scen.planner.round
        if t + 1e-9 < self._next_round:
            return
        assert self.plan is not None
        rnd = int(round(t / round_s))
        self._next_round = (rnd + 1) * round_s
        cand = None
        if self.rounds.rnd >= 0:
            self.stats.iterations += self.clock.round_end_growth(self.rounds)
            cand = self.rounds.finish(self.plan, t, self.lead)
        self.stats.rounds += 1
        if cand is not None:
            self.stats.bids += 1
        self._searching(t)
        self.book.offer(rnd, cand)
        self.rounds.start(self.plan, self.book.id, t, rnd, self.lead)
        now = self.clock.now()
        alive = [r for r in self.roster if r not in self.failed]
        acts = self.proto.end_round(rnd, self.book.id, None if cand is None else cand.cost,
                                    self.rounds.cost(self.plan), alive, t=t,
                                    deadline=now + self.clock.bid_wait())
        self._bid_wall[rnd] = now
        self._bid_wall = {r: w for r, w in self._bid_wall.items() if r >= rnd - 4}
        self.do(acts)

    def do(self, actions: list[Action]) -> None:
        """Carry out what the token protocol asks."""
        for a in actions:
            if isinstance(a, SendBid):
                if a.to is not None:
                    self._tell(self.cast.send(a.bid.round, a.to, a.bid,
                                              self.net.neighbours, self._bundle_deadline()))
            elif isinstance(a, SendWinner):
                try:  # (what I say goes through the checks the others apply)
                    body = msg.read(msg.Winner, a.winner.to_body(), self.ctx)
                except WireError as err:
                    self.event(EventKind.SEND_REFUSED, message=msg.WINNER, why=str(err)[:120])
                    continue
                self.net.relay(body)
                if a.winner.winner != self.me:
                    self.proto.arm_retry(self.t or 0.0)
                    self._await = (a.winner.winner, self.book.id,
                                   self.clock.now() + self.clock.cfg.nb_wait)
            elif isinstance(a, Commit):
                self._commit_candidate(a.round)
                self.maybe_first_plan()  # a regenerated token before the first plan
            elif isinstance(a, Event):
                self.event(a.kind, **a.fields)

    def expire(self, now: float) -> None:
        """Time-outs: bundles that waited long enough go on; the holder decides its round."""
        self._tell(self.cast.expire(now, self.net.neighbours))
        self.stats.bundle_timeouts = self.cast.timeouts
        self.do(self.proto.expire(now))

    def protocol_busy(self, now: float) -> bool:
        """Lockstep: the holder is deciding a round, or waits for its winner's τ_new."""
        if self.proto.collecting:
            return True
        if self._await is not None:
            winner, base, deadline = self._await
            if now < deadline and winner not in self.failed and self.book.id == base:
                return True
            self._await = None
        return False

    # ------------------------------------------------------------------ commit, adopt, e-stop

    def _commit_candidate(self, rnd: int) -> None:
        """Commit my τ* of round ``rnd`` (I won it) if it still applies."""
        cand, why = self.book.take(rnd, self.t, self.scen.world.dt, self.knowledge.checker)
        if cand is None:
            if why != "none":
                self.event(EventKind.CANDIDATE_DROPPED, round=rnd, why=why)
            return
        reason = "first" if self.book.reason == "hold" else "improve"
        self.commit(cand.plan, reason, t_switch=cand.t_switch, round=rnd)

    def check_blocked(self, why: str, **info: Any) -> None:
        """The e-stop rule (Section III-C; docs/protocol.md): if τ now hits a known obstacle,
        whoever committed it, brake from τ(t_s) and announce it (a newer plan id, so every
        robot ends on it); a stop that still hits is ``collision_unavoidable``."""
        t = self.t if self.t is not None else 0.0
        b = self.book.check_blocked(self.knowledge, t, self.lead, self.scen.world.dt,
                                    self.scen.shape.a_max)
        if b is None:
            return
        pid = self.book.id
        if b.unavoidable is not None and pid != self._unavoidable:
            self._unavoidable = pid
            self.event(EventKind.COLLISION_UNAVOIDABLE, plan=pid.to_wire() if pid else None,
                       collision_at=b.unavoidable, why=why)
        if b.stop is None:  # already braking as hard as it can
            return
        self.stats.estops += 1
        self.event(EventKind.ESTOP, why=why, collision_at=b.t_hit, t_switch=b.t_switch, **info)
        self.commit(b.stop, "estop", t_switch=b.t_switch, why=why)

    def commit(self, plan: Plan, reason: str, *, t_switch: float, **info: Any) -> None:
        """Relay τ_new around the ring and follow it."""
        pid = self.book.next_id(self.proto.epoch)
        if reason not in msg.PLAN_REASONS:
            raise ValueError(f"reason {reason!r}")
        body = msg.PlanMsg(pid, plan.digest(), self.book.id, float(t_switch), plan.cost(),
                           reason, plan, self.k)
        try:  # what the others will check: a plan they would drop is never committed
            msg.read(msg.PlanMsg, body.to_body(), self.ctx)
        except WireError as err:
            self.event(EventKind.PLAN_INVALID, plan=pid.to_wire(), reason=reason,
                       why=str(err)[:120])
            return
        old = None if self.plan is None else self.rounds.cost(self.plan)
        improvement = None if old is None or not math.isfinite(old) else old - plan.cost()
        self.net.relay(body)
        self.stats.commits += 1
        self.event(EventKind.PLAN_COMMITTED, plan=pid.to_wire(), author=self.me, cost=plan.cost(),
                   reason=reason, improvement=improvement, t_switch=t_switch, **info)
        self._adopt(pid, plan, body, hops=0, t_switch=t_switch, reason=reason,
                    base=self.book.id)

    def _adopt(self, pid: PlanId, plan: Plan, body: msg.PlanMsg, *, hops: int,
               t_switch: float, reason: str, base: PlanId | None) -> None:
        self.book.adopt(pid, plan, body, reason, t_switch, base)
        self.receipt.plan_at = self.t or 0.0
        self.stats.plans_adopted += 1
        report = msg.PlanReport(pid, plan, float(t_switch), float(self.clock.now()), int(hops),
                                plan.digest())
        self.net.send_world(report)
        if self.t is not None and t_switch < self.t - 1e-9:
            self.stats.plans_late += 1
            self.event(EventKind.PLAN_LATE, plan=pid.to_wire(), late=self.t - t_switch)
        if self.rounds.rnd >= 0:  # my tree was rooted on the old τ: restart the round on τ_new
            self.rounds.start(plan, pid, self.rounds.t_round, self.rounds.rnd, self.lead)
        if pid.author != self.me:  # checked at my next tick, once the batch is in
            why = "earlier_estop" if math.isfinite(self.book.brake_by) else "plan_adopted"
            self._recheck = (why, {"plan": pid.to_wire()})

    def sense(self, obs: tuple[Obstacle, ...] | None, p: Any = None) -> None:
        """The obstacles in range (``p``: my noisy position): a new one is learnt and relayed
        as ``O_new``, one learnt by relay that my sensing covers and does not see is forgotten;
        then τ is checked if an obstacle was sensed, τ changed by relay since the last tick,
        or ``O`` did by relay one lead ago (by then the sensing robot's e-stop is everywhere).
        The relayed plans until my next tick are checked against ``O`` as it is now."""
        if obs is not None and p is not None:
            self._forget_unseen(obs, p)
        self.failed.update(self.receipt.recheck_claims(self.t, self.failed, self.net.token_up))
        fresh = [] if obs is None else self.rounds.learn(obs)
        for o in obs or ():
            self._by_relay.pop(o.id, None)  # (sensed myself: no longer only hearsay)
        self._checker = self.knowledge.checker
        if fresh:
            self.net.relay(msg.ObstaclesMsg(tuple(fresh), self.k))
        for o in fresh:
            self.stats.obstacles_sensed += 1
            self.event(EventKind.OBSTACLE_SENSED, obstacle=o.id, relayed=True)
        recheck, self._recheck = self._recheck, None
        if self._learnt is not None and self.t is not None and self.t >= self._learnt[0] - 1e-9:
            recheck = recheck or ("obstacle_learnt", {"obstacles": self._learnt[1]})
            self._learnt = None
        if fresh:
            recheck = ("obstacle_sensed", {"obstacles": [o.id for o in fresh]})
        if recheck is not None and self.plan is not None and self.t is not None:
            self.check_blocked(recheck[0], **recheck[1])

    def _forget_unseen(self, obs: tuple[Obstacle, ...], p: Any) -> None:
        """Forget the obstacles learnt by relay that this tick's full field must have shown."""
        w = self.scen.world
        gone = unseen(self._by_relay.values(), {o.id for o in obs}, p, w.sensing_range,
                      self.scen.noise.max_error)
        if not gone:
            return
        for o in gone:
            del self._by_relay[o.id]
            self._disproved[o.id] = o
        self.rounds.forget([o.id for o in gone])
        self.stats.obstacles_forgotten += len(gone)
        self.event(EventKind.OBSTACLE_FORGOTTEN, obstacles=[o.id for o in gone])

    def sync(self, states: dict[int, msg.State], my_k: int) -> None:
        """Anti-entropy: re-relay τ to a neighbour that missed it (:meth:`PlanBook.resends`)."""
        for _ in range(self.book.resends(states, self.clock.now(), my_k)):
            self.stats.resends += 1
            assert self.book.body is not None
            self.net.relay(self.book.body)

    # ------------------------------------------------------------------ relays

    def on_relay(self, r: Any) -> None:
        if r.kind in (msg.PLAN, msg.OBSTACLES):
            body = r.msg
            assert isinstance(body, msg.PlanMsg | msg.ObstaclesMsg)
            if self.clock.lockstep and body.k > self.k:
                if len(self._held) >= MAX_HELD:  # (no lockstep robot runs that far ahead)
                    raise WireError(DropReason.QUEUE_FULL, f"relay of tick {body.k}")
                self._held.append((r, body))  # (the sender took tick k before I did)
            else:
                self._apply(r, body)
        elif r.kind == msg.FAILURE:
            self._on_failure_claim(r.msg, r.origin)
        elif r.kind == msg.BIDS:
            self._on_bids(r)
        elif r.kind == msg.WINNER:
            w = r.msg
            bad = self._epoch_refusal(w.epoch, w.round)
            if bad is not None:
                self._refuse(msg.WINNER, bad, (w.epoch, w.round), via=r.origin)
                return
            if (self.on_announced is not None and w.winner == self.me
                    and not self.proto.has_token):
                self.on_announced()  # before committing: the token dies with me
            sent = self._bid_wall.pop(w.round, None)
            if sent is not None and w.epoch == self.proto.epoch:
                self._latency.append(self.clock.now() - sent)
            self.do(self.proto.on_winner(w))  # (it re-checks my ring gap for a dead holder)
        else:
            raise WireError(DropReason.UNKNOWN_KIND, r.kind)

    def took_tick(self) -> None:
        """My tick ``k`` is taken: the relays tagged ``<= k`` that waited for it, in order.

        In the sim every robot takes tick ``k`` before any relay sent while taking it reaches
        it; holding them here makes a lockstep run obey the same rule whatever the timing."""
        due = [(r, b) for r, b in self._held if b.k <= self.k]
        self._held = [(r, b) for r, b in self._held if b.k > self.k]
        for r, b in due:
            self._apply(r, b)

    def _apply(self, r: Any, body: msg.PlanMsg | msg.ObstaclesMsg) -> None:
        if isinstance(body, msg.PlanMsg):
            if self.book.newer(body.id):
                bad = self._plan_refusal(body)
                if bad is not None:
                    self._refuse(msg.PLAN, bad, body.id, plan=body.id.to_wire(),
                                 author=body.id.author, reason=body.reason)
                    return
                self._adopt(body.id, body.plan, body, hops=r.hops, t_switch=body.t_switch,
                            reason=body.reason, base=body.base)
            return
        obs = [o for o in body.obs
               if o.id not in self._known or same_obstacle(self._known[o.id], o)]
        if len(obs) < len(body.obs):  # (the world's obstacles do not move: nobody senses that)
            self._refuse(msg.OBSTACLES, Refusal(Refused.KNOWN, "changes a known obstacle"),
                         None, via=r.origin)
        far = out_of_sight([o for o in obs if o.id not in self._known],
                           self._centres_until(body.k), self._reach)
        if far:  # (where nobody of us could have sensed it: an obstacle over the goal)
            self._refuse(msg.OBSTACLES, Refusal(Refused.UNSIGHTED, f"{len(far)} out of sight"),
                         None, via=r.origin)
            obs = [o for o in obs if o not in far]
        n = len(obs)
        obs = [o for o in obs if not self._was_disproved(o)]
        if len(obs) < n:
            self._refuse(msg.OBSTACLES, Refusal(Refused.DISPROVED, "sensed absent before"),
                         None, via=r.origin)
        fresh = self.rounds.learn(obs)
        for o in fresh:
            self._by_relay[o.id] = o
        if fresh:
            self.stats.obstacles_learnt += len(fresh)
            self.event(EventKind.OBSTACLE_LEARNT, obstacles=[o.id for o in fresh], via=r.origin)
            # checked once the sensing robot's own e-stop is everywhere: one lead on
            due, ids = self._learnt or ((self.t or 0.0) + self.lead, [])
            self._learnt = (due, ids + [o.id for o in fresh])

    # ------------------------------------------------------------------ receipt checks

    def _epoch_refusal(self, epoch: int, rnd: int | None = None) -> Refusal | None:
        return self.receipt.counters(epoch, rnd, self._epoch(), self.t)

    def _epoch(self) -> int:
        """My token epoch (or my plan's, if newer)."""
        return max(self.proto.epoch, 0 if self.book.id is None else self.book.id.epoch)

    def _plan_refusal(self, pm: msg.PlanMsg) -> Refusal | None:
        """A newer plan of another robot: plausible id, C1 with τ, free of what I know."""
        return (self._epoch_refusal(pm.id.epoch)
                or self.receipt.plan_id(pm.id, pm.base, self.book.id, self.t)
                or self.receipt.check_plan(pm, self.plan, self.book.id, self.t, self.lead,
                                           self._checker, self.book.base))

    def _refuse(self, kind: str, bad: Refusal, key: Any, **info: Any) -> None:
        """Count a refusal; tell it once (an event) per message, and relay the obstacles that
        block a refused plan so its author learns them."""
        self.stats.refused[bad.why] += 1
        self.stats.rejected[kind] += 1
        if key is not None and (kind, key) in self._told:
            return
        if key is not None:
            if len(self._told) >= MAX_TOLD:
                self._told.clear()
            self._told.add((kind, key))
        kind_ev = EventKind.PLAN_REFUSED if kind == msg.PLAN else EventKind.RELAY_REFUSED
        self.event(kind_ev, message=kind, why=bad.why, detail=bad.detail[:120], **info,
                   **({"blocking": [o.id for o in bad.blocking]} if bad.blocking else {}))
        t = self.t or 0.0
        tell = [o for o in bad.blocking if o.id not in self._known  # (everyone knows those)
                and t >= self._told_obs.get(o.id, -math.inf) + self.scen.planner.round]
        if tell:  # (at most once a round each: forged plans cannot make me flood the ring)
            self._told_obs.update((o.id, t) for o in tell)
            self.net.relay(msg.ObstaclesMsg(tuple(tell), self.k))

    def _centres_until(self, k: int) -> np.ndarray:
        """The shape's centre along my ``τ`` from its start to tick ``k`` (my tick if unset),
        at every tick: where the robots that sensed anything up to then were."""
        nc = self.scen.shape.shape.n_c
        if self.plan is None:
            return np.asarray(self.scen.shape.start, float)[None, nc:nc + 2]
        dt = self.scen.world.dt
        t_k = (k if k >= 0 else max(self.k, 0)) * dt
        times = np.arange(self.plan.t0, max(t_k, self.plan.t0) + dt, dt)
        return self.plan.state(times)[0][:, nc:nc + 2]

    def _was_disproved(self, o: Obstacle) -> bool:
        d = self._disproved.get(o.id)
        return d is not None and same_obstacle(d, o)

    def _on_bids(self, r: Any) -> None:
        """A bundle from the neighbour behind me: every bid in it is for the holder and for
        the robots on the way (they learn the newest winner from it); then it goes on."""
        bundle = r.msg
        bids = {}
        for sender, bid in bundle.bids:
            bad = self.receipt.bid(bid, self.plan, self.book.id, self._epoch(), self.t)
            if bad is not None:
                self._refuse(msg.BIDS, bad, (sender, bid.epoch, bid.round), robot=sender)
                continue
            bids[sender] = bid
            self.do(self.proto.on_bid(bid, sender))
        if bundle.to == self.me or not bids:
            return
        rounds = {bid.round for bid in bids.values()}
        self._tell(self.cast.on_bundle(bundle.to, bids, rounds, r.via,
                                       self.net.neighbours, self._bundle_deadline()))

    def _on_failure_claim(self, f: msg.Failure, origin: int) -> None:
        """Another robot says ``f.robot`` left: believed only if its token is gone for me too
        (:meth:`Receipt.claim`)."""
        if f.robot in self.failed:
            return
        if self.receipt.claim(f.robot, self.me, self.t, self.net.token_up):
            self.failed.add(f.robot)
            return
        self._refuse(msg.FAILURE, Refusal(Refused.NO_EVIDENCE, "its token is up"),
                     (f.robot, origin), robot=f.robot, via=origin)

    def _bundle_deadline(self) -> float:
        return self.clock.now() + self.clock.bundle_wait()

    def _tell(self, tells: list[TellBids]) -> None:
        for tb in tells:
            with contextlib.suppress(ValueError):  # (a rewire took it away just now)
                bundle = msg.BidBundle(tb.to, tuple(tb.bids.items()))
                self.net.tell(tb.nb, bundle)

    def on_failure(self, ev: Any) -> None:
        """A neighbour is gone (or back): relay ``failure`` for it and any the walk skipped."""
        if ev.cause in msg.FAILURE_CAUSES:
            # the robot that went, and any the walk skipped: the ring routes around them all
            for rid in dict.fromkeys([ev.robot, *self.net.gap()]):
                if rid not in self.failed:
                    self.failed.add(rid)
                    self.net.relay(msg.Failure(rid, ev.cause))
        else:
            self.failed.discard(ev.robot)
        self.do(self.proto.check_ring(self.net.prev, rnd=max(0, self.rounds.rnd)))
