"""The token protocol (core.team.protocol), pure: bids, winners, passes, re-sends, regeneration.

A :class:`Team` delivers the relays of N :class:`TokenState` machines in-process (optionally
dropping deliveries), kills robots and closes the ring as the real one does, and checks the
invariants the issue asks for: never more than one token per epoch, stale epochs ignored, and
the planning loop never deadlocks.
"""

from __future__ import annotations

import math
import random

from hypothesis import given, settings
from hypothesis import strategies as st

from core.team.protocol import Commit, Say, SendBid, SendWinner, TokenState, gap, next_epoch
from core.team.ring import neighbours
from core.wire.events import EventKind
from core.wire.messages import Bid, PlanId, Winner

BASE = PlanId(0, 0, 0)


class Team:
    """N token machines over a perfect (or lossy) all-reaching relay."""

    def __init__(self, n: int, holder: int = 0, drop: float = 0.0, seed: int = 0) -> None:
        self.roster = list(range(n))
        self.alive = set(self.roster)
        self.tok = {r: TokenState(r, self.roster, holder, retry=2.0) for r in self.roster}
        self.rng = random.Random(seed)
        self.drop = drop
        self.rnd = 0
        self.commits: list[tuple[int, int, int]] = []  # (robot, epoch, round)
        self.events: list[tuple[int, Say]] = []
        self.claims: dict[int, set[int]] = {}  # epoch -> robots that held the token in it

    def _run(self, queue: list[tuple[int, object]]) -> None:
        while queue:
            r, a = queue.pop(0)
            if r not in self.alive:
                continue
            if isinstance(a, SendBid | SendWinner):
                for o in sorted(self.alive - {r}):
                    if self.rng.random() < self.drop:
                        continue
                    t = self.tok[o]
                    got = t.on_bid(a.bid, r) if isinstance(a, SendBid) else t.on_winner(a.winner)
                    queue += [(o, x) for x in got]
            elif isinstance(a, Commit):
                self.commits.append((r, self.tok[r].epoch, a.round))
            elif isinstance(a, Say):
                self.events.append((r, a))
            self._check()

    def _check(self) -> None:
        """Never two live robots holding the token in one epoch."""
        held: dict[int, list[int]] = {}
        for r in self.alive:
            t = self.tok[r]
            if t.has_token:
                held.setdefault(t.epoch, []).append(r)
                self.claims.setdefault(t.epoch, set()).add(r)
        assert all(len(v) == 1 for v in held.values()), held

    def round(self, costs: dict[int, float | None] | None = None) -> None:
        self.rnd += 1
        queue: list[tuple[int, object]] = []
        for r in sorted(self.alive):
            c = None if costs is None else costs.get(r)
            queue += [(r, a) for a in self.tok[r].end_round(
                self.rnd, BASE, c, 50.0, self.alive, t=float(self.rnd), deadline=0.0)]
        self._run(queue)
        queue = []
        for r in sorted(self.alive):  # deadlines passed: decide with what arrived
            queue += [(r, a) for a in self.tok[r].expire(1.0)]
        self._run(queue)

    def kill(self, *victims: int) -> None:
        self.alive -= set(victims)
        queue: list[tuple[int, object]] = []
        for r in sorted(self.alive):
            prev, _ = neighbours(self.roster, r, self.alive)
            queue += [(r, a) for a in self.tok[r].check_ring(prev, rnd=self.rnd)]
        self._run(queue)

    def holders(self) -> list[int]:
        return [r for r in sorted(self.alive) if self.tok[r].has_token]

    def kinds(self, kind: str) -> list[tuple[int, dict]]:
        return [(r, e.fields) for r, e in self.events if e.kind == kind]


def test_cheapest_bid_wins_and_takes_the_token() -> None:
    team = Team(5, holder=2)
    team.round({0: 40.0, 3: 38.0, 4: 38.0})
    assert team.commits == [(3, 0, 1)]  # 38 ties between 3 and 4: the lower id
    assert team.holders() == [3]
    assert all(team.tok[r].holder == 3 for r in team.alive)
    rounds = team.kinds(EventKind.ROUND)
    assert rounds[0][1]["bids"] == 3 and rounds[0][1]["winner"] == 3


def test_holder_commits_its_own_improvement_and_keeps_the_token() -> None:
    team = Team(4, holder=1)
    team.round({1: 30.0, 2: 31.0})
    assert team.commits == [(1, 0, 1)] and team.holders() == [1]


def test_no_bids_means_no_commit_but_a_heartbeat() -> None:
    team = Team(4, holder=1)
    team.round()
    assert team.commits == [] and team.holders() == [1]
    assert team.kinds(EventKind.ROUND)[0][1]["bids"] == 0


def test_bids_grown_on_another_plan_do_not_count() -> None:
    t = TokenState(0, [0, 1, 2], holder=0)
    t.end_round(1, BASE, None, 50.0, [0, 1, 2], t=1.0, deadline=math.inf)
    t.on_bid(Bid(0, 1, PlanId(0, 7, 1), 3.0, 47.0, None), 1)  # grown on an old plan
    acts = t.on_bid(Bid(0, 1, BASE, None, None, None), 2)
    winner = [a.winner for a in acts if isinstance(a, SendWinner)]
    assert winner == [Winner(0, 1, 0)] and not any(isinstance(a, Commit) for a in acts)


def test_holder_waits_for_every_bid_then_the_deadline_decides() -> None:
    t = TokenState(0, [0, 1, 2], holder=0)
    assert t.end_round(1, BASE, None, 50.0, [0, 1, 2], t=1.0, deadline=5.0) == []
    assert t.collecting
    assert t.on_bid(Bid(0, 1, BASE, 2.0, 48.0, None), 1) == []  # robot 2 not heard yet
    assert t.expire(4.9) == []
    acts = t.expire(5.0)
    assert Winner(0, 1, 1) in [a.winner for a in acts if isinstance(a, SendWinner)]
    assert not t.collecting and t.holder == 1


def test_a_bid_that_arrives_before_my_round_end_is_kept() -> None:
    t = TokenState(0, [0, 1], holder=0)
    t.on_bid(Bid(0, 1, BASE, 5.0, 45.0, None), 1)
    acts = t.end_round(1, BASE, None, 50.0, [0, 1], t=1.0, deadline=math.inf)
    assert Winner(0, 1, 1) in [a.winner for a in acts if isinstance(a, SendWinner)]


def test_a_lost_winner_is_resent_until_the_token_moves_on() -> None:
    h = TokenState(0, [0, 1, 2], holder=0, retry=2.0)
    h.end_round(1, BASE, None, 50.0, [0, 1, 2], t=1.0, deadline=math.inf)
    h.on_bid(Bid(0, 1, BASE, None, None, None), 2)
    acts = h.on_bid(Bid(0, 1, BASE, 4.0, 46.0, None), 1)
    assert Winner(0, 1, 1) in [a.winner for a in acts if isinstance(a, SendWinner)]
    h.arm_retry(1.0)
    # the winner message was lost: robot 1 never took the token
    resend = [a for a in h.end_round(3, BASE, None, 50.0, [0, 1, 2], t=3.0, deadline=0.0)
              if isinstance(a, SendWinner)]
    assert resend == [SendWinner(Winner(0, 1, 1))]
    w = TokenState(1, [0, 1, 2], holder=0)
    assert Commit(1, taken=True) in w.on_winner(Winner(0, 1, 1))
    assert w.on_winner(Winner(0, 1, 1)) == []  # a second copy is not a second token
    h.on_winner(Winner(0, 4, 1))  # the new holder's heartbeat: the pass is acknowledged
    assert [a for a in h.end_round(9, BASE, None, 50.0, [0, 1, 2], t=9.0, deadline=0.0)
            if isinstance(a, SendWinner)] == []


def test_regenerated_epochs_are_new_and_never_shared() -> None:
    for e in range(40):  # from any epoch, five robots make five new, distinct epochs
        new = [next_epoch(e, slot, 5) for slot in range(5)]
        assert len(set(new)) == 5 and min(new) > e
        assert all(x % 5 == slot for slot, x in enumerate(new))  # the creator is in the epoch


def test_gap_is_what_the_ring_skipped() -> None:
    roster = [0, 1, 2, 3, 4]
    assert gap(roster, 3, 1) == [2]
    assert gap(roster, 0, 3) == [4]
    assert gap(roster, 2, 1) == []
    assert gap(roster, 2, None) == [1, 0, 4, 3]


def test_dead_holder_regenerated_once_by_its_successor() -> None:
    team = Team(5, holder=2)
    team.kill(2)
    assert team.holders() == [3]
    regen = team.kinds(EventKind.TOKEN_REGENERATED)
    assert [(r, f["epoch"], f["lost"]) for r, f in regen] == [(3, 8, 2)]  # (0 // 5 + 1)·5 + 3
    assert all(team.tok[r].epoch == 8 and team.tok[r].holder == 3 for r in team.alive)
    team.round({0: 40.0})
    assert team.commits == [(0, 8, 1)]


def test_two_adjacent_failures_with_the_holder() -> None:
    team = Team(6, holder=2)
    team.kill(2, 3)
    assert team.holders() == [4]
    assert len(team.kinds(EventKind.TOKEN_REGENERATED)) == 1


def test_winner_dies_before_committing() -> None:
    team = Team(5, holder=0)
    team.round({3: 30.0})
    assert team.holders() == [3]
    team.commits.clear()
    team.kill(3)
    assert team.holders() == [4] and team.tok[4].epoch == 9


def test_old_epoch_messages_are_ignored() -> None:
    t = TokenState(1, [0, 1, 2], holder=0)
    t.on_winner(Winner(1, 5, 2))  # epoch 1: robot 2 regenerated it
    assert t.holder == 2 and t.epoch == 1
    assert t.on_winner(Winner(0, 9, 1)) == []  # a late epoch-0 pass to me: ignored
    assert not t.has_token and t.stale == 1
    t2 = TokenState(2, [0, 1, 2], holder=2)
    t2.epoch = 1
    t2.end_round(6, BASE, None, 50.0, [0, 1, 2], t=6.0, deadline=math.inf)
    assert t2.on_bid(Bid(0, 6, BASE, 9.0, 41.0, None), 0) == []  # an epoch-0 bid
    assert t2.stale == 1


def test_a_newer_epoch_takes_the_token_from_a_stale_holder() -> None:
    t = TokenState(0, [0, 1, 2], holder=0)
    acts = t.on_winner(Winner(1, 3, 2))
    assert not t.has_token and t.epoch == 1
    assert any(isinstance(a, Say) and a.kind == EventKind.TOKEN_YIELDED for a in acts)


@settings(max_examples=80, deadline=None)
@given(n=st.integers(3, 8), holder=st.integers(0, 7), seed=st.integers(0, 10_000),
       drop=st.sampled_from([0.0, 0.1, 0.3]),
       plan=st.lists(st.tuples(st.integers(0, 7), st.integers(0, 2)), max_size=6))
def test_random_failures_never_two_tokens_per_epoch_and_no_deadlock(
        n: int, holder: int, seed: int, drop: float, plan: list[tuple[int, int]]) -> None:
    team = Team(n, holder=holder % n, drop=drop, seed=seed)
    rng = random.Random(seed)
    for victim, when in plan:
        for _ in range(when):
            team.round({r: rng.uniform(10, 49) for r in team.alive if rng.random() < 0.5})
        victim %= n
        if victim in team.alive and len(team.alive) > 1:
            team.kill(victim)
    team.drop = 0.0  # the network heals: the team must converge on one live holder
    for _ in range(4):
        team.round({r: rng.uniform(10, 49) for r in team.alive if rng.random() < 0.5})
    assert len(team.holders()) == 1
    h = team.holders()[0]
    assert all(team.tok[r].holder == h for r in team.alive)
    before, commits = len(team.kinds(EventKind.ROUND)), len(team.commits)
    team.round({min(team.alive): 5.0})
    assert len(team.kinds(EventKind.ROUND)) == before + 1  # rounds are still decided
    if len(team.alive) > n / 2:
        assert team.commits[-1][0] == min(team.alive)
    else:  # survivors that are no majority of the team commit nothing, and say so
        assert len(team.commits) == commits and team.kinds(EventKind.NO_QUORUM)
    regen_epochs = [f["epoch"] for _, f in team.kinds(EventKind.TOKEN_REGENERATED)]
    assert len(regen_epochs) == len(set(regen_epochs))
