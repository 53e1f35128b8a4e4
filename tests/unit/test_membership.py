"""Unit tests of core.team.membership: the ring's neighbours and its rewiring, without Zenoh.

:class:`Liveliness` stands for the tokens of a run: each robot's :class:`Port` links (a
liveliness subscriber with history: the tokens already there arrive first), unlinks and probes;
token changes reach the subscribers of that one robot as queued events, delivered when the test
says so (as a node's poll would).
"""

from __future__ import annotations

import random
from collections import deque

import pytest

from core.team.membership import VERIFY_AFTER_S, Membership
from core.team.ring import neighbours
from core.wire.relay import NeighbourState

ROSTER = [0, 1, 2, 3, 4]


class Clock:
    """A clock the test moves."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class Liveliness:
    """The run's liveliness tokens and who subscribed to whose."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.tokens: dict[int, set[str]] = {}
        self.ports: dict[int, Port] = {}

    def declare(self, rid: int, inc: str) -> None:
        self.tokens.setdefault(rid, set()).add(inc)
        self._tell(rid, inc, gone=False)

    def undeclare(self, rid: int, inc: str | None = None, *, tell: bool = True) -> None:
        """Token ``inc`` of ``rid`` goes (all of them by default); ``tell`` off: no DELETE."""
        for i in sorted(self.tokens.get(rid, set()) if inc is None else {inc}):
            self.tokens[rid].discard(i)
            if tell:
                self._tell(rid, i, gone=True)

    def _tell(self, rid: int, inc: str, *, gone: bool) -> None:
        for port in self.ports.values():
            if rid in port.linked:
                port.events.append((rid, inc, gone, self.clock()))


class Port:
    """One robot's links over :class:`Liveliness` (a :class:`LinkPort`)."""

    def __init__(self, live: Liveliness, me: int) -> None:
        self.live = live
        self.linked: set[int] = set()
        self.events: deque[tuple[int, str, bool, float]] = deque()
        self.calls: list[tuple[str, int]] = []
        self.on_link: dict[int, str] = {}  # rid -> incarnation that goes as I link to it
        live.ports[me] = self

    def link(self, rid: int) -> None:
        self.calls.append(("link", rid))
        assert rid not in self.linked
        self.linked.add(rid)
        for inc in sorted(self.live.tokens.get(rid, set())):  # history
            self.events.append((rid, inc, False, self.live.clock()))
        if rid in self.on_link:
            self.live.undeclare(rid, self.on_link.pop(rid))

    def unlink(self, rid: int) -> None:
        self.calls.append(("unlink", rid))
        self.linked.remove(rid)

    def probe(self, rid: int) -> set[str]:
        self.calls.append(("probe", rid))
        return set(self.live.tokens.get(rid, set()))


class Team:
    """Memberships of every robot of a roster over one :class:`Liveliness`."""

    def __init__(self, roster: list[int], *, up: list[int] | None = None, **kw: object) -> None:
        self.clock = Clock()
        self.live = Liveliness(self.clock)
        self.new: dict[int, list[int]] = {r: [] for r in roster}
        self.ports = {r: Port(self.live, r) for r in roster}
        self.m = {r: Membership(roster, r, self.ports[r], clock=self.clock,
                                on_new_neighbour=self.new[r].append, **kw)  # type: ignore[arg-type]
                  for r in roster}
        for r in roster if up is None else up:
            self.m[r].start()
            self.live.declare(r, f"i{r}")
        self.settle()

    def settle(self, members: list[int] | None = None) -> None:
        """Deliver queued token events until none is left."""
        busy = True
        while busy:
            busy = False
            for r in self.m if members is None else members:
                port = self.ports[r]
                while port.events:
                    self.m[r].on_token(*port.events.popleft())
                    busy = True

    def kill(self, rid: int, *, tell: bool = True) -> None:
        self.live.undeclare(rid, tell=tell)
        self.m[rid].close()
        self.ports[rid].events.clear()
        del self.m[rid]

    def ring_is_consistent(self) -> bool:
        """Every live robot's neighbours are its neighbours among the live robots."""
        alive = set(self.m)
        return all(m.neighbours == neighbours(m.roster, r, alive) for r, m in self.m.items())


def state(rid: int, inc: str, seq: int, nb: tuple[int, ...]) -> NeighbourState:
    return NeighbourState(rid, inc, seq, {"seq": seq}, nb, 0.0)


# ------------------------------------------------------------------------------ start, ready


def test_start_wires_the_roster_neighbours_and_is_ready_once_their_tokens_are_seen() -> None:
    team = Team(ROSTER, up=[])
    m = team.m[0]
    m.start()
    assert m.neighbours == (4, 1) and team.ports[0].calls == [("link", 4), ("link", 1)]
    assert not m.ready() and m.rewires == []
    team.live.declare(1, "i1")
    team.settle([0])
    assert not m.ready()
    team.live.declare(4, "i4")
    team.settle([0])
    assert m.ready() and team.new[0] == []  # the initial neighbours are not "new"


def test_two_robots_close_the_ring_through_each_other_and_one_is_alone() -> None:
    assert Team([0, 1]).m[0].neighbours == (1, 1)
    solo = Team([7])
    assert solo.m[7].neighbours == (None, None) and solo.m[7].ready()
    assert solo.m[7].gap() == []


# ------------------------------------------------------------------------------ rewiring


def test_a_deleted_neighbour_is_walked_around_by_both_sides() -> None:
    team = Team(ROSTER)
    team.clock.t = 5.0
    team.kill(2)
    team.settle()
    assert team.m[1].neighbours == (0, 3) and team.m[3].neighbours == (1, 4)
    for r, added in ((1, 3), (3, 1)):
        (ev,) = team.m[r].rewires
        assert (ev.cause, ev.robot, ev.added, ev.seen_at) == ("delete", 2, (added,), 5.0)
        assert ev.latency == 0.0
        assert team.m[r].take_rewires() == [ev] and team.m[r].take_rewires() == []
        assert team.new[r] == [added]  # it may have missed relays
        assert ("unlink", 2) in team.ports[r].calls and 2 not in team.ports[r].linked
    assert team.m[0].rewires == [] and team.m[4].rewires == []
    assert team.ring_is_consistent()
    assert team.m[1].gap() == [2] and team.m[3].gap() == [2]


def test_a_death_seen_while_holding_takes_effect_when_released_with_its_time() -> None:
    """Lockstep between ticks: the neighbours keep the old ring until they took the next tick,
    then rewire with the DELETE's own time; a release without a held DELETE changes nothing."""
    team = Team(ROSTER)
    for r in (1, 3):
        team.m[r].hold(True)
    team.clock.t = 5.0
    team.kill(2)
    team.settle()
    team.clock.t = 5.2
    for r in (1, 3):
        assert team.m[r].neighbours == (r - 1, r + 1) and team.m[r].rewires == []
        team.m[r].hold(False)
        (ev,) = team.m[r].take_rewires()
        assert (ev.cause, ev.robot, ev.seen_at) == ("delete", 2, 5.0)
    assert team.ring_is_consistent()
    team.m[0].hold(True)
    team.m[0].hold(False)
    assert team.m[0].rewires == [] and team.m[0].neighbours == (4, 1)


def test_a_dead_robot_on_the_way_is_skipped_by_its_probe() -> None:
    team = Team(ROSTER)
    team.kill(3)
    team.kill(2)
    team.settle([1])  # robot 1 hears of 2 first: 3's token is gone too
    assert team.m[1].neighbours == (0, 4)
    probes = [c for c in team.ports[1].calls if c[0] == "probe"]
    assert probes == [("probe", 3), ("probe", 4), ("probe", 4)]  # nearest first; then linked
    team.settle()
    assert team.m[4].neighbours == (1, 0) and team.ring_is_consistent()


def test_a_neighbour_that_vanishes_while_i_wire_to_it_is_skipped() -> None:
    team = Team(ROSTER)
    team.ports[1].on_link[3] = "i3"  # robot 3's token goes just as robot 1 links to it
    team.kill(2)
    team.settle([1])
    (ev,) = team.m[1].rewires
    assert (ev.new, ev.added) == ((0, 4), (3, 4))
    assert team.new[1] == [4] and team.ports[1].linked == {0, 4}


def test_a_new_neighbour_gone_without_a_delete_is_found_by_the_verify_probe() -> None:
    team = Team(ROSTER)
    team.kill(2)
    team.settle()
    team.kill(3, tell=False)  # robot 1's new neighbour dies with no DELETE to robot 1
    team.clock.t += VERIFY_AFTER_S[0] / 2
    team.m[1].housekeep()
    assert team.m[1].neighbours == (0, 3)
    team.clock.t += VERIFY_AFTER_S[0]
    team.m[1].housekeep()
    assert team.m[1].neighbours == (0, 4)
    assert [(e.cause, e.robot) for e in team.m[1].rewires] == [("delete", 2), ("vanished", 3)]


def test_random_failures_leave_a_consistent_ring() -> None:
    rng = random.Random(3)
    for _ in range(60):
        n = rng.randint(2, 9)
        roster = rng.sample(range(40), n)
        team = Team(roster)
        for victim in rng.sample(roster, rng.randint(1, n - 1)):
            team.kill(victim)
            if rng.random() < 0.5:  # (or the next one dies before anyone heard of this one)
                team.settle(rng.sample(list(team.m), len(team.m)))
        team.settle(rng.sample(list(team.m), len(team.m)))
        alive = set(team.m)
        for r, m in team.m.items():
            assert m.neighbours == neighbours(roster, r, alive), (roster, alive, r)
            assert team.ports[r].linked == {x for x in m.neighbours if x is not None}


# ------------------------------------------------------------------------------ gaps, rejoin


def test_a_robot_back_in_my_gap_is_wired_in_at_maintenance() -> None:
    team = Team(ROSTER)
    team.kill(2)
    team.settle()
    team.m[2] = Membership(ROSTER, 2, team.ports[2], clock=team.clock)  # restarted
    team.m[2].start()
    team.live.declare(2, "i2-restarted")
    team.settle()
    assert team.m[1].neighbours == (0, 3)
    team.clock.t += 1.0
    team.m[1].housekeep()
    team.m[3].housekeep()
    assert team.m[1].neighbours == (0, 2) and team.m[3].neighbours == (2, 4)
    ev = team.m[1].rewires[-1]
    assert (ev.cause, ev.robot, ev.added) == ("rejoin", 2, (2,))
    assert team.new[1] == [3, 2]


def test_a_token_seen_gone_is_never_alive_again_but_a_new_incarnation_is() -> None:
    team = Team([0, 1, 2])
    m = team.m[0]
    team.m[0].on_token(2, "i2", True, 1.0)  # its DELETE, while a router still answers for it
    assert m.neighbours == (1, 1) and m.rewires[-1].cause == "delete"
    m.maintain()
    assert m.neighbours == (1, 1), "wired back to a token it saw go"
    m.on_token(1, "i1", False, 2.0)  # (a stale copy is ignored; a known one changes nothing)
    team.live.declare(2, "i2-restarted")
    m.maintain()
    assert m.neighbours == (2, 1) and m.rewires[-1].cause == "rejoin"


def test_a_neighbour_with_a_new_incarnation_is_new() -> None:
    team = Team(ROSTER)
    team.live.declare(1, "i1-again")
    team.settle()
    assert team.new[0] == [1] and team.new[2] == [1] and team.m[0].rewires == []


def test_missing_neighbours_are_dropped_after_the_grace_or_at_once() -> None:
    team = Team(ROSTER, up=[0, 1, 3, 4], missing_grace_s=2.0)  # robot 2 never comes up
    assert not team.m[1].ready()
    team.clock.t = 1.5
    team.m[1].maintain()
    assert team.m[1].neighbours == (0, 2)
    team.clock.t = 2.5
    team.m[1].maintain()
    assert team.m[1].neighbours == (0, 3) and team.m[1].rewires[-1].cause == "missing"
    team.m[3].drop_unseen()
    assert team.m[3].neighbours == (1, 4) and team.m[3].rewires[-1].cause == "missing"
    assert team.m[3].ready()


def test_maintenance_runs_once_a_period_and_not_at_all_when_off() -> None:
    team = Team(ROSTER, maintenance_s=1.0)
    for r in ROSTER:
        team.m[r].start_maintenance()
    port = team.ports[0]
    port.calls.clear()
    team.m[0].housekeep()
    assert port.calls == []  # not due yet (and no gap: nothing to probe anyway)
    off = Team(ROSTER, maintenance_s=None)
    off.kill(2)
    off.settle()
    off.clock.t += 100.0
    off.ports[1].calls.clear()
    off.m[1].housekeep()  # (the verify probes are due)
    assert ("probe", 2) not in off.ports[1].calls


# ------------------------------------------------------------------------------ states


def test_states_are_kept_per_current_neighbour_newest_first() -> None:
    team = Team(ROSTER)
    m = team.m[0]
    m.on_state(state(1, "i1", 5, (0, 2)))
    m.on_state(state(1, "i1", 4, (2,)))  # out of order: ignored
    assert m.states[1].seq == 5 and m.link_confirmed(1) and not m.confirmed()
    m.on_state(state(4, "i4", 0, (3,)))
    assert not m.link_confirmed(4)
    m.on_state(state(4, "i4", 1, (3, 0)))
    assert m.confirmed()
    m.on_state(state(1, "i1-again", 0, (0, 2)))  # a restart's seqs start again at 0
    assert m.states[1].incarnation == "i1-again"
    m.on_state(state(2, "i2", 9, (1, 3)))  # not my neighbour
    assert 2 not in m.states
    team.kill(1)
    team.settle()
    assert 1 not in team.m[0].states and not team.m[0].confirmed()


@pytest.mark.parametrize("n", [3, 5, 8])
def test_gap_is_the_robots_between_me_and_my_neighbours(n: int) -> None:
    roster = list(range(n))
    team = Team(roster)
    assert team.m[0].gap() == []
    team.kill(1)
    team.kill(n - 1)
    team.settle()
    assert team.m[0].gap() == [1, n - 1]
