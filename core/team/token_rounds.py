"""A robot's part in the token's rounds (Algorithm 2): the first plan, a round's end with my
bid and the next root, the winners I announce and hear, and, in lockstep, whether the round
being decided still holds the tick (docs/protocol.md, "Winners and the token")."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from core.model.trajectory import Plan, PlanError
from core.planner.planning import first_plan
from core.planner.rounds import RoundPlanner
from core.team.commits import Commits
from core.team.context import MemberContext
from core.team.failures import Failures
from core.team.lead import SwitchLead
from core.team.planbook import PlanBook
from core.team.protocol import Action, TokenState
from core.team.receipt import Receipt
from core.team.refusals import Refusals
from core.wire import messages as msg
from core.wire.codec import WireError
from core.wire.events import EventKind
from core.wire.messages import PlanId


@dataclass(frozen=True)
class _Await:
    """The winner of (``epoch``, ``round``) I passed the token to, on plan ``base``, having
    refused ``refused`` of its plans so far; wall-clock failsafe ``deadline``."""

    winner: int
    epoch: int
    round: int
    base: PlanId | None
    refused: int
    deadline: float


class TokenRounds:
    """Robot ``cx.me``'s rounds; ``do`` carries out the token protocol's actions, ``service``
    keeps the transport serviced during a long first plan, ``on_announced`` (fault injection)
    runs when I am announced a round's winner and do not hold the token yet."""

    def __init__(self, cx: MemberContext, roster: list[int], *, rounds: RoundPlanner,
                 proto: TokenState, book: PlanBook, commits: Commits, failures: Failures,
                 receipt: Receipt, refusals: Refusals, lead: SwitchLead,
                 do: Callable[[list[Action]], None], service: Callable[[int], None],
                 on_announced: Callable[[], None] | None) -> None:
        self.cx, self.roster, self.rounds, self.proto, self.book = cx, roster, rounds, proto, book
        self.commits, self.failures, self.receipt = commits, failures, receipt
        self.refusals = refusals
        self.lead, self.do, self.service, self.on_announced = lead, do, service, on_announced
        self.started = False  # the world said start
        self._next_round = 0.0
        self._await: _Await | None = None  # (lockstep) the winner whose τ_new holds my tick

    def start(self) -> None:
        """The world's ``start`` (once): the first plan, if I hold the token."""
        if not self.started:
            self.started = True
            self.maybe_first_plan()

    def maybe_first_plan(self) -> None:
        """The token holder plans τ from x_0 and relays it (motion starts once all hold it).

        If ``first_plan_budget`` runs out first (event ``no_plan``), it commits ``hold``: rest
        at x_0. The mission clock then runs (the robots circulate the start shape) while every
        robot's tree keeps searching from x_0, round after round, as after an e-stop (a
        persistent tree; the holder's is the tree it grew so far): the bids rank what they
        found, the winner commits the first τ (reason ``first``); only the time limit ends
        the search (docs/planner.md, "Keep searching")."""
        if not (self.started and self.proto.has_token and self.book.plan is None):
            return
        cx = self.cx
        t0 = cx.clock.now()
        last = [t0]

        def progress(done: int) -> None:
            self.service(done)  # keep the transport serviced
            now = cx.clock.now()
            if now - last[0] > 1.0:
                last[0] = now
                cx.event(EventKind.PLANNING, iterations=done,
                         nodes=self.rounds.tree.tree.size, elapsed=now - t0)

        plan, iters, wall = first_plan(self.rounds.tree, cx.scen, 0.0, progress)
        cx.stats.iterations += iters
        if plan is None:
            cx.event(EventKind.NO_PLAN, iterations=iters, wall=wall)
            self.commits.commit(Plan.rest(0.0, cx.scen.shape.start), "hold", t_switch=0.0,
                                iterations=iters, wall=wall)
            return
        self.commits.commit(plan, "first", t_switch=plan.t0, iterations=iters, wall=wall)

    def round(self, t: float) -> None:
        """Algorithm 2 at a round boundary: end the round (bid), then re-root the tree."""
        cx, book, rounds = self.cx, self.book, self.rounds
        round_s = cx.scen.planner.round
        if t + 1e-9 < self._next_round:
            return
        assert book.plan is not None
        rnd = int(round(t / round_s))
        self._next_round = (rnd + 1) * round_s
        cand = None
        if rounds.rnd >= 0:
            cx.stats.iterations += cx.clock.round_end_growth(rounds)
            try:  # (a τ the tree cannot extend, one no honest robot commits: no τ_new)
                cand = rounds.finish(book.plan, t, self.lead.seconds)
            except PlanError as err:
                cx.stats.unextendable += 1
                cx.event(EventKind.CANDIDATE_DROPPED, round=rnd, why=f"plan: {err}"[:120])
        cx.stats.rounds += 1
        if cand is not None:
            cx.stats.bids += 1
        self._searching(t)
        book.offer(rnd, cand)
        rounds.start(book.plan, book.id, t, rnd, self.lead.seconds)
        now = cx.clock.now()
        alive = [r for r in self.roster if r not in self.failures.failed]
        acts = self.proto.end_round(rnd, book.id, None if cand is None else cand.cost,
                                    rounds.cost(book.plan), alive, t=t,
                                    deadline=now + cx.clock.bid_wait())
        self.lead.bid_sent(rnd, now)
        self.do(acts)

    def send_winner(self, winner: msg.Winner) -> None:
        """Relay a round's winner (if it passes the checks the others apply); if it is not
        me, wait for its ``τ_new``."""
        cx = self.cx
        try:  # (what I say goes through the checks the others apply)
            body = msg.read(msg.Winner, winner.to_body(), cx.wire)
        except WireError as err:
            cx.event(EventKind.SEND_REFUSED, message=msg.WINNER, why=str(err)[:120])
            return
        cx.net.relay(body)
        self.commits.authority.announced(winner.round, winner.winner)
        if winner.winner != cx.me:
            self.proto.arm_retry(cx.tick.t or 0.0)
            self._await = _Await(winner.winner, winner.epoch, winner.round, self.book.id,
                                 self.commits.refused[winner.winner],
                                 cx.clock.now() + cx.clock.winner_wait())

    def decline(self, rnd: int) -> None:
        """The token passed to me with round ``rnd`` and I have nothing to commit: say so (my
        own ``winner`` of it), so the holder that passed it waits for my τ_new no more."""
        self.send_winner(msg.Winner(self.proto.epoch, rnd, self.cx.me))

    def on_winner(self, w: msg.Winner, origin: int) -> None:
        """A relayed winner: checked, then the token protocol's (it re-checks my ring gap for
        a dead holder)."""
        cx = self.cx
        bad = self.receipt.counters(w.epoch, w.round, self.book.epoch(self.proto.epoch),
                                    cx.tick.t)
        if bad is not None:
            self.refusals.refuse(msg.WINNER, bad, (w.epoch, w.round), via=origin)
            return
        if self.on_announced is not None and w.winner == cx.me and not self.proto.has_token:
            self.on_announced()  # before committing: the token dies with me
        self.commits.authority.announced(w.round, w.winner)
        self.lead.winner_heard(w.round, w.epoch == self.proto.epoch)
        a = self._await
        if (a is not None and origin == a.winner == w.winner
                and (w.epoch, w.round) >= (a.epoch, a.round)):
            self._await = None  # it took the token and has nothing to commit
        self.do(self.proto.on_winner(w))

    def busy(self, now: float) -> bool:
        """Lockstep: the holder is deciding a round, or waits for its winner's τ_new: until it
        holds a newer plan, the winner died, declined (its own ``winner``) or sent a plan I
        refused; ``winner_wait`` is a failsafe (a frozen winner), counted."""
        if self.proto.collecting:
            return True
        a = self._await
        if a is not None:
            if (a.winner not in self.failures.failed and self.book.id == a.base
                    and self.commits.refused[a.winner] == a.refused):
                if now < a.deadline:
                    return True
                self.cx.stats.failsafes["winner_wait"] += 1
            self._await = None
        return False

    def _searching(self, t: float) -> None:
        """While the team holds the start: my tree's progress, once a round."""
        if self.book.reason == "hold":
            tree = self.rounds.tree
            self.cx.event(EventKind.PLANNING, iterations=tree.stats.iterations,
                          nodes=tree.tree.size, elapsed=t)
