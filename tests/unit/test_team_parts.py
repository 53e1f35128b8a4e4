"""The robot's pure parts, without any network: the bid convergecast, the plan book, the two
clocks and the in-process ring."""

from __future__ import annotations

import math

import pytest

from core.model.config import load
from core.model.mission import team_view
from core.model.trajectory import Plan
from core.planner.rounds import Candidate
from core.team.clock import Lockstep, Realtime, RobotConfig, VirtualTime, make_clock
from core.team.convergecast import Convergecast, TellBids
from core.team.member import Member
from core.team.memnet import MemNet
from core.team.planbook import PlanBook
from core.team.relays import MAX_HELD
from core.team.stats import RobotStats
from core.wire import messages as msg
from core.wire.codec import DropReason, WireError
from core.wire.events import EventKind
from core.wire.messages import PlanId, State
from core.wire.relay import parse_relay, relay_payload, signed_part

SMALL = load("configs/small.toml")
ESTOP = load("configs/estop.toml")
R7 = list(range(7))


# ---------------------------------------------------------------------- convergecast
# On a ring of 7 with the holder 0, robot 3's way to 0 is 2, 1, 0: through robot 2.


def test_my_bid_waits_for_the_bids_behind_me_and_goes_on_with_them() -> None:
    cc = Convergecast(2, R7)
    assert cc.behind(0, (1, 3)) == 3
    assert cc.send(5, 0, {"me": 2}, (1, 3), deadline=10.0) == []  # held for robot 3's
    out = cc.on_bundle(0, {3: {"me": 3}}, {5}, 3, (1, 3), deadline=10.0)
    assert out == [TellBids(1, 0, {3: {"me": 3}, 2: {"me": 2}})]
    assert cc.expire(100.0, (1, 3)) == [] and cc.timeouts == 0


def test_bids_from_behind_that_come_first_wait_for_mine() -> None:
    cc = Convergecast(2, R7)
    assert cc.on_bundle(0, {3: {"me": 3}}, {5}, 3, (1, 3), deadline=10.0) == []
    assert cc.send(5, 0, {"me": 2}, (1, 3), deadline=10.0) == [
        TellBids(1, 0, {3: {"me": 3}, 2: {"me": 2}})]


def test_a_held_bid_goes_on_alone_at_its_deadline() -> None:
    cc = Convergecast(2, R7)
    cc.send(5, 0, {"me": 2}, (1, 3), deadline=10.0)
    assert cc.expire(9.9, (1, 3)) == []
    assert cc.expire(10.0, (1, 3)) == [TellBids(1, 0, {2: {"me": 2}})]
    assert cc.timeouts == 1


def test_nobody_behind_me_my_bid_goes_at_once_and_old_rounds_pass_through() -> None:
    cc = Convergecast(4, R7)  # 4's way to 0 is 5, 6, 0; nobody's way passes 4
    assert cc.behind(0, (3, 5)) is None
    assert cc.send(2, 0, {"me": 4}, (3, 5), deadline=1.0) == [TellBids(5, 0, {4: {"me": 4}})]
    # a bundle of a round I bid in already is not held
    assert cc.on_bundle(0, {3: {}}, {2}, 3, (3, 5), deadline=1.0) == [TellBids(5, 0, {3: {}})]


def test_with_two_adjacent_robots_dead_the_bids_go_the_roster_way_so_nobody_waits_in_vain() -> None:
    # roster 0..4, robots 1 and 2 dead, holder 0: the ring is 0-3-4. Robot 3's neighbours are
    # 0 (the holder, across the gap) and 4; the roster's arc from 3 to 0 runs 3, 4, 0, and 4
    # expects 3's bids behind it: 3 tells 4, not the holder straight (each waiting for a
    # bundle that never came fired a bundle-wait failsafe every round, in a real run)
    R5 = list(range(5))
    three, four = Convergecast(3, R5), Convergecast(4, R5)
    assert four.behind(0, (3, 0)) == 3
    assert four.send(7, 0, {"me": 4}, (3, 0), deadline=1.0) == []  # held for 3's
    told = three.send(7, 0, {"me": 3}, (0, 4), deadline=1.0)
    assert told == [TellBids(4, 0, {3: {"me": 3}})]
    assert four.on_bundle(0, told[0].bids, {7}, 3, (3, 0), deadline=1.0) == [
        TellBids(0, 0, {3: {"me": 3}, 4: {"me": 4}})]
    assert four.expire(100.0, (3, 0)) == [] and four.timeouts == 0


# ---------------------------------------------------------------------- plan book


def _plan(t: float = 0.0) -> Plan:
    return Plan.rest(t, SMALL.shape.start)


def test_commits_are_numbered_per_epoch_and_newer_ids_win() -> None:
    book = PlanBook(3)
    assert book.next_id(0) == PlanId(0, 0, 3)
    book.adopt(PlanId(0, 4, 1), _plan(), {}, "improve")
    assert book.next_id(0) == PlanId(0, 5, 3)
    assert book.next_id(7) == PlanId(7, 0, 3)  # a new token epoch starts the seq again
    assert book.newer(PlanId(0, 5, 0)) and book.newer(PlanId(1, 0, 0))
    assert not book.newer(PlanId(0, 4, 1)) and not book.newer(PlanId(0, 3, 4))


def test_a_won_candidate_is_checked_before_it_is_committed() -> None:
    from core.planner.knowledge import Knowledge

    checker = Knowledge(SMALL).checker
    book = PlanBook(1)
    base = PlanId(0, 0, 2)
    book.adopt(base, _plan(), {}, "first")
    cand = Candidate(3, base, _plan(), t_switch=5.0, cost=1.0)
    assert book.take(3, 1.0, 0.05, checker) == (None, "none")
    book.offer(3, cand)
    assert book.take(3, 1.0, 0.05, checker) == (cand, None)
    book.offer(4, cand)
    assert book.take(4, 4.99, 0.05, checker) == (None, "too late")
    book.offer(5, cand)
    book.adopt(PlanId(0, 1, 0), _plan(), {}, "improve")
    assert book.take(5, 1.0, 0.05, checker) == (None, "plan changed")
    for r in range(6, 12):
        book.offer(r, None)
    book.offer(12, None)
    assert book.take(7, 1.0, 0.05, checker) == (None, "none")  # old rounds are let go


def test_a_neighbour_that_lags_behind_my_plan_gets_it_again_not_every_tick() -> None:
    book = PlanBook(0)
    mine = PlanId(0, 2, 0)
    book.adopt(mine, _plan(), {"plan": "body"}, "improve")
    old = PlanId(0, 1, 4)
    assert book.resends({1: State(10, 0.0, old)}, now=1.0, my_k=10) == 0  # lag starts
    assert book.resends({1: State(12, 0.0, old)}, now=1.1, my_k=12) == 0  # 2 ticks: not yet
    assert book.resends({1: State(13, 0.0, old)}, now=1.2, my_k=13) == 1
    assert book.resends({1: State(16, 0.0, old)}, now=1.4, my_k=16) == 0  # lag restarted
    assert book.resends({1: State(19, 0.0, old)}, now=1.6, my_k=17) == 0  # quiet: 4 ticks
    assert book.resends({1: State(20, 0.0, old)}, now=1.7, my_k=18) == 1
    assert book.resends({1: State(30, 0.0, mine)}, now=2.5, my_k=30) == 0  # it caught up


# ---------------------------------------------------------------------- clocks


def test_lockstep_grows_one_chunk_per_answered_tick_and_leads_by_two_ticks() -> None:
    c = make_clock(SMALL, RobotConfig(clock="lockstep", state_wait=2.0, bundle_wait=1.0,
                                      bid_wait=3.0, winner_wait=3.5, switch_lead=0.01),
                   VirtualTime())
    assert isinstance(c, Lockstep) and c.relays_first
    assert not c.can_grow(0.0)
    c.answered(3, 0.0, team=5)
    assert c.can_grow(0.0)
    assert c.lead([5.0]) == pytest.approx(2 * SMALL.world.dt + 0.01)  # not measured
    assert (c.state_wait(), c.bundle_wait(), c.bid_wait(), c.winner_wait()) == (2.0, 1.0, 3.0, 3.5)
    assert not c.window_work(0.0) and c.backoffs == 0


def test_realtime_grows_in_its_window_on_a_credit_and_leads_by_the_round_trips() -> None:
    vt = VirtualTime(100.0)
    c = make_clock(SMALL, RobotConfig(clock="realtime", cores=2), vt)
    assert isinstance(c, Realtime) and not c.relays_first and c.state_wait() == 0.0
    dt = SMALL.world.dt
    c.observe(0, 0, 100.0)  # tick 0 taken at 100.0: tick 1 due at 100.0 + dt
    c.answered(0, 100.001, team=5)
    assert c.credit > 0
    start, end = c.grow_start, c.grow_deadline
    assert 100.001 <= start < end < 100.0 + dt
    assert not c.can_grow(start - 1e-6) and c.can_grow(start) and not c.can_grow(end)
    c.defer(0.0, 0)
    assert c.window_work(start) and not c.window_work(start - 1e-6)
    assert c.lead([]) == pytest.approx(max(2 * dt, 0.5 * SMALL.planner.round))
    assert c.lead([0.1, 0.2]) == pytest.approx(min(max(2 * dt, 0.6), SMALL.planner.round))
    c.observe(1, 3, 100.0 + dt)  # robots were late: the tree gives way
    assert c.backoffs == 1
    with pytest.raises(ValueError):
        make_clock(SMALL, RobotConfig(clock="sundial"))


# ---------------------------------------------------------------------- in-process ring


def test_memnet_relays_to_everyone_tells_a_neighbour_and_rewires_on_a_kill() -> None:
    net = MemNet(list(range(5)))
    nodes = net.nodes
    assert nodes[0].neighbours == (4, 1)
    nodes[0].relay(msg.Failure(3, "delete"))
    got = {r: nodes[r].poll().relays for r in range(1, 5)}
    assert all(len(v) == 1 and v[0].origin == 0 for v in got.values())
    assert {r: (v[0].hops, v[0].via) for r, v in got.items()} == {
        1: (1, 0), 2: (2, 1), 3: (2, 4), 4: (1, 0)}
    assert nodes[0].poll().relays == []  # not back to its origin
    bundle = msg.BidBundle(1, ((0, msg.Bid(0, 0, PlanId(0, 0, 0), None, None, None)),))
    with pytest.raises(ValueError):
        nodes[0].tell(2, bundle)
    nodes[0].tell(1, bundle)
    (told,) = nodes[1].poll().relays
    assert told.target == 1 and told.via == 0 and told.msg == bundle
    nodes[1].publish_state(State(3, 0.5, None))
    assert set(nodes[0].poll().states) == {1} and 1 not in nodes[3].poll().states
    assert nodes[0].poll().states[1].state == State(3, 0.5, None)
    net.kill(1)
    (ev,) = nodes[0].poll().rewires
    assert (ev.cause, ev.robot, ev.old, ev.new) == ("delete", 1, (4, 1), (4, 2))
    (ev,) = nodes[2].poll().rewires
    assert (ev.old, ev.new) == ((1, 3), (0, 3))
    assert nodes[3].poll().rewires == [] and nodes[0].gap() == [1]
    assert not math.isnan(net.time())


# ---------------------------------------------------------------------- relays and ticks


def _member(clock: str) -> tuple[Member, list[tuple[str, dict]]]:
    events: list[tuple[str, dict]] = []
    net = MemNet(list(range(5)))
    view = team_view(ESTOP)  # (what a robot knows: the known obstacles)
    m = Member(view, net.nodes[1], make_clock(view, RobotConfig(clock=clock), VirtualTime()),
               seed=ESTOP.seed, planner_seed=0, stats=RobotStats(),
               event=lambda kind, **f: events.append((kind, f)))
    return m, events


def _relay(m: Member, body: dict, seq: int = 0) -> None:
    """An ``O_new`` of robot 3's through robot 2, read as the transport reads it."""
    part = signed_part(3, "i", seq, msg.OBSTACLES, body)
    m.on_relay(parse_relay(2, relay_payload(2, 0, 3, 1, part), m.ctx))


def test_a_lockstep_member_applies_a_relay_of_tick_k_only_after_its_own_tick_k() -> None:
    """The sim's rule, in a run whatever the timing: every robot takes tick k before a relay
    sent while taking it reaches it."""
    (wall,) = [o for o in ESTOP.world.obstacles if not o.known]
    sensed = msg.ObstaclesMsg((wall,), 9).to_body()
    learnt = [(EventKind.OBSTACLE_LEARNT, {"obstacles": [wall.id], "via": 3})]
    m, events = _member("lockstep")
    m.take_tick(8, 8 * ESTOP.world.dt)
    _relay(m, sensed)
    assert events == [] and wall.id not in {o.id for o in m.knowledge.obstacles}
    m.took_tick()  # (still tick 8)
    assert events == []
    m.take_tick(9, 9 * ESTOP.world.dt)
    m.took_tick()
    assert events == learnt
    m.took_tick()
    assert events == learnt  # (applied once)
    m, events = _member("lockstep")  # a relay of a tick I took already: at once
    m.take_tick(10, 10 * ESTOP.world.dt)
    _relay(m, sensed)
    assert events == learnt
    m, events = _member("realtime")  # realtime: as it comes
    m.take_tick(8, 8 * ESTOP.world.dt)
    _relay(m, sensed)
    assert events == learnt


def test_relays_held_for_ticks_to_come_are_bounded() -> None:
    """A relay tagged with a tick far ahead (none comes in a lockstep run) is held, never
    applied, and past a bound dropped with a reason: it never grows without end."""
    (wall,) = [o for o in ESTOP.world.obstacles if not o.known]
    m, events = _member("lockstep")
    for i in range(MAX_HELD):
        body = msg.ObstaclesMsg((wall,), 10**9 + i).to_body()
        _relay(m, body, i)
    with pytest.raises(WireError) as err:
        _relay(m, body, 99)
    assert err.value.reason == DropReason.QUEUE_FULL
    m.take_tick(5, 5 * ESTOP.world.dt)
    m.took_tick()
    assert events == [] and m.relays.held == MAX_HELD
