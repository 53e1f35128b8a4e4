"""The receipt checks (core/team/receipt.py, applied by the parts of core/team/member.py): what an
authenticated robot says is still checked. Each refusal is asserted with its reason, and the
honest path next to it still adopts. Pure: one robot's decision core over the in-process ring."""

from __future__ import annotations

import numpy as np
import pytest

from core.model.config import load
from core.model.geometry import circle
from core.model.mission import team_view
from core.model.trajectory import Plan, emergency_stop
from core.team.clock import RobotConfig, VirtualTime, make_clock
from core.team.member import Member
from core.team.membership import Membership
from core.team.memnet import MemNet
from core.team.protocol import SendWinner
from core.team.receipt import Refused
from core.team.robot import RobotCore
from core.team.stats import RobotStats
from core.wire import messages as msg
from core.wire.codec import WireError
from core.wire.events import EventKind
from core.wire.fields import MAX_COUNT, MAX_SEND_RATE
from core.wire.messages import PlanId
from core.wire.relay import NeighbourState, parse_relay, relay_payload, signed_part

SMALL = team_view(load("configs/small.toml"))
START = SMALL.shape.start
ACC = np.array([0.0, 0.5, 0.0, 0.0])  # along x at a_max
MINE = PlanId(0, 3, 2)
THEIRS = PlanId(0, 4, 3)  # the next id, another robot's


def _tau() -> Plan:
    """τ: 8 m along x from the start, at rest from t = 8 s (clear of every known obstacle)."""
    return Plan.from_controls(0.0, START, np.zeros(4), [4.0, 4.0], [ACC, -ACC])


def _fast() -> Plan:
    """τ until t = 4 s, then on along x at 2 m/s into the known circle at (45, 22)."""
    return Plan.from_controls(0.0, START, np.zeros(4), [4.0, 16.0, 4.0], [ACC, 0 * ACC, -ACC])


def _member(plan: Plan | None = None) -> tuple[Member, MemNet, list[tuple[str, dict]]]:
    events: list[tuple[str, dict]] = []
    net = MemNet(list(range(5)))
    m = Member(SMALL, net.nodes[1], make_clock(SMALL, RobotConfig(), VirtualTime()),
               seed=SMALL.seed, planner_seed=0, stats=RobotStats(),
               event=lambda kind, **f: events.append((kind, f)))
    if plan is not None:
        m.book.adopt(MINE, plan, {}, "improve", 0.0, None)
    m.take_tick(20, 1.0)
    m.authority.announced(0, 3)  # (robot 3 won round 0: its improvement is its to commit)
    return m, net, events


def _send(m: Member, kind: str, body: dict, origin: int = 3) -> None:
    """``body`` relayed by ``origin`` through robot 2, read as the transport reads it (a body
    it drops raises here)."""
    part = signed_part(origin, "i", 0, kind, body)
    m.on_relay(parse_relay(2, relay_payload(2, 0, origin, 1, part), m.ctx))


def _plan_msg(plan: Plan, pid: PlanId = THEIRS, *, base: PlanId | None = MINE,
              t_switch: float = 4.0, reason: str = "improve") -> dict:
    return msg.PlanMsg(pid, plan.digest(), base, t_switch, plan.cost(), reason, plan, 20).to_body()


def _refusals(events: list[tuple[str, dict]]) -> list[tuple[str, str]]:
    return [(k, f["why"]) for k, f in events
            if k in (EventKind.PLAN_REFUSED, EventKind.RELAY_REFUSED)]


def test_a_plan_that_joins_my_plan_and_is_free_is_adopted() -> None:
    m, _, events = _member(_tau())
    later = Plan.from_controls(0.0, START, np.zeros(4), [4.0, 2.0, 4.0], [ACC, 0 * ACC, -ACC])
    _send(m, msg.PLAN, _plan_msg(later))
    assert m.book.id == PlanId(0, 4, 3) and _refusals(events) == []


def test_a_plan_off_my_plan_where_it_takes_over_is_refused_c1() -> None:
    m, _, events = _member(_tau())
    t = _tau()
    off = Plan(t=t.t, q=t.q + [0.0, 0.0, 3.0, 0.0], v=t.v, a=t.a)  # 3 m off in y
    _send(m, msg.PLAN, _plan_msg(off))
    assert m.book.id == MINE and _refusals(events) == [(EventKind.PLAN_REFUSED, Refused.C1)]
    assert m.stats.refused == {Refused.C1: 1}
    _send(m, msg.PLAN, _plan_msg(off))  # sent again: counted, told once
    assert m.stats.refused == {Refused.C1: 2} and len(_refusals(events)) == 1


def test_a_plan_into_a_known_obstacle_is_refused_and_the_obstacle_told() -> None:
    m, net, events = _member(_tau())
    _send(m, msg.PLAN, _plan_msg(_fast()))
    assert m.book.id == MINE
    (ev,) = [f for k, f in events if k == EventKind.PLAN_REFUSED]
    wall = next(o for o in SMALL.world.obstacles if o.kind == "circle")
    assert ev["why"] == Refused.BLOCKED and ev["blocking"] == [wall.id]
    assert net.nodes[3].poll().relays == []  # (the team knows it from the start)
    m, net, events = _member(_tau())
    post = circle(50, 36.0, 20.0, 0.5)  # sensed by me, just past where τ stops
    m.sense((post,), np.array([20.0, 20.0]))
    assert [r.kind for r in net.nodes[3].poll().relays] == [msg.OBSTACLES]  # (O_new)
    _send(m, msg.PLAN, _plan_msg(_fast()))
    (ev,) = [f for k, f in events if k == EventKind.PLAN_REFUSED]
    assert ev["why"] == Refused.BLOCKED and ev["blocking"] == [post.id]
    (told,) = net.nodes[3].poll().relays
    told_obs = [o.to_wire() for o in told.msg.obs]
    assert told.kind == msg.OBSTACLES and told_obs == [post.to_wire()]  # the author learns it


def test_an_estop_is_not_refused_for_where_its_braking_ends_but_a_fake_one_is() -> None:
    m, _, events = _member(_fast())  # (I follow the plan into the circle)
    stop = emergency_stop(_fast(), 9.0, SMALL.shape.a_max)  # brakes into the circle's margin
    assert m.knowledge.checker.first_collision(stop) is not None
    body = _plan_msg(stop, t_switch=9.0, reason="estop")
    _send(m, msg.PLAN, body)  # at t = 1 s: no lead explains braking only at 9 s
    assert m.book.id == MINE and _refusals(events) == [(EventKind.PLAN_REFUSED,
                                                          Refused.FAR_SWITCH)]
    m.take_tick(160, 8.0)
    _send(m, msg.PLAN, body)
    assert m.book.id == PlanId(0, 4, 3) and len(_refusals(events)) == 1
    m, _, events = _member(_fast())  # "estop" that is no braking at all (of a blocked τ)
    _send(m, msg.PLAN, _plan_msg(_fast(), t_switch=1.1, reason="estop"))
    assert m.book.id == MINE and _refusals(events) == [(EventKind.PLAN_REFUSED,
                                                          Refused.NOT_ESTOP)]


@pytest.mark.parametrize(("pid", "why"), [
    (PlanId(MAX_COUNT, MAX_COUNT, 3), Refused.EPOCH),  # every later commit would overflow
    (PlanId(0, MAX_COUNT, 3), Refused.SEQ),
    (PlanId(61, 0, 3), Refused.EPOCH)])  # 5 robots, 1 s in: 2N per regeneration, N + 1 of them
def test_plan_ids_may_only_advance_by_plausible_steps(pid: PlanId, why: Refused) -> None:
    m, _, events = _member(_tau())
    _send(m, msg.PLAN, _plan_msg(_tau(), pid))
    assert m.book.id == MINE and _refusals(events) == [(EventKind.PLAN_REFUSED, why)]
    assert m.book.next_id(m.proto.epoch) == PlanId(0, 4, 1)  # my commits stay in range


def test_winners_far_ahead_are_refused_and_nothing_received_is_re_encoded_unguarded() -> None:
    m, _, events = _member(_tau())
    with pytest.raises(WireError):  # out of the declared range: dropped by the reader
        _send(m, msg.WINNER, {"epoch": 2**64 - 1, "round": 1, "winner": 3})
    _send(m, msg.WINNER, msg.Winner(MAX_COUNT // 2 + 1, 1, 3).to_body())
    _send(m, msg.WINNER, msg.Winner(0, 10**6, 3).to_body())
    assert _refusals(events) == [(EventKind.RELAY_REFUSED, Refused.EPOCH),
                                 (EventKind.RELAY_REFUSED, Refused.ROUND)]
    assert m.proto.epoch == 0 and m.proto.holder != 3
    _send(m, msg.WINNER, msg.Winner(5, 1, 3).to_body())  # a regeneration: believed
    assert m.proto.epoch == 5 and m.proto.holder == 3
    m.proto.epoch = MAX_COUNT  # (however it got there) what I say is checked before it goes
    m.do([SendWinner(msg.Winner(MAX_COUNT + 5, 1, 1))])
    assert events[-1][0] == EventKind.SEND_REFUSED


def test_a_bid_below_the_fastest_arrival_is_refused() -> None:
    m, _, events = _member(_tau())
    bound = m.receipt.cost_bound(_tau(), 1.0)  # |Δx| = 68 − 18.25 m at 2 m/s from τ(1)
    assert bound == pytest.approx(1.0 + (68.0 - 18.25) / 2.0)

    def bundle(cost: float) -> dict:
        return msg.BidBundle(1, ((3, msg.Bid(0, 1, MINE, 1.0, cost, None)),)).to_body()

    _send(m, msg.BIDS, bundle(bound + 1.0))
    assert _refusals(events) == [] and 3 in m.proto._early[(0, 1)]
    _send(m, msg.BIDS, bundle(bound / 2))
    assert _refusals(events) == [(EventKind.RELAY_REFUSED, Refused.COST)]
    assert m.proto._early[(0, 1)][3].cost == bound + 1.0  # the refused bid counts for nothing


def test_a_failure_claim_needs_the_token_gone() -> None:
    m, net, events = _member(_tau())
    _send(m, msg.FAILURE, msg.Failure(3, "delete").to_body(), origin=4)
    _send(m, msg.FAILURE, msg.Failure(1, "delete").to_body(), origin=4)  # me
    assert m.failed == set() and _refusals(events) == [
        (EventKind.RELAY_REFUSED, Refused.NO_EVIDENCE)] * 2
    net.kill(3)  # its token goes: the refused claim is believed at my next tick
    m.sense(None)
    assert m.failed == {3}
    net.kill(0)
    _send(m, msg.FAILURE, msg.Failure(0, "delete").to_body(), origin=4)
    assert m.failed == {0, 3}


def test_an_obstacle_learnt_by_relay_is_forgotten_where_my_sensing_sees_nothing() -> None:
    w, noise = SMALL.world, SMALL.noise
    reach = w.sensing_range - noise.max_error  # the world tells me all within range of my
    ghost, far = circle(77, 20.0, 60.0, 2.0), circle(78, 50.0, 20.0, 2.0)  # true position
    m, _, events = _member(_tau())
    _send(m, msg.OBSTACLES, msg.ObstaclesMsg((ghost, far), 20).to_body())
    ids = {o.id for o in m.knowledge.obstacles}
    assert {77, 78} <= ids
    m.sense((), np.array([20.0, 60.0 - 2.0 - reach + 0.5]))  # covers the ghost, not far
    assert ("obstacle_forgotten", {"obstacles": [77]}) in events
    assert 77 not in {o.id for o in m.knowledge.obstacles} and 78 in {
        o.id for o in m.knowledge.obstacles}
    m.sense(None, np.array([20.0, 60.0]))  # (no field this tick: nothing to tell)
    assert 78 in {o.id for o in m.knowledge.obstacles}
    _send(m, msg.OBSTACLES, msg.ObstaclesMsg((ghost,), 20).to_body())  # told again: refused
    assert 77 not in {o.id for o in m.knowledge.obstacles}
    assert _refusals(events) == [(EventKind.RELAY_REFUSED, Refused.DISPROVED)]
    m, _, events = _member(_tau())  # just out of reach: kept (it may be there)
    _send(m, msg.OBSTACLES, msg.ObstaclesMsg((ghost,), 20).to_body())
    m.sense((), np.array([20.0, 60.0 - 2.0 - reach - 0.5]))
    assert 77 in {o.id for o in m.knowledge.obstacles}


def test_a_state_whose_seq_jumps_beyond_any_send_rate_is_refused() -> None:
    class Port:
        def link(self, rid: int) -> None: ...
        def unlink(self, rid: int) -> None: ...
        def probe(self, rid: int) -> set[str]:
            return {"a"}

    mb = Membership([0, 1, 2], 0, Port(), clock=lambda: 0.0)
    mb.start()

    def st(seq: int, at: float) -> NeighbourState:
        return NeighbourState(1, "a", seq, {}, (0, 2), at)

    mb.on_state(st(5, 0.0))
    mb.on_state(st(2**62, 0.1))  # would hide every real state after it
    mb.on_state(st(6, 0.2))
    assert mb.states[1].seq == 6 and mb.implausible == 1
    mb.on_state(st(6 + MAX_SEND_RATE, 0.3))  # a busy second: fine
    assert mb.states[1].seq == 6 + MAX_SEND_RATE


def test_a_tick_whose_count_does_not_match_its_time_is_dropped() -> None:
    core = RobotCore(SMALL, MemNet(list(range(5))).nodes[1], seed=SMALL.seed, planner_seed=0)
    forged = msg.Tick(2**40, 1.0, np.array([18.0, 20.0]), None)  # would hide every real tick
    core._guarded(core._on_tick, forged)
    assert core.team.k == -1 and core.net.drops.as_dict() == {"bad_body": 1}


def test_a_plan_grown_on_an_older_plan_or_improving_nothing_is_refused() -> None:
    m, _, events = _member(_tau())
    m.book.base = PlanId(0, 2, 0)  # (my τ grew on 0.2@0)
    _send(m, msg.PLAN, _plan_msg(_tau(), base=PlanId(0, 1, 4)))
    assert _refusals(events) == [(EventKind.PLAN_REFUSED, Refused.STALE_BASE)]
    _send(m, msg.PLAN, _plan_msg(_tau(), PlanId(0, 5, 3), base=PlanId(0, 2, 0)))  # a sibling
    assert m.book.id == PlanId(0, 5, 3)
    m, _, events = _member(_tau())
    _send(m, msg.PLAN, _plan_msg(_tau(), base=PlanId(0, 3, 4)))  # on one I missed
    assert m.book.id == THEIRS and _refusals(events) == []
    acc = np.array([0.0, 0.5, 0.25, 0.0])  # to the goal, at rest at t = 29 s
    goal = Plan.from_controls(0.0, START, np.zeros(4), [4.0, 21.0, 4.0], [acc, 0 * acc, -acc])
    m, _, events = _member(goal)
    _send(m, msg.PLAN, _plan_msg(goal))  # "improve" my plan by nothing
    assert m.book.id == MINE and _refusals(events) == [(EventKind.PLAN_REFUSED, Refused.COST)]


def test_an_obstacle_relay_that_moves_a_known_obstacle_is_refused() -> None:
    wall = SMALL.world.obstacles[0]
    m, _, events = _member(_tau())
    _send(m, msg.OBSTACLES, msg.ObstaclesMsg((circle(wall.id, 68.0, 45.0, 9.0),), 20).to_body())
    assert _refusals(events) == [(EventKind.RELAY_REFUSED, Refused.KNOWN)]
    assert m.knowledge.obstacles == SMALL.world.obstacles  # still where it is


def test_an_obstacle_relay_out_of_sight_of_the_shape_is_refused() -> None:
    """An O_new further from the shape's centre, at every time of my τ up to its tick, than a
    robot of the shape senses (a circle over the goal) is refused; one within reach is learnt,
    also where τ was earlier (a sighting told late)."""
    m, _, events = _member(_tau())
    reach = m.hearsay.reach
    goal = SMALL.shape.goal[1:3]
    assert np.hypot(*(goal - START[1:3])) > reach + 3.0 + 1.0  # (the test means something)
    over_goal = circle(81, *goal, 3.0)
    _send(m, msg.OBSTACLES, msg.ObstaclesMsg((over_goal,), 20).to_body())
    assert 81 not in {o.id for o in m.knowledge.obstacles}
    assert _refusals(events) == [(EventKind.RELAY_REFUSED, Refused.UNSIGHTED)]
    x0, y0 = START[1:3]
    near_end = circle(83, x0 + 8.0 + reach - 3.0, y0, 2.0)  # in reach once τ is 8 m along
    _send(m, msg.OBSTACLES, msg.ObstaclesMsg((near_end,), 20).to_body())
    assert 83 not in {o.id for o in m.knowledge.obstacles}  # (not yet: τ is at the start)
    m.take_tick(int(round(10.0 / SMALL.world.dt)), 10.0)
    near_start = circle(82, x0 - reach + 3.0, y0, 2.0)  # in reach of τ(0) only: τ moves on +x
    _send(m, msg.OBSTACLES, msg.ObstaclesMsg((near_start, near_end), m.k).to_body())
    assert {82, 83} <= {o.id for o in m.knowledge.obstacles}
    assert [w for _, w in _refusals(events)] == [Refused.UNSIGHTED] * 2
