"""Unit tests of core.team.ring: neighbour walks and relay de-duplication (pure, no Zenoh)."""

from __future__ import annotations

import heapq
import random

import pytest

from core.team.ring import (
    RelayDeduper,
    RelayFlood,
    check_roster,
    neighbours,
    next_alive,
    on_way,
    walk,
)

ROSTER = [0, 1, 2, 3, 4]


# ------------------------------------------------------------------------------------ walk


def test_walk_both_directions_visits_everyone_once_nearest_first() -> None:
    assert list(walk(ROSTER, 2, +1)) == [3, 4, 0, 1]
    assert list(walk(ROSTER, 2, -1)) == [1, 0, 4, 3]
    assert list(walk([7], 7, +1)) == []


def test_walk_follows_roster_order_not_id_order() -> None:
    roster = [10, 3, 7, 1]
    assert list(walk(roster, 3, +1)) == [7, 1, 10]
    assert list(walk(roster, 3, -1)) == [10, 1, 7]


@pytest.mark.parametrize(
    ("roster", "me"), [([0, 1, 1], 0), ([0, 1, 2], 5)], ids=["duplicate", "not-in-roster"]
)
def test_bad_roster_is_rejected(roster: list[int], me: int) -> None:
    with pytest.raises(ValueError):
        check_roster(roster, me)
    with pytest.raises(ValueError):
        neighbours(roster, me, set(roster))


def test_walk_rejects_bad_direction() -> None:
    with pytest.raises(ValueError):
        list(walk(ROSTER, 0, 2))


# ------------------------------------------------------------------------------- neighbours


def test_all_alive_gives_roster_neighbours_with_wrap() -> None:
    alive = set(ROSTER)
    assert neighbours(ROSTER, 0, alive) == (4, 1)
    assert neighbours(ROSTER, 2, alive) == (1, 3)
    assert neighbours(ROSTER, 4, alive) == (3, 0)


def test_dead_robots_are_skipped_on_both_sides() -> None:
    alive = {0, 3, 4}  # 1 and 2 dead (adjacent)
    assert neighbours(ROSTER, 0, alive) == (4, 3)
    assert neighbours(ROSTER, 3, alive) == (0, 4)
    assert neighbours(ROSTER, 4, alive) == (3, 0)


def test_both_sides_of_a_gap_point_at_each_other() -> None:
    for dead in ROSTER:
        alive = set(ROSTER) - {dead}
        for me in alive:
            prev, nxt = neighbours(ROSTER, me, alive)
            assert neighbours(ROSTER, nxt, alive)[0] == me
            assert neighbours(ROSTER, prev, alive)[1] == me


def test_me_counts_as_alive_even_if_not_in_alive_set() -> None:
    assert neighbours(ROSTER, 2, {1, 3}) == (1, 3)


def test_two_survivors_prev_equals_next() -> None:
    assert neighbours(ROSTER, 1, {1, 3}) == (3, 3)
    assert neighbours(ROSTER, 3, {1, 3}) == (1, 1)
    assert neighbours([5, 9], 5, {5, 9}) == (9, 9)


def test_one_survivor_has_no_neighbours() -> None:
    assert neighbours(ROSTER, 2, {2}) == (None, None)
    assert neighbours(ROSTER, 2, set()) == (None, None)
    assert neighbours([7], 7, {7}) == (None, None)


def test_predicate_is_lazy_and_nearest_first() -> None:
    asked: list[int] = []

    def alive(rid: int) -> bool:
        asked.append(rid)
        return rid in {4, 1}

    assert next_alive(ROSTER, 2, +1, alive) == 4
    assert asked == [3, 4]
    asked.clear()
    assert neighbours(ROSTER, 2, alive) == (1, 4)
    assert asked == [3, 4, 1]  # the prev side stops at the first alive robot


def test_random_alive_sets_are_consistent_rings() -> None:
    rng = random.Random(1)
    for _ in range(300):
        n = rng.randint(1, 9)
        roster = rng.sample(range(50), n)
        alive = {r for r in roster if rng.random() < 0.6}
        for me in alive:
            prev, nxt = neighbours(roster, me, alive)
            if len(alive) == 1:
                assert (prev, nxt) == (None, None)
                continue
            assert prev in alive and nxt in alive and me not in (prev, nxt)
            if len(alive) == 2:
                assert prev == nxt
            # Following "next" visits every alive robot exactly once, in roster order.
            order, cur = [me], nxt
            while cur != me:
                order.append(cur)
                cur = neighbours(roster, cur, alive)[1]
            assert sorted(order) == sorted(alive)
            k = roster.index(me)
            assert order == [r for r in roster[k:] + roster[:k] if r in alive]


# ---------------------------------------------------------------------------------- deduper


def test_dedup_in_order() -> None:
    d = RelayDeduper(window=8)
    assert [d.accept("a", s) for s in range(5)] == [True] * 5
    assert [d.accept("a", s) for s in range(5)] == [False] * 5
    assert d.tracked("a") == 0 and d.floor("a") == 5  # contiguous seqs fold into the floor


def test_dedup_origins_are_independent() -> None:
    d = RelayDeduper()
    assert d.accept(1, 0) and d.accept(2, 0) and d.accept((1, "inc-b"), 0)
    assert not d.accept(1, 0) and not d.accept((1, "inc-b"), 0)
    assert len(d) == 3


def test_dedup_out_of_order_within_window() -> None:
    d = RelayDeduper(window=8)
    assert d.accept("a", 3)
    assert d.accept("a", 1)
    assert not d.accept("a", 3)
    assert d.seen("a", 1) and not d.seen("a", 0) and not d.seen("a", 2)
    assert d.accept("a", 0) and d.accept("a", 2)
    assert d.floor("a") == 4 and d.tracked("a") == 0


def test_dedup_too_old_counts_as_seen() -> None:
    d = RelayDeduper(window=4)
    assert d.accept("a", 100)
    assert d.floor("a") == 97
    assert not d.accept("a", 96)  # more than window behind the newest: stale, dropped
    assert d.accept("a", 97) and d.accept("a", 99)
    assert not d.accept("a", 99)


def test_dedup_memory_is_bounded() -> None:
    d = RelayDeduper(window=16, max_origins=4)
    rng = random.Random(2)
    for _ in range(5000):
        origin = rng.randrange(6)
        d.accept(origin, rng.randrange(10_000))
        assert len(d) <= 4
        assert all(d.tracked(o) < 16 for o in range(6))


def test_dedup_forgets_least_recent_origin() -> None:
    d = RelayDeduper(max_origins=2)
    d.accept("a", 0)
    d.accept("b", 0)
    d.accept("a", 1)  # a is now the most recent
    d.accept("c", 0)  # evicts b
    assert d.seen("a", 0) and d.seen("c", 0) and not d.seen("b", 0)


def test_dedup_exactly_once_under_shuffled_duplicates() -> None:
    d = RelayDeduper(window=64)
    rng = random.Random(3)
    stream = [(o, s) for o in range(3) for s in range(200)] * 3
    # Keep disorder local (within the window): shuffle blocks of 20.
    stream.sort(key=lambda p: (p[1] // 20, rng.random()))
    delivered = [p for p in stream if d.accept(*p)]
    assert sorted(delivered) == sorted(set(stream))


def test_dedup_rejects_negative_seq_and_bad_params() -> None:
    with pytest.raises(ValueError):
        RelayDeduper().accept("a", -1)
    with pytest.raises(ValueError):
        RelayDeduper(window=0)


# ---------------------------------------------------------------------------------- flood


def flood_ring(n: int, seed: int, *, resend_shorter: bool = True
               ) -> tuple[list[int], list[int], int]:
    """Flood one relay from robot 0 round an ``n``-ring of :class:`RelayFlood`, each
    publication reaching each neighbour after its own random (heavy-tailed) delay.

    Returns per robot how many times it was delivered, the hops of its fewest-hops copy, and
    the number of publications. ``resend_shorter=False``: the short way's duplicate is never
    forwarded (plain first-copy flooding), for comparison.
    """
    rng = random.Random(seed)
    floods = [RelayFlood(n) for _ in range(n)]
    delivered = [0] * n
    events: list[tuple[float, int, int]] = []  # (arrival time, robot, hops)
    pubs = 0

    def publish(at: float, me: int, hops: int) -> None:
        nonlocal pubs
        pubs += 1
        for nb in {(me - 1) % n, (me + 1) % n} - {me}:
            heapq.heappush(events, (at + rng.paretovariate(1.2), nb, hops + 1))

    floods[0].originated("o", 0)
    publish(0.0, 0, 0)
    while events:
        at, me, hops = heapq.heappop(events)
        deliver, forward = floods[me].receive("o", 0, hops)
        delivered[me] += deliver
        if forward and (deliver or resend_shorter):
            publish(at, me, hops)
    fewest = [min(f.hops()["fewest"], default=0) for f in floods]
    return delivered, fewest, pubs


@pytest.mark.parametrize("n", [2, 3, 5, 8, 15, 30])
def test_flood_delivers_once_and_within_half_the_ring(n: int) -> None:
    """Whatever the order copies arrive in, every robot is delivered the relay exactly once
    and hears a copy within ⌊N/2⌋ hops (the ring's diameter); a resend happens only when
    copies overtook."""
    over_plain = 0
    for seed in range(300):
        delivered, fewest, pubs = flood_ring(n, seed)
        assert delivered == [0] + [1] * (n - 1), seed
        assert max(fewest) <= n // 2, (seed, fewest)
        plain_delivered, plain_fewest, plain_pubs = flood_ring(n, seed, resend_shorter=False)
        assert plain_delivered == delivered and plain_pubs == n and pubs >= n
        over_plain += max(plain_fewest) > n // 2
    if n >= 8:  # (the check has teeth: plain flooding breaks the bound for these orders)
        assert over_plain > 0


def test_flood_counts_first_and_fewest_hops() -> None:
    f = RelayFlood(7)  # bound 3
    assert f.receive("o", 0, 6) == (True, True)  # first copy, the long way: delivered
    assert f.receive("o", 0, 6) == (False, False)  # same hops again: nothing
    assert f.receive("o", 0, 2) == (False, True)  # the short way: forwarded once more
    assert f.receive("o", 0, 1) == (False, False)  # (already within the bound)
    assert f.receive("o", 1, 3) == (True, True)
    assert f.receive("o", 1, 7) == (False, False)
    assert f.hops() == {"first": {3: 1, 6: 1}, "fewest": {1: 1, 3: 1}}
    f.originated("me", 0)
    assert f.receive("me", 0, 7) == (False, False)  # my own relay coming back
    with pytest.raises(ValueError):
        RelayFlood(0)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 7, 10])
def test_on_way_is_the_shorter_arc_to_the_target(n: int) -> None:
    roster = [10 * k + 3 for k in range(n)]  # ids are not positions
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            way = [k for k in range(n) if on_way(roster, roster[i], roster[j], roster[k])]
            ahead, back = (j - i) % n, (i - j) % n
            assert len(way) == min(ahead, back)  # target included, origin not
            assert j in way and i not in way
            if ahead <= back:  # (a tie goes the increasing way)
                assert way == sorted((i + d) % n for d in range(1, ahead + 1))
            else:
                assert way == sorted((i - d) % n for d in range(1, back + 1))
