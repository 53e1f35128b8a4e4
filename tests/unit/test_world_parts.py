"""The world process's pure parts, without Zenoh: the truth step, the sense feed, the
roll, the answers, the two tick gates (with the plan gate) and the intake of messages."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from core.model.config import load
from core.model.geometry import circle
from core.model.mission import mission_draws
from core.model.trajectory import Plan
from core.team.controller import control, gains_of
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.codec import WireError
from core.wire.events import EventKind
from core.wire.messages import Cmd, Hello, PlanId
from ringfence.sim import Simulation
from runtime.faults import HOLDER, FaultSpec
from world.answers import Answers, Divergence
from world.gate import BEHIND_STREAK, LockstepGate, RealtimeGate, Wait, gate_of
from world.intake import MAX_EVENTS_PER_ROBOT, Intake
from world.ledger import Ledger
from world.roll import Roll
from world.sensing import SENSE_REFRESH, SenseFeed
from world.sightings import Sightings
from world.truth import WorldSim

ROOT = Path(__file__).resolve().parents[2]
SMALL = load(ROOT / "configs" / "small.toml")
ROSTER = list(range(5))
A, B, C = PlanId(0, 0, 2), PlanId(0, 1, 3), PlanId(0, 2, 1)


def rest() -> Plan:
    return Plan.rest(0.0, SMALL.shape.start)


def cmd(k: int, pid: PlanId | None = A, w: tuple[float, float] = (1.0, 0.0)) -> Cmd:
    return Cmd(k, np.array(w), pid)


def report(ledger: Ledger, rid: int, pid: PlanId, t_switch: float) -> None:
    plan = rest()
    ledger.plan_report(rid, msg.PlanReport(pid, plan, t_switch, 0.0, 0, plan.digest()))


def event(kind: str, t: float, **fields: object) -> dict:
    return msg.Event(kind, t, fields).to_body()


def message(kind: str, body: dict, sender: int) -> wire.Message:
    return wire.decode(wire.encode(kind, body, sender=sender, seq=0),
                       max_bytes=msg.PLAN_MAX_BYTES)


# ---------------------------------------------------------------------------------- truth


def test_truth_starts_from_the_mission_draws_and_steps_as_the_sim() -> None:
    """Driven with the sim's control law, the truth step gives the sim's positions and the
    referee's rows, tick for tick (same noise draws in the same order, same motion)."""
    seed = 3
    sim = Simulation(SMALL, seed=seed, plan=rest())
    truth = WorldSim.of(SMALL, seed)
    assert np.array_equal(truth.p, mission_draws(SMALL, seed).positions)
    shape, gains = SMALL.shape.shape, gains_of(SMALL)
    ring = list(ROSTER)
    for _ in range(40):
        sim.step()
        out = truth.observe(ring, sim.plan)
        _, qd, _ = sim.plan.state(np.array(out.t))
        _, phi = shape.to_body(out.est, out.q)
        w = control(shape, out.est, np.roll(phi, 1), np.roll(phi, -1), out.q, qd, gains,
                    n=len(ring)).w
        # (the sim's rows end with the tick's boundary watch: world.watch)
        assert out.measure.rows() == [r[:-3] for r in sim.rows[-len(ring):]]
        truth.advance(ring, w)
        assert np.array_equal(truth.p, sim.p) and truth.t == sim.t
    assert truth.k == 40


def test_robots_out_of_the_ring_stay_put_and_commands_are_clamped() -> None:
    truth = WorldSim.of(SMALL, 1)
    p0 = truth.p.copy()
    v = SMALL.team.v_max
    truth.advance([0, 2], np.array([[10 * v, 0.0], [0.0, np.nan]]))
    dt = SMALL.world.dt
    assert truth.p[0] == pytest.approx(p0[0] + [v * dt, 0.0])
    assert np.array_equal(truth.p[2], p0[2])  # NaN: no motion
    assert np.array_equal(truth.p[[1, 3, 4]], p0[[1, 3, 4]])
    assert (truth.t, truth.k) == (dt, 1)


def test_sensing_is_of_true_positions_and_noise_only_of_the_estimate() -> None:
    truth = WorldSim.of(SMALL, 2)
    ob = SMALL.world.obstacles[0]
    c = ob.center if ob.kind == "circle" else ob.vertices.mean(axis=0)
    truth.p[1] = c  # robot 1 sits on an obstacle
    s = truth.sense([1, 4])
    assert ob in s.seen[0]
    assert np.all(np.hypot(*(s.est - truth.p[[1, 4]]).T) <= SMALL.noise.max_error)


def test_due_faults_pop_in_time_order_and_name_the_holder() -> None:
    truth = WorldSim.of(SMALL, 0, [FaultSpec(0.1, 3), FaultSpec(0.0, HOLDER, "freeze")])
    assert truth.due_faults(holder=4) == [FaultSpec(0.0, 4, "freeze")]
    assert truth.due_faults(holder=4) == []
    truth.advance([], np.zeros((0, 2)))
    truth.advance([], np.zeros((0, 2)))
    assert truth.due_faults(holder=1) == [FaultSpec(0.1, 3)]
    assert truth.faults == []


# ---------------------------------------------------------------------------------- sensing


def test_sense_feed_sends_changes_and_refreshes_only() -> None:
    feed = SenseFeed()
    o1, o2 = circle(1, 0.0, 0.0, 1.0), circle(2, 5.0, 0.0, 1.0)
    rid = 3
    assert feed.field(1, rid, []) == []  # the first tick always says what is in range
    assert feed.field(2, rid, []) is None
    assert feed.field(3, rid, [o1]) == [o1]
    assert feed.field(4, rid, [o1]) is None
    assert feed.field(5, rid, [o1, o2]) == [o1, o2]
    refresh = SENSE_REFRESH - rid
    assert feed.field(refresh, rid, [o1, o2]) == [o1, o2]  # its own refresh phase
    assert feed.field(refresh + 1, rid, [o1, o2]) is None
    assert feed.field(refresh + 1, 0, [o1, o2]) == [o1, o2]  # per robot


# ------------------------------------------------------------------------------------- roll


def test_roll_ready_silent_and_lost() -> None:
    m = Roll(ROSTER)
    assert not m.ready() and m.silent() == ROSTER
    for r in ROSTER[:-1]:
        m.hello(r, Hello(f"i{r}", 100 + r, True, r != 0))
    assert not m.ready() and m.silent() == [4]
    m.hello(4, Hello("i4", 104, True, True))
    assert m.ready() and m.unstarted() == [0]
    assert not m.token(2, "a", False, ending=False)
    assert not m.token(2, "b", False, ending=False)
    assert not m.token(2, "a", True, ending=False)  # one token left
    assert m.token(2, "b", True, ending=False)  # the last one: lost
    assert not m.token(3, "x", True, ending=True)  # leaving at the end is no failure
    assert m.leave(2) and not m.leave(2)
    assert m.ring() == [0, 1, 3, 4]
    assert not m.token(2, "b", True, ending=False)  # already out
    fresh = Roll(ROSTER)
    fresh.token(1, "a", False, ending=False)
    assert not fresh.token(1, "a", True, ending=False)  # never said hello
    assert not m.all_left()
    for r in m.ring():
        m.bye(r)
    assert m.all_left()


# ---------------------------------------------------------------------------------- answers


def test_answers_keep_the_latest_tick_and_the_newest_plan() -> None:
    a = Answers(ROSTER)
    a.command(1, cmd(3), k_now=2)  # a future tick: ignored
    assert a.of[1].k == -1 and a.waiting([0, 1], 0) == [0, 1]
    a.command(1, cmd(2, B, (0.5, 0.5)), k_now=2)
    a.command(1, cmd(1, A), k_now=2)  # an older tick: ignored
    assert (a.of[1].k, a.of[1].followed, a.of[1].held) == (2, B, B)
    a.holds(1, A)  # an older report does not lower what it holds
    assert a.of[1].held == B
    assert a.waiting([0, 1], 2) == [0] and a.behind([0, 1], B) == [0]
    assert a.newest_named([0, 1], A) == B
    a.unreported.add(B)
    assert a.newest_named([0, 1], A) == A
    assert a.newest_named([0], None) is None
    assert a.commands([1, 0]).tolist() == [[0.5, 0.5], [0.0, 0.0]]
    a.stop(1)
    assert a.commands([1]).tolist() == [[0.0, 0.0]]
    assert a.followed([0, 1], 2) == [B]


def test_divergence_counts_only_disagreement_and_after_the_switch() -> None:
    led = Ledger()
    report(led, 2, A, 0.0)
    report(led, 3, B, 1.0)
    d = Divergence()
    d.tick(0.5, [A, A], led.plans)
    d.tick(0.5, [A, B], led.plans)  # before B's switch: not effective
    d.tick(1.0, [A, B], led.plans)
    d.tick(1.1, [A, B], led.plans)
    d.tick(1.2, [B, B], led.plans)
    d.tick(1.3, [A, B], led.plans)
    assert (d.ticks, d.effective_ticks, d.longest_ticks) == (4, 3, 2)
    assert d.summary(0.5) == {"time_s": 2.0, "effective_s": 1.5, "longest_s": 1.0}


# ------------------------------------------------------------------------------ tick gates


def lockstep(k: int = 4, t: float = 0.2) -> tuple[LockstepGate, Answers, Ledger]:
    gate = gate_of("lockstep", ROSTER, 0.05, 1.0)
    assert isinstance(gate, LockstepGate)
    gate.start(100.0)
    gate.begin(k, t, now=100.0)
    return gate, Answers(ROSTER), Ledger()


def answer_all(a: Answers, k: int, pid: PlanId | None = A, ring: list[int] = ROSTER) -> None:
    for r in ring:
        a.command(r, cmd(k, pid), k_now=k)


def test_lockstep_waits_for_every_answer_until_the_deadline() -> None:
    gate, a, led = lockstep()
    answer_all(a, 4, None, ROSTER[:3])
    w = gate.next(ROSTER, a, led, now=100.0, stopped=False)
    assert w == Wait(0.05, listen=True)
    assert gate.next(ROSTER, a, led, now=100.98, stopped=False) == Wait(pytest.approx(0.02))
    assert gate.take_events() == []
    answer_all(a, 4, None, [3])
    assert gate.next(ROSTER, a, led, now=101.0, stopped=False) is None  # the deadline
    assert gate.take_events() == [(EventKind.TICK_DEADLINE, {"robots": [4]})]
    assert gate.late[4] == 1 and gate.late_prev == 1 and gate.late_by_tick == [(4, 1)]
    gate.begin(5, 0.25, now=102.0)
    answer_all(a, 5, None)
    assert gate.next(ROSTER, a, led, now=102.0, stopped=False) is None
    assert gate.late_prev == 0 and gate.late_by_tick == [(4, 1)]


def test_lockstep_stop_ends_the_wait_for_answers() -> None:
    gate, a, led = lockstep()
    assert gate.next(ROSTER, a, led, now=100.0, stopped=True) is None
    assert gate.take_events() == [(EventKind.TICK_DEADLINE, {"robots": ROSTER})]


def test_plan_gate_waits_for_an_unreported_plan_then_forgets_it() -> None:
    gate, a, led = lockstep()
    report(led, 2, A, 0.0)
    answer_all(a, 4, B)  # every robot follows B, nobody reported it yet
    assert gate.next(ROSTER, a, led, now=100.5, stopped=True) == Wait(0.05)  # (no stop here)
    assert gate.next(ROSTER, a, led, now=101.0, stopped=False) is None
    assert gate.take_events() == [(EventKind.PLAN_UNREPORTED, {"plan": B.to_wire()})]
    assert B in a.unreported and a.newest_named(ROSTER, led.newest) == A


def test_plan_gate_holds_the_next_tick_until_every_robot_holds_the_plan() -> None:
    """Whatever the plan's switch time (the next tick's, later, or past)."""
    dt, t = 0.05, 0.2
    for t_switch, gated in ((t + 2 * dt, True), (t + 1.0, True), (t + dt, True),
                            (t - 1.0, True)):
        gate, a, led = lockstep(t=t)
        answer_all(a, 4, A)
        report(led, 3, B, t_switch)
        a.holds(3, B)
        got = gate.next(ROSTER, a, led, now=100.1, stopped=False)
        assert (got is not None) == gated, t_switch
        if not gated:
            continue
        for r in (0, 1, 2):
            a.holds(r, B)
        assert gate.next(ROSTER, a, led, now=100.2, stopped=False) == Wait(0.05)
        assert gate.next(ROSTER, a, led, now=101.5, stopped=False) is None
        assert gate.take_events() == [(EventKind.PLAN_BARRIER_TIMEOUT,
                                       {"plan": B.to_wire(), "robots": [4]})]
    gate, a, led = lockstep(t=t)
    answer_all(a, 4, A)
    report(led, 3, B, t)
    for r in ROSTER:
        a.holds(r, B)
    assert gate.next(ROSTER, a, led, now=100.1, stopped=False) is None
    assert gate.take_events() == []


def test_sightings_know_who_knows_each_sensed_obstacle() -> None:
    s = Sightings()
    assert s.unaware(ROSTER) == {}
    s.event(3, {"kind": EventKind.OBSTACLE_SENSED, "t": 9.0, "obstacle": 2, "relayed": True})
    assert s.unaware(ROSTER) == {0: [2], 1: [2], 2: [2], 4: [2]}
    s.event(0, {"kind": EventKind.OBSTACLE_LEARNT, "t": 9.0, "obstacles": [2, 5], "via": 3})
    s.event(1, {"kind": EventKind.OBSTACLE_LEARNT, "t": 9.0, "obstacles": "2"})  # (malformed)
    s.event(2, {"kind": EventKind.ROUND, "t": 9.0, "obstacles": [2]})  # (another kind)
    s.event(4, {"kind": EventKind.OBSTACLE_SENSED, "t": 9.0, "obstacle": 2})  # (itself)
    assert s.unaware(ROSTER) == {1: [2], 2: [2]}
    assert s.sensed == {2}  # (learning 5 from a relay says nothing of who sensed it)
    assert s.unaware([0, 3, 4]) == {}


def test_obstacle_gate_holds_the_next_tick_until_every_live_robot_knows_it() -> None:
    gate, a, led = lockstep()
    answer_all(a, 4, None)
    s = Sightings()
    assert gate.next(ROSTER, a, led, now=100.1, stopped=False, sightings=s) is None
    gate.begin(5, 0.25, now=100.2)
    answer_all(a, 5, None)
    s.event(3, {"kind": EventKind.OBSTACLE_SENSED, "t": 0.25, "obstacle": 7})
    assert gate.next(ROSTER, a, led, now=100.2, stopped=False, sightings=s) == Wait(0.05)
    for r in (0, 1, 2):
        s.event(r, {"kind": EventKind.OBSTACLE_LEARNT, "t": 0.25, "obstacles": [7]})
    assert gate.next(ROSTER, a, led, now=100.3, stopped=False, sightings=s) == Wait(0.05)
    assert gate.next([0, 1, 2, 3], a, led, now=100.3, stopped=False, sightings=s) is None
    gate.begin(6, 0.3, now=100.4)  # robot 4 is back in the ring and still does not know
    answer_all(a, 6, None)
    assert gate.next(ROSTER, a, led, now=101.5, stopped=False, sightings=s) is None
    assert gate.take_events() == [(EventKind.OBSTACLE_GATE_TIMEOUT,
                                   {"robots": [4], "obstacles": [7]})]
    realtime = gate_of("realtime", ROSTER, 0.05, 1.0)
    realtime.start(100.0)
    realtime.begin(0, 0.0, now=100.0)
    answer_all(a, 0, None)
    waits = [realtime.next(ROSTER, a, led, now=100.06, stopped=False, sightings=s)
             for _ in range(2)]  # (realtime: one drain of the arrivals, then on: no gate)
    assert waits[-1] is None and realtime.take_events() == []


def test_intake_feeds_the_sightings_from_the_robots_events() -> None:
    it = Intake(load(ROOT / "configs" / "estop.toml"), ROSTER, holder=0)  # (2: unknown)
    it.sightings.shown(3, [2])  # (the world showed robot 3 obstacle 2)
    it.handle(3, message(msg.EVENT, event(EventKind.OBSTACLE_SENSED, 1.0, obstacle=2), 3),
              k=20, t=1.0, now=0.0)
    it.handle(1, message(msg.EVENT, event(EventKind.OBSTACLE_LEARNT, 1.0, obstacles=[2]), 1),
              k=20, t=1.0, now=0.0)
    assert it.sightings.unaware(it.ring()) == {0: [2], 2: [2], 4: [2]}


def test_realtime_sleeps_through_the_tick_then_takes_the_answers_once() -> None:
    gate = gate_of("realtime", ROSTER, 0.05, 1.0)
    assert isinstance(gate, RealtimeGate)
    a, led = Answers(ROSTER), Ledger()
    gate.start(10.0)
    gate.begin(0, 0.0, now=10.01)
    assert gate.next(ROSTER, a, led, now=10.01, stopped=False) == Wait(
        pytest.approx(0.04), listen=False)
    assert gate.next(ROSTER, a, led, now=10.05, stopped=False) == Wait(0.0, listen=True)
    answer_all(a, 0, A, ROSTER[1:])
    assert gate.next(ROSTER, a, led, now=10.05, stopped=False) is None
    assert gate.late_prev == 1 and gate.late[0] == 1 and gate.overruns == 0
    for k in range(1, BEHIND_STREAK + 2):
        late_start = 10.0 + (k + 1) * 0.05 + 0.001  # after the tick's end: an overrun
        gate.begin(k, k * 0.05, now=late_start)
        answer_all(a, k, A, ROSTER[1:] if k < BEHIND_STREAK else ROSTER)
        while (w := gate.next(ROSTER, a, led, now=late_start, stopped=False)):
            assert w.seconds == 0.0
    assert gate.overruns == BEHIND_STREAK + 1
    streak = {"robot": 0, "ticks": BEHIND_STREAK}
    assert gate.take_events() == [(EventKind.ROBOT_BEHIND, streak),
                                  (EventKind.ROBOT_CAUGHT_UP, streak)]
    assert gate.late[0] == BEHIND_STREAK and gate.streak[0] == 0


def test_settle_before_tick_zero_is_the_realtime_gates_only() -> None:
    led = Ledger()
    report(led, 2, A, 0.0)
    rec = led.newest_record
    rec.adopted[2] = (1.0, 0)
    rec.everywhere_at = 1.3
    assert gate_of("lockstep", ROSTER, 0.05, 1.0).settle(rec, 1.0) == 0.0
    rt = gate_of("realtime", ROSTER, 0.05, 1.0)
    assert rt.settle(rec, 1.0) == pytest.approx(0.3)
    assert rt.settle(rec, 0.2) == pytest.approx(0.2)
    rec.everywhere_at = 1.01
    assert rt.settle(rec, 1.0) == pytest.approx(0.1)
    with pytest.raises(ValueError):
        gate_of("sundial", ROSTER, 0.05, 1.0)


# ----------------------------------------------------------------------------------- intake


def test_intake_reports_events_hellos_and_failures() -> None:
    it = Intake(SMALL, ROSTER, holder=2)
    now = dict(k=3, t=0.15, now=50.0)
    for r in ROSTER:
        it.handle(r, message(msg.HELLO, msg.Hello(f"i{r}", 10 + r, True,
                                                   False).to_body(), r), **now)
    assert it.roll.ready()
    plan = rest()
    notes = []
    for r in ROSTER:
        body = msg.PlanReport(A, plan, 0.0, 50.0 + r, r, plan.digest()).to_body()
        notes += it.handle(r, message(msg.PLAN_REPORT, body, r), **now)
    assert [n.ev["kind"] for n in notes] == [EventKind.PLAN_EVERYWHERE]
    assert notes[0].own and notes[0].ev["hops"] == 4 and notes[0].ev["latency"] == 2.0
    assert all(it.answers.of[r].held == A for r in ROSTER)
    it.handle(1, message(msg.CMD, msg.Cmd(3, np.array([1.0, 2.0]), A).to_body(), 1), **now)
    assert it.answers.of[1].k == 3
    [n] = it.handle(4, message(msg.EVENT, event(EventKind.TOKEN_TAKEN, -1.0, epoch=2), 4),
                    **now)
    assert not n.own and n.ev["t"] == 0.15 and n.ev["robot_from"] == 4
    assert it.token == (2, 4)
    it.handle(0, message(msg.EVENT, event(EventKind.TOKEN_PASSED, 0.1, epoch=1, to=3), 0),
              **now)
    assert it.token == (2, 4)  # an older epoch
    [n] = it.fail(1, "kill", 0.15, 49.0)
    assert n.ev == {"t": 0.15, "kind": EventKind.ROBOT_KILLED, "robot": 1}
    assert it.fail(1, "kill", 0.2, 49.5) == [] and it.ring() == [0, 2, 3, 4]
    assert it.ledger.failures[1].at == 49.0
    it.handle(1, message(msg.CMD, msg.Cmd(3, np.array([5.0, 5.0]), A).to_body(), 1), **now)
    assert it.answers.commands([1]).tolist() == [[0.0, 0.0]]  # a dead robot's command
    it.alive(3, "z", False, 0.2)
    assert [n.ev["kind"] for n in it.alive(3, "z", True, 0.2)] == [EventKind.ROBOT_LOST]
    it.handle(0, message(msg.BYE, {}, 0), **now)
    assert it.roll[0].bye
    with pytest.raises(WireError):
        it.handle(0, message("nonsense", {}, 0), **now)


def test_intake_marks_events_after_the_end_and_caps_them() -> None:
    it = Intake(SMALL, ROSTER, holder=0)
    it.ending = True
    body = event(EventKind.REWIRE, 1.0, robot=2, cause="delete", seen_at=1.0, done_at=1.0,
                 latency=0.0, new=[1, 3])
    [n] = it.handle(0, message(msg.EVENT, body, 0), k=0, t=0.0, now=0.0)
    assert n.ev["after_end"] and it.ledger.failures == {}  # leaving at the end: no rewire
    for _ in range(MAX_EVENTS_PER_ROBOT - 1):
        it.handle(0, message(msg.EVENT, event("x", 0.0), 0), k=0, t=0.0, now=0.0)
    with pytest.raises(WireError):
        it.handle(0, message(msg.EVENT, event("x", 0.0), 0), k=0, t=0.0, now=0.0)


def test_the_pure_parts_import_no_zenoh() -> None:
    """The world's parts run without a network: only :mod:`world.server` opens Zenoh."""
    import subprocess
    import sys

    parts = "world.tick, world.truth, world.gate, world.intake, world.summary, world.sensing"
    code = (f"import sys, {parts}; bad = [m for m in sys.modules if m.split('.')[0] in "
            "('zenoh', 'agent', 'ringfence')]; print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr


def test_intake_receives_only_a_robots_own_well_formed_samples() -> None:
    it = Intake(SMALL, ROSTER, holder=0)
    good = wire.encode(msg.CMD, msg.Cmd(0, np.array([1.0, 0.0]), None).to_body(), sender=2, seq=0)
    assert it.receive(None, good, k=0, t=0.0, now=0.0) == []
    assert it.receive(7, good, k=0, t=0.0, now=0.0) == []
    assert it.drops["unknown_robot"] == 2 and it.answers.of[2].k == -1
    with pytest.raises(WireError) as err:
        it.receive(3, good, k=0, t=0.0, now=0.0)  # robot 2's message on robot 3's key
    it.dropped(3, err.value.reason.value)
    with pytest.raises(WireError):
        it.receive(2, b"\xc1garbage", k=0, t=0.0, now=0.0)
    it.receive(2, good, k=0, t=0.0, now=0.0)
    assert it.answers.of[2].k == 0
    assert it.drops.as_dict() == {"unknown_robot": 2, "wrong_sender": 1}
    assert {r: dict(c) for r, c in it.robot_drops.items() if c} == {3: {"wrong_sender": 1}}
