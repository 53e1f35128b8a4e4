"""A robot as a member of the planning team (Algorithms 2 and 3), over a transport port.

A thin coordinator: it builds the parts (the token's rounds, commits and adoptions, the bids,
failures, the obstacle hearsay, refusals, the relays' dispatch), carries out the token
protocol's actions, and runs a tick's sensing. Every message is validated, and a bad one is
dropped and counted by the caller. The rules are in docs/protocol.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from core.model.config import Scenario
from core.model.geometry import Obstacle
from core.model.mission import robot_seed, token_holder
from core.model.trajectory import Plan
from core.planner.knowledge import Knowledge
from core.planner.rounds import RoundPlanner
from core.team.authority import Authority
from core.team.bidding import Bidding
from core.team.clock import Lockstep, Realtime
from core.team.commits import Commits
from core.team.context import LastTick, MemberContext
from core.team.failures import Failures
from core.team.hearsay import Hearsay
from core.team.lead import SwitchLead
from core.team.planbook import PlanBook
from core.team.protocol import Action, Commit, Say, SendBid, SendWinner, TokenState
from core.team.receipt import Receipt
from core.team.refusals import Refusals
from core.team.relays import RelayHandlers, Relays
from core.team.stats import RobotStats
from core.team.token_rounds import TokenRounds
from core.team.transport import Transport
from core.wire import messages as msg
from core.wire.events import EventKind
from core.wire.messages import PlanLimits


class Member:
    """Robot ``net.me``'s planning: rounds, token, bids, commits; the owner calls
    :meth:`take_tick` per tick and :meth:`start` at the world's start. ``service`` keeps the
    transport serviced during a long first plan; ``on_announced`` (fault injection) runs when
    I am announced a round's winner."""

    def __init__(self, scen: Scenario, net: Transport, clock: Lockstep | Realtime, *,
                 seed: int, planner_seed: int, stats: RobotStats, event: Callable[..., None],
                 service: Callable[[int], None] | None = None,
                 on_announced: Callable[[], None] | None = None) -> None:
        self.scen, self.net, self.clock, self.stats = scen, net, clock, stats
        self.me = net.me
        self.roster = list(net.roster)
        self.holder = token_holder(seed, self.roster)
        self.ctx = msg.Ctx(self.roster, PlanLimits.of_scenario(scen))
        self._tick = LastTick()
        self.cx = cx = MemberContext(scen, net, clock, stats, event, self.ctx, self._tick)
        self.knowledge = Knowledge(scen)
        self.receipt = Receipt(scen, len(self.roster),
                               lead_max=scen.planner.round + clock.cfg.switch_lead)
        rho_max = self.knowledge.checker.rho_max
        self.hearsay = Hearsay(scen, self.receipt.sighting_reach(
            rho_max, scen.world.sensing_range, scen.noise.max_error, scen.team.k_rho))
        seed_tree = planner_seed if self.holder == self.me else robot_seed(seed, self.me)
        self.rounds = RoundPlanner(scen, seed_tree, self.knowledge)
        self.proto = TokenState(self.me, self.roster, self.holder, retry=2 * scen.planner.round)
        self.book = PlanBook(self.me)
        self.switch_lead = SwitchLead(clock)
        self.refusals = Refusals(cx, known=frozenset(self.hearsay.known))
        self.authority = Authority(self.me, scen.world.dt, scen.planner.round)
        self.commits = Commits(cx, book=self.book, rounds=self.rounds, knowledge=self.knowledge,
                               receipt=self.receipt, proto=self.proto, refusals=self.refusals,
                               lead=self.switch_lead, authority=self.authority)
        self.failures = Failures(cx, receipt=self.receipt, refusals=self.refusals)
        self.bidding = Bidding(cx, self.roster, book=self.book, proto=self.proto,
                               receipt=self.receipt, refusals=self.refusals, do=self.do)
        self.token = TokenRounds(cx, self.roster, rounds=self.rounds, proto=self.proto,
                                 book=self.book, commits=self.commits, failures=self.failures,
                                 receipt=self.receipt, refusals=self.refusals,
                                 lead=self.switch_lead, do=self.do,
                                 service=service or (lambda _done: None),
                                 on_announced=on_announced)
        self.relays = Relays(cx, RelayHandlers(
            plan=self.commits.on_plan, obstacles=self._on_obstacles,
            failure=self._on_failure_claim, bids=self.bidding.on_bundle,
            winner=self.token.on_winner))

    @property
    def t(self) -> float | None:
        """Mission time of the last tick taken (None: none yet)."""
        return self._tick.t

    @property
    def k(self) -> int:
        """The last tick taken (-1: none yet)."""
        return self._tick.k

    @property
    def started(self) -> bool:
        return self.token.started

    @property
    def plan(self) -> Plan | None:
        return self.book.plan

    @property
    def failed(self) -> set[int]:
        return self.failures.failed

    @property
    def lead(self) -> float:
        """Time (s) from a commit to its switch that lets every robot hold the plan first."""
        return self.switch_lead.seconds

    # ------------------------------------------------------------------ what the owner calls

    def take_tick(self, k: int, t: float) -> None:
        """Tick ``k`` at mission time ``t`` is mine (before :meth:`sense` and :meth:`round`)."""
        self._tick.take(k, t)

    def start(self) -> None:
        """The world said start: the first plan, if I hold the token (once)."""
        self.token.start()

    def round(self, t: float) -> None:
        """A round's boundary: :meth:`TokenRounds.round`."""
        self.token.round(t)

    def relink(self) -> None:
        """Each turn of the loop: the bundles that wait for a new neighbour to be wired to me."""
        self.bidding.relink()

    def expire(self, now: float) -> None:
        """Time-outs: bundles that waited long enough go on; the holder decides its round (in
        lockstep both are failsafes, counted: a message or a death ends those waits)."""
        self.bidding.expire(now)
        acts = self.proto.expire(now)
        if acts and self.clock.lockstep:
            self.stats.failsafes["bid_wait"] += 1
        self.do(acts)

    def protocol_busy(self, now: float) -> bool:
        """Lockstep: the holder is deciding a round, or waits for its winner's τ_new."""
        return self.token.busy(now)

    def sync(self, states: dict[int, msg.State], my_k: int) -> None:
        """Anti-entropy: :meth:`Commits.sync`."""
        self.commits.sync(states, my_k)

    def on_relay(self, r: Any) -> None:
        """A relay of the team: :meth:`Relays.on_relay`."""
        self.relays.on_relay(r)

    def took_tick(self) -> None:
        """My tick is taken: the lockstep relays that waited for it (:meth:`Relays.took_tick`)."""
        self.relays.took_tick()

    def on_failure(self, ev: Any) -> None:
        """A neighbour is gone (or back): relay ``failure``, then re-check my ring gap."""
        self.failures.on_rewire(ev)
        self._lost()
        self.do(self.proto.check_ring(self.net.prev, rnd=max(0, self.rounds.rnd)))

    def _on_failure_claim(self, f: msg.Failure, origin: int) -> None:
        before = len(self.failures.failed)
        self.failures.on_claim(f, origin)
        if len(self.failures.failed) > before:
            self._lost()

    def _lost(self) -> None:
        """Robots I hold for failed: the round I decide waits for their bids no more, and what
        I told one of them goes to the neighbour that took its place (a death, not a clock,
        ends those waits)."""
        self.bidding.rewired(self.failures.failed)
        self.do(self.proto.lost(self.failures.failed))

    def do(self, actions: list[Action]) -> None:
        """Carry out what the token protocol asks."""
        for a in actions:
            if isinstance(a, SendBid):
                self.bidding.send(a)
            elif isinstance(a, SendWinner):
                self.token.send_winner(a.winner)
            elif isinstance(a, Commit):
                if not self.commits.commit_candidate(a.round) and a.taken:
                    self.token.decline(a.round)
                self.token.maybe_first_plan()  # a regenerated token before the first plan
            elif isinstance(a, Say):
                self.cx.event(a.kind, **a.fields)

    # ------------------------------------------------------------------ obstacles

    def sense(self, obs: tuple[Obstacle, ...] | None, p: Any = None) -> None:
        """The obstacles in range (``p``: my noisy position): a new one is learnt and relayed
        as ``O_new``, one learnt by relay that my sensing covers and does not see is forgotten;
        then τ is checked if an obstacle was sensed, τ changed by relay since the last tick,
        or ``O`` did by relay one lead ago (by then the sensing robot's e-stop is everywhere).
        The relayed plans until my next tick are checked against ``O`` as it is now."""
        cx = self.cx
        if obs is not None and p is not None:
            gone = self.hearsay.disproved_by(obs, p)
            if gone:
                self.rounds.forget([o.id for o in gone])
                self.stats.obstacles_forgotten += len(gone)
                cx.event(EventKind.OBSTACLE_FORGOTTEN, obstacles=[o.id for o in gone])
        if self.failures.recheck():
            self._lost()
        fresh = [] if obs is None else self.rounds.learn(obs)
        self.hearsay.sensed(obs or ())
        self.commits.hold_knowledge()
        if fresh:
            self.net.relay(msg.ObstaclesMsg(tuple(fresh), self.k))
        for o in fresh:
            self.stats.obstacles_sensed += 1
            cx.event(EventKind.OBSTACLE_SENSED, obstacle=o.id, relayed=True)
        recheck = self.commits.take_recheck()
        learnt = self.hearsay.due(self.t)
        if learnt is not None:
            recheck = recheck or ("obstacle_learnt", {"obstacles": learnt})
        if fresh:
            recheck = ("obstacle_sensed", {"obstacles": [o.id for o in fresh]})
        if recheck is not None and self.plan is not None and self.t is not None:
            self.commits.check_blocked(recheck[0], **recheck[1])

    def _on_obstacles(self, r: Any, body: msg.ObstaclesMsg) -> None:
        """A relayed ``O_new``: screened by my hearsay rules, the rest learnt."""
        seen = self.hearsay.screen(body.obs, self.plan, body.k, self.k)
        for bad in seen.refusals:
            self.refusals.refuse(msg.OBSTACLES, bad, None, via=r.origin)
        fresh = self.rounds.learn(seen.learn)
        # checked once the sensing robot's own e-stop is everywhere: one lead on
        self.hearsay.learnt(fresh, (self.t or 0.0) + self.lead)
        if fresh:
            self.stats.obstacles_learnt += len(fresh)
            self.cx.event(EventKind.OBSTACLE_LEARNT, obstacles=[o.id for o in fresh],
                          via=r.origin)
