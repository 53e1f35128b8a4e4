"""No split brain (core/team/quorum.py and its gate in TokenState.decide): a team cut in two
commits on one side at most; after the heal one token, one side committing again."""

from __future__ import annotations

import random

from hypothesis import given, settings
from hypothesis import strategies as st

from core.team.protocol import Commit, Say, SendBid, SendWinner, TokenState
from core.team.quorum import has_quorum, majority, sides_that_may_commit
from core.team.ring import neighbours
from core.wire.events import EventKind
from core.wire.messages import PlanId

BASE = PlanId(0, 0, 0)


def test_majority_of_the_roster() -> None:
    assert [majority(range(n)) for n in (1, 2, 3, 4, 5, 9)] == [1, 2, 2, 3, 3, 5]
    assert has_quorum(range(5), [0, 1, 2]) and not has_quorum(range(5), [3, 4])
    assert not has_quorum(range(4), [0, 1])  # half is no majority
    assert not has_quorum(range(5), [3, 4, 7, 8])  # strangers do not count
    assert sides_that_may_commit(range(5), [{0, 1, 2}, {3, 4}]) == [0]
    assert sides_that_may_commit(range(4), [{0, 1}, {2, 3}]) == []


class Sides:
    """N token machines; each hears only the robots of its side (a partition)."""

    def __init__(self, n: int, holder: int) -> None:
        self.roster = list(range(n))
        self.tok = {r: TokenState(r, self.roster, holder) for r in self.roster}
        self.sides = [set(self.roster)]
        self.rnd = 0
        self.commits: list[tuple[int, int]] = []  # (robot, round)
        self.events: list[tuple[int, Say]] = []

    def side(self, r: int) -> set[int]:
        return next(s for s in self.sides if r in s)

    def _run(self, queue: list[tuple[int, object]]) -> None:
        while queue:
            r, a = queue.pop(0)
            if isinstance(a, SendBid | SendWinner):
                for o in sorted(self.side(r) - {r}):
                    t = self.tok[o]
                    got = t.on_bid(a.bid, r) if isinstance(a, SendBid) else t.on_winner(a.winner)
                    queue += [(o, x) for x in got]
            elif isinstance(a, Commit):
                self.commits.append((r, a.round))
            elif isinstance(a, Say):
                self.events.append((r, a))

    def split(self, *groups: set[int]) -> None:
        """Cut the team into ``groups``; each side sees the others die and rewires."""
        self.sides = [set(g) for g in groups]
        queue: list[tuple[int, object]] = []
        for r in self.roster:
            prev, _ = neighbours(self.roster, r, self.side(r))
            queue += [(r, a) for a in self.tok[r].check_ring(prev, rnd=self.rnd)]
        self._run(queue)

    def round(self, rng: random.Random) -> None:
        self.rnd += 1
        queue: list[tuple[int, object]] = []
        for r in self.roster:
            cost = rng.uniform(10, 49) if rng.random() < 0.7 else None
            queue += [(r, a) for a in self.tok[r].end_round(
                self.rnd, BASE, cost, 50.0, self.side(r), t=float(self.rnd), deadline=0.0)]
        self._run(queue)
        queue = [(r, a) for r in self.roster for a in self.tok[r].expire(1.0)]
        self._run(queue)

    def holders(self) -> list[int]:
        return [r for r in self.roster if self.tok[r].has_token]


def test_a_partition_of_two_from_five_commits_on_the_majority_side_only() -> None:
    rng = random.Random(1)
    team = Sides(5, holder=3)  # the token is on the side that will be the minority
    team.round(rng)
    team.split({0, 1, 2}, {3, 4})
    before = len(team.commits)
    for _ in range(6):
        team.round(rng)
    during = team.commits[before:]
    assert during and {r for r, _ in during} <= {0, 1, 2}
    said = {r for r, e in team.events if e.kind == EventKind.NO_QUORUM}
    assert said and said <= {3, 4}  # the minority's holder says why it commits nothing
    team.split(set(team.roster))  # the heal: one ring again
    for _ in range(3):
        team.round(rng)
    assert len(team.holders()) == 1
    late = team.commits[-3:]
    assert late and len(team.commits) > len(during) + before


@settings(max_examples=60, deadline=None)
@given(n=st.integers(3, 9), holder=st.integers(0, 8), seed=st.integers(0, 10_000),
       cut=st.sets(st.integers(0, 8), min_size=1))
def test_at_most_one_side_commits_whatever_the_cut(n: int, holder: int, seed: int,
                                                   cut: set[int]) -> None:
    rng = random.Random(seed)
    team = Sides(n, holder=holder % n)
    team.round(rng)
    a = {r % n for r in cut}
    b = set(team.roster) - a
    if not b:
        return
    team.split(a, b)
    before = len(team.commits)
    for _ in range(5):
        team.round(rng)
    sides = {0 if r in a else 1 for r, _ in team.commits[before:]}
    assert len(sides) <= 1
    assert all(has_quorum(team.roster, a if s == 0 else b) for s in sides)


def test_the_referee_counts_distinct_plans_followed_per_tick() -> None:
    from world.following import PlansFollowed

    pf = PlansFollowed()
    for t, n in [(0.0, 1), (0.05, 2), (0.1, 3), (0.15, 2), (0.2, 1), (0.25, 2)]:
        pf.tick(t, n)
    assert pf.summary() == {"most": 3, "ticks": {"1": 2, "2": 3, "3": 1},
                            "spans": [[0.05, 0.2, 3], [0.25, -1.0, 2]]}
