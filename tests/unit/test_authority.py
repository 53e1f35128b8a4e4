"""Issue 25: one robot's keys are not a master key. The insider's attacks on the real receive
path, without Zenoh: a relay read as every transport reads it (core/wire/relay.py), handed to
a robot's decision core (core/team/member.py), and the world's intake (world/intake.py); each
attack refused or bounded, with its reason counted, and the honest case next to it kept."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from core.model.config import load
from core.model.mission import team_view
from core.model.trajectory import MAX_SEGMENTS, Plan, braking, emergency_stop
from core.team.clock import RobotConfig, VirtualTime, make_clock
from core.team.member import Member
from core.team.memnet import MemNet
from core.team.receipt import Refused
from core.team.stats import RobotStats
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.codec import DropReason, WireError
from core.wire.events import EventKind
from core.wire.messages import PlanId, PlanLimits
from core.wire.relay import parse_relay, relay_payload, signed_part
from ringfence.results import read_world_summary
from world.gate import LockstepGate
from world.intake import MAX_EVENT_BYTES, Intake
from world.journal import Journal, read_events
from world.sightings import Sightings

SMALL = team_view(load("configs/small.toml"))
PAPER = load("configs/paper.toml")
START = SMALL.shape.start
ACC = np.array([0.0, 0.5, 0.0, 0.0])
MINE = PlanId(0, 3, 2)
THEIRS = PlanId(0, 4, 3)
ROSTER = list(range(5))


def _tau() -> Plan:
    """8 m along x from the start, at rest from t = 8 s."""
    return Plan.from_controls(0.0, START, np.zeros(4), [4.0, 4.0], [ACC, -ACC])


def _fast() -> Plan:
    """τ until 4 s, then on along x at 2 m/s into the known circle at (45, 22)."""
    return Plan.from_controls(0.0, START, np.zeros(4), [4.0, 16.0, 4.0], [ACC, 0 * ACC, -ACC])


def _member(plan: Plan | None, reason: str = "improve") -> tuple[Member, list[tuple[str, dict]]]:
    events: list[tuple[str, dict]] = []
    net = MemNet(ROSTER)
    m = Member(SMALL, net.nodes[1], make_clock(SMALL, RobotConfig(), VirtualTime()),
               seed=SMALL.seed, planner_seed=0, stats=RobotStats(),
               event=lambda kind, **f: events.append((kind, f)))
    if plan is not None:
        m.book.adopt(MINE, plan, {}, reason, 0.0, None)
    m.take_tick(20, 1.0)
    return m, events


def _relay(m: Member, body: msg.Body | dict, origin: int = 3) -> None:
    """``body`` relayed by ``origin`` through robot 2, read as a transport reads it (raises
    the WireError a transport counts as a drop: such a relay is neither delivered nor
    forwarded), then delivered."""
    kind = body.KIND if isinstance(body, msg.Body) else msg.PLAN
    part = signed_part(origin, "i", 0, kind, body)
    m.on_relay(parse_relay(2, relay_payload(2, 0, origin, 1, part), m.ctx,
                           max_bytes=msg.PLAN_MAX_BYTES))


def _pm(plan: Plan, pid: PlanId = THEIRS, *, base: PlanId | None = MINE,
        t_switch: float = 4.0, reason: str = "improve") -> msg.PlanMsg:
    return msg.PlanMsg(pid, plan.digest(), base, t_switch, plan.cost(), reason, plan, 20)


def _refused(events: list[tuple[str, dict]]) -> list[str]:
    return [f["why"] for k, f in events if k == EventKind.PLAN_REFUSED]


# ------------------------------------------------------------------ the wire's plan bounds


def _endless(span: float, segments: int) -> Plan:
    """The issue's plan: brake, then rotate and breathe in place for ``span`` s."""
    stop = braking(0.0, START, np.zeros(4), SMALL.shape.a_max)
    seg = span / segments
    a = np.zeros((segments, 4))
    a[0::4, 0] = a[3::4, 0] = 1e-5  # (breathing out and in: back where it was, at rest)
    a[1::4, 0] = a[2::4, 0] = -1e-5
    tail = Plan.from_controls(stop.tf, START, np.zeros(4), [seg] * segments, a)
    return tail


def test_a_plan_longer_than_the_mission_or_with_more_segments_than_the_planner_emits_is_dropped(
) -> None:
    lim = PlanLimits.of_scenario(PAPER)
    assert 400.0 < lim.max_span < 1000.0  # the time limit and four crossings of the box
    assert lim.max_segments(135.0) < MAX_SEGMENTS  # (the paper's plans: <= 196 over 135 s)
    assert lim.max_segments(135.0) >= 5 * 196  # (with room: 3n + 2 a tree step)
    assert lim.bounds(_endless(72682.0, 4096)) is not None  # the issue's: 72,682 s
    assert lim.bounds(_endless(100.0, 4096)) is not None  # 4096 segments over 100 s
    assert lim.bounds(_endless(100.0, 64)) is None
    moving = Plan.from_controls(0.0, PAPER.shape.start, np.zeros(4), [2.0], [np.array(
        [0.0, 0.5, 0.0, 0.0])])
    assert lim.bounds(moving) == "does not end at rest"
    m, _ = _member(_tau())
    with pytest.raises(WireError) as err:
        _relay(m, _pm(_endless(72682.0, 4096), PlanId(0, 4, 3), reason="first", base=None))
    assert err.value.reason == DropReason.PLAN_BOUNDS and m.book.id == MINE


def test_a_plan_under_another_robots_id_is_dropped_before_it_is_forwarded() -> None:
    """The issue's relay: robot 1's signed relay carries a plan of "author 4"."""
    m, _ = _member(_tau())
    with pytest.raises(WireError) as err:
        _relay(m, _pm(_tau(), PlanId(0, 4, 4)), origin=1)
    assert err.value.reason == DropReason.NOT_AUTHOR and m.book.id == MINE


# ------------------------------------------------------------------ the author's right


def test_only_an_announced_winner_commits_an_improvement() -> None:
    later = Plan.from_controls(0.0, START, np.zeros(4), [4.0, 2.0, 4.0], [ACC, 0 * ACC, -ACC])
    m, events = _member(_tau())  # (the plan's tick, 20, is in round 1)
    m.token.on_winner(msg.Winner(0, 1, 2), 0)  # the holder (robot 0) announces robot 2
    _relay(m, _pm(later))
    assert m.book.id == MINE and _refused(events) == [Refused.NOT_WINNER]
    m.token.on_winner(msg.Winner(0, 1, 3), 0)  # ... and robot 3 (a later decision)
    _relay(m, _pm(later))
    assert m.book.id == PlanId(0, 4, 3)
    m, events = _member(_tau())  # a round whose winner I did not hear (lost): not held
    _relay(m, _pm(later))  # against the plan
    assert m.book.id == PlanId(0, 4, 3) and _refused(events) == []


def test_a_first_or_hold_plan_counts_only_before_the_first_plan_or_while_the_team_holds(
) -> None:
    rest = Plan.rest(0.0, START)
    m, events = _member(_tau())
    _relay(m, _pm(rest, base=None, t_switch=0.0, reason="hold"))
    assert m.book.id == MINE and _refused(events) == [Refused.NOT_START]
    m, events = _member(rest, reason="hold")  # the team holds: the first plan comes
    _relay(m, _pm(_tau(), base=MINE, t_switch=0.0, reason="first"))
    assert m.book.id == PlanId(0, 4, 3) and _refused(events) == []


def test_an_estop_counts_only_for_an_obstacle_that_blocks_my_plan_once_per_origin() -> None:
    m, events = _member(_tau())  # my τ is free: an e-stop of it is not the obstacle's
    stop = emergency_stop(_tau(), 1.1, SMALL.shape.a_max)
    _relay(m, _pm(stop, t_switch=1.1, reason="estop"))
    assert m.book.id == MINE and _refused(events) == [Refused.UNBLOCKED]
    m, events = _member(_fast())  # my τ runs into the known circle: its e-stop counts
    stop = emergency_stop(_fast(), 1.1, SMALL.shape.a_max)
    _relay(m, _pm(stop, t_switch=1.1, reason="estop"))
    assert m.book.id == PlanId(0, 4, 3) and _refused(events) == []
    m, events = _member(_fast())  # a second one of the same origin for the same obstacle
    assert m.authority.check(_pm(stop, t_switch=1.1, reason="estop"), _fast(), "improve", MINE,
                             (None, None), 1.0, m.knowledge.checker) is None
    m.authority.adopted()
    _relay(m, _pm(stop, PlanId(0, 5, 3), t_switch=1.1, reason="estop"))
    assert m.book.id == MINE and _refused(events) == [Refused.REPEATED]


def test_a_round_whose_plan_the_tree_cannot_extend_bids_nothing_and_raises_nothing() -> None:
    m, events = _member(_tau())

    def cannot(*_: object) -> None:
        raise __import__("core.model.trajectory", fromlist=["PlanError"]).PlanError("no")

    m.rounds.rnd = 0
    m.rounds.finish = cannot  # type: ignore[method-assign]
    m.token.round(1.0)
    assert m.stats.unextendable == 1
    assert any(k == EventKind.CANDIDATE_DROPPED for k, _ in events)


# ------------------------------------------------------------------ the world's truth


def _event(kind: str, sender: int, **fields: object) -> bytes:
    return wire.encode(msg.EVENT, msg.Event(kind, 1.0, fields).to_body(), sender=sender, seq=0)


def test_a_sighting_counts_only_for_an_obstacle_the_world_showed_that_robot() -> None:
    it = Intake(load("configs/estop.toml"), ROSTER, holder=0)  # (obstacle 2: unknown)
    for obstacle in (99, 0, 2):  # none such, a known one, one robot 1 was not shown
        it.receive(1, _event(EventKind.OBSTACLE_SENSED, 1, obstacle=obstacle), k=1, t=0.05,
                   now=0.0)
    assert it.sightings.sensed == set() and it.sightings.refused == 1
    it.sightings.shown(1, [0, 2])
    it.receive(1, _event(EventKind.OBSTACLE_SENSED, 1, obstacle=2), k=1, t=0.05, now=0.0)
    assert it.sightings.unaware(ROSTER) == {0: [2], 2: [2], 3: [2], 4: [2]}


def test_the_obstacle_gate_gives_up_on_a_robot_and_obstacle_after_one_deadline() -> None:
    gate = LockstepGate(ROSTER, 0.05, 1.0)
    it = Intake(SMALL, ROSTER, holder=0)
    s = Sightings([1])
    s.shown(3, [1])
    s.event(3, {"kind": EventKind.OBSTACLE_SENSED, "t": 0.0, "obstacle": 1})
    led, a = it.ledger, it.answers
    for k, now, waits in ((0, 0.0, True), (1, 5.0, False)):
        gate.begin(k, k * 0.05, now)
        for r in ROSTER:
            a.command(r, msg.Cmd(k, np.zeros(2), None), k)
        first = gate.next(ROSTER, a, led, now=now + 0.01, stopped=False, sightings=s)
        assert (first is not None) == waits
        assert gate.next(ROSTER, a, led, now=now + 2.0, stopped=False, sightings=s) is None


def test_only_a_plans_author_defines_it_the_others_confirm_by_digest() -> None:
    it = Intake(SMALL, ROSTER, holder=0)
    mine = Plan.rest(0.0, START)
    lie = Plan.rest(0.0, SMALL.shape.goal)
    pid = PlanId(0, 7, 3)  # robot 3's next commit, reported first by robot 1 as "rest at goal"
    rep = msg.PlanReport(pid, lie, 0.0, 0.0, 1, lie.digest()).to_body()
    it.receive(1, wire.encode(msg.PLAN_REPORT, rep, sender=1, seq=0), k=1, t=0.0, now=0.0)
    assert pid not in it.ledger.plans
    for r in (3, 0):
        rep = msg.PlanReport(pid, mine, 0.0, 0.0, 1, mine.digest()).to_body()
        it.receive(r, wire.encode(msg.PLAN_REPORT, rep, sender=r, seq=0), k=1, t=0.0, now=0.0)
    rec = it.ledger.plans[pid]
    assert rec.plan.digest() == mine.digest() and set(rec.adopted) == {0, 3}
    assert it.ledger.conflicts == 1
    dead = PlanId(0, 8, 4)  # robot 4 committed it and died before its report came:
    for r in (0, 1, 2):  # most of the ring reporting one digest defines it
        rep = msg.PlanReport(dead, mine, 0.0, 0.0, 1, mine.digest()).to_body()
        it.receive(r, wire.encode(msg.PLAN_REPORT, rep, sender=r, seq=0), k=1, t=0.0, now=0.0)
        assert (dead in it.ledger.plans) == (r == 2)


def test_failures_and_the_token_holder_come_from_the_worlds_own_signals() -> None:
    it = Intake(SMALL, ROSTER, holder=0)
    for victim in (2, 3):  # robot 1 says its neighbours rewired round two live robots
        it.receive(1, _event(EventKind.REWIRE, 1, robot=victim, cause="delete", seen_at=1.0,
                             done_at=1.0, latency=0.0, new=[0, 4]), k=1, t=0.05, now=0.0)
    assert it.ledger.failures == {}
    it.receive(1, _event(EventKind.TOKEN_PASSED, 1, epoch=9, to=4, round=3), k=1, t=0.05,
               now=0.0)
    assert it.token == (0, 0)  # robot 1 cannot name the holder a "--kill holder@T" kills
    it.receive(4, _event(EventKind.TOKEN_TAKEN, 4, epoch=9, round=3), k=1, t=0.05, now=0.0)
    assert it.token == (9, 4)
    it.fail(2, "kill", 0.1, 1.0)  # the world's own signal: the rewires kept are filed
    assert [e["robot_from"] for e in it.ledger.failures[2].rewires] == [1]


def test_the_worlds_memory_is_bounded_whatever_one_robot_sends() -> None:
    it = Intake(SMALL, ROSTER, holder=0)
    big = _event("x", 1, note="y" * 100, **{f"f{i}": ["z" * 100] * 16 for i in range(20)})
    assert len(big) > MAX_EVENT_BYTES
    with pytest.raises(WireError):
        it.receive(1, big, k=1, t=0.05, now=0.0)
    plan = Plan.rest(0.0, START)
    for seq in range(300):  # robot 1 reports 300 plans of its own
        rep = msg.PlanReport(PlanId(0, seq, 1), plan, 0.0, 0.0, 1, plan.digest()).to_body()
        it.receive(1, wire.encode(msg.PLAN_REPORT, rep, sender=1, seq=seq), k=1, t=0.0, now=0.0)
    for seq in range(300):  # and 300 under the others' ids
        rep = msg.PlanReport(PlanId(0, seq, 2), plan, 0.0, 0.0, 1, plan.digest()).to_body()
        it.receive(1, wire.encode(msg.PLAN_REPORT, rep, sender=1, seq=seq), k=1, t=0.0, now=0.0)
    assert len(it.ledger.plans) <= 64 and it.ledger.evicted == 300 - 64
    assert sum(len(w) for w in it.ledger._undefined.values()) <= 64


# ------------------------------------------------------------------ faults lose nothing


def test_a_world_that_dies_leaves_its_journal_and_the_summary_says_what_it_does_not_know(
        tmp_path: Path) -> None:
    j = Journal(tmp_path)
    j.event({"t": 1.0, "kind": EventKind.ROUND, "cost": float("inf")})
    j.rows([(0.05, 1, 0.1, 0.2, 0.3, 4.0, 1.0, 2.0)])
    plan = Plan.rest(0.0, START)
    led = Intake(SMALL, ROSTER, holder=0).ledger
    led.plan_report(2, msg.PlanReport(MINE, plan, 0.0, 0.0, 0, plan.digest()))
    j.flush([(0.05, 1, 0.1, 0.2, 0.3, 4.0, 1.0, 2.0)], led)  # (nothing new in the rows)
    # (the world is SIGKILLed here: no close, no summary)
    assert read_events(tmp_path) == [{"t": 1.0, "kind": EventKind.ROUND, "cost": None}]
    assert len((tmp_path / "metrics.csv").read_text().splitlines()) == 2
    assert len((tmp_path / "plans.jsonl").read_text().splitlines()) == 1
    s = read_world_summary(tmp_path, {"scenario": "small"})
    assert s["partial"] and s["partial_reason"].startswith("no_world_summary")
    assert s["collisions"] is None and s["min_clearance"] is None and len(s["events"]) == 1


def test_the_worlds_queue_is_bounded_per_robot() -> None:
    from world.inbox import WorldInbox

    box = WorldInbox(max_bytes=1000)
    for _ in range(30):  # robot 1 floods, 100 bytes a sample
        box.put(("data", "w/from/1", b"x" * 100))
    box.put(("data", "w/from/2", b"y" * 100))  # robot 2 still gets through
    box.put(("alive", "a/3", False))
    assert box.take_dropped() == {"w/from/1": 20}
    got = [box.get_nowait() for _ in range(12)]
    assert [g[1] for g in got[-2:]] == ["w/from/2", "a/3"]
    box.put(("data", "w/from/1", b"x" * 100))  # (taken: room again)
    assert box.take_dropped() == {}


def test_an_origins_relays_cost_a_receiver_a_bounded_share_of_a_cpu() -> None:
    """The reader reads an origin's relays while it has CPU left (core/wire/budget.py), then
    drops them unread (``cpu_budget``): refilled at its share a second."""
    from core.wire.budget import CpuBudget
    from core.wire.relay import RelayReader

    clock = {"t": 0.0, "cpu": 0.0}

    def cpu() -> float:  # (each look 4 ms on: a read, between two looks, costs 4 ms)
        clock["cpu"] += 0.004
        return clock["cpu"]

    budget = CpuBudget(lambda: clock["t"], cpu, share=0.05, burst=0.01)
    reader = RelayReader(ROSTER, 3, msg.Ctx(ROSTER, PlanLimits.of_scenario(PAPER)),
                         max_bytes=msg.PLAN_MAX_BYTES, budget=budget)

    def read(seq: int) -> None:
        plan = Plan.rest(0.0, PAPER.shape.start)
        part = signed_part(1, "i", seq, msg.PLAN, _pm(plan, PlanId(0, seq, 1), base=None,
                                                       reason="hold"))
        reader.read(2, relay_payload(2, 0, 1, 1, part))

    got = []
    for seq in range(5):
        try:
            read(seq)
            got.append("read")
        except WireError as err:
            got.append(err.reason)
    assert got == ["read", "read", "read", DropReason.CPU_BUDGET, DropReason.CPU_BUDGET]
    clock["t"] += 1.0  # a second later: 50 ms more
    read(9)


def test_bad_input_is_a_clear_error(tmp_path: Path) -> None:
    """A config path naming an endless device, a scenario the wire cannot carry."""
    from core.model.config import ConfigError

    with pytest.raises(ConfigError, match="larger than"):
        load("/dev/zero")
    ring = ", ".join(f"[{50 + np.cos(i / 50):.4f}, {50 + np.sin(i / 50):.4f}]"
                     for i in range(300))
    text = Path("configs/small.toml").read_text() + f"\n[[world.obstacles]]\npolygon = [{ring}]\n"
    (tmp_path / "big.toml").write_text(text)
    with pytest.raises(ConfigError, match="at most 256"):
        load(tmp_path / "big.toml")
