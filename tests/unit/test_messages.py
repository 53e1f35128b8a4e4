"""The messages of a distributed run and the pure pieces around them (no processes here)."""

from __future__ import annotations

import math
from pathlib import Path

import msgpack
import numpy as np
import pytest

from agent.robot import neighbour_angles
from core.model.config import load
from core.model.geometry import circle, polygon
from core.model.mission import at_goal, mission_draws, team_view, token_holder, with_robots
from core.model.perimeter import phi_error
from core.model.trajectory import Plan
from core.planner.knowledge import Knowledge
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.codec import DropReason, WireError
from core.wire.events import EventKind
from core.wire.messages import Ctx, PlanId, PlanLimits
from ringfence.sim import Simulation
from runtime.faults import FaultSpec, scenario_faults
from world.ledger import Ledger
from world.sensing import Sensor

ROOT = Path(__file__).resolve().parents[2]
SMALL = load(ROOT / "configs" / "small.toml")
PAPER = load(ROOT / "configs" / "paper.toml")
ROSTER = list(range(5))
LIMITS = PlanLimits.of(SMALL.shape)


def a_plan() -> Plan:
    sc = SMALL.shape
    acc = np.zeros((3, 4))
    acc[0, 1], acc[2, 1] = 0.5, -0.5
    return Plan.from_controls(0.0, sc.start, np.zeros(4), [2.0, 3.0, 2.0], acc)


CTX = Ctx(ROSTER, LIMITS)


def through_wire(body: msg.Body, table: dict[str, type[msg.Body]] = msg.RELAYS,
                 ctx: Ctx = CTX) -> msg.Body:
    """Encode and read back like a real message: the typed reader, both passes."""
    m = msg.decode(msg.encode(body, sender=1, seq=0), table, ctx, max_bytes=msg.PLAN_MAX_BYTES)
    assert (m.kind, m.sender, m.seq) == (body.KIND, 1, 0)
    return m.body


def read_plain(tp: type[msg.Body], body: dict, table: dict | None = None) -> msg.Body:
    """A plain (possibly bad) body put in an envelope of ``tp``'s kind and read as ``tp``."""
    payload = wire.encode(tp.KIND, body, sender=1, seq=0)
    if table is None:
        return msg.read(tp, wire.decode(payload, max_bytes=msg.PLAN_MAX_BYTES).body, CTX)
    return msg.decode(payload, table, CTX, max_bytes=msg.PLAN_MAX_BYTES).body


def test_plan_relay_roundtrip_and_identity() -> None:
    plan = a_plan()
    pid, base = PlanId(0, 3, 2), PlanId(0, 2, 2)
    got = through_wire(msg.PlanMsg(pid, plan.digest(), base, 1.5, plan.cost(), "improve", plan))
    assert (got.id, got.base, got.t_switch, got.reason) == (pid, base, 1.5, "improve")
    assert got.plan.digest() == plan.digest() == got.digest
    assert PlanId(1, 0, 0) > PlanId(0, 9, 4) > PlanId(0, 9, 3)  # epoch, then seq, then author


def _bad_plan_bodies() -> list[tuple[str, dict]]:
    plan = a_plan()
    good = msg.PlanMsg(PlanId(0, 1, 2), plan.digest(), None, 0.0, plan.cost(), "first",
                       plan).to_body()
    fast = Plan.from_controls(0.0, SMALL.shape.start, [0.0, 50.0, 0.0, 0.0], [1.0],
                              np.zeros((1, 4)))
    out = [
        ("digest", {**good, "digest": "0" * 16}),
        ("cost", {**good, "cost": good["cost"] + 1.0}),
        ("reason", {**good, "reason": "because"}),
        ("author", {**good, "id": [0, 1, 7]}),
        ("id", {**good, "id": [0, -1, 2]}),
        ("extra", {**good, "x": 1}),
        ("missing", {k: v for k, v in good.items() if k != "t_switch"}),
        ("v_max", msg.PlanMsg(PlanId(0, 1, 2), fast.digest(), None, 0.0, fast.cost(), "first",
                              fast).to_body()),
        ("truncated", {**good, "plan": {**good["plan"], "q": good["plan"]["q"][:-8]}}),
        ("dimension", {**good, "plan": {**good["plan"], "n": 3}}),
    ]
    return out


@pytest.mark.parametrize(("name", "body"), _bad_plan_bodies(), ids=lambda x: x
                         if isinstance(x, str) else "")
def test_bad_plans_are_refused(name: str, body: dict) -> None:
    for table in (None, msg.RELAYS):  # from a plain body and straight from the bytes
        with pytest.raises(WireError) as err:
            read_plain(msg.PlanMsg, body, table)
        assert err.value.reason in (DropReason.BAD_BODY, DropReason.BAD_FIELD), name


def test_world_and_robot_messages_roundtrip() -> None:
    obs = (circle(3, 1.0, 2.0, 3.0), polygon(4, [[0, 0], [1, 0], [0, 1]]))
    tick = through_wire(msg.Tick(7, 0.35, np.array([1.0, 2.0]), obs, 0), msg.TO_ROBOT)
    assert (tick.k, tick.t, tick.p.tolist()) == (7, 0.35, [1.0, 2.0])
    assert [o.to_wire() for o in tick.obs] == [o.to_wire() for o in obs]
    assert through_wire(msg.Tick(8, 0.4, np.zeros(2), None, 0), msg.TO_ROBOT).obs is None
    cmd = through_wire(msg.Cmd(7, np.array([0.5, -1.0]), PlanId(0, 0, 2)), msg.TO_WORLD)
    assert cmd.w.tolist() == [0.5, -1.0] and cmd.plan == PlanId(0, 0, 2)
    st = msg.read(msg.State, wire.decode(wire.encode("state", msg.State(-1, None, None).to_body(),
                                                     sender=1, seq=0)).body, CTX)
    assert (st.k, st.phi, st.plan) == (-1, None, None)
    h = through_wire(msg.Hello("abc", 42, True, False), msg.TO_WORLD)
    assert (h.inc, h.pid, h.linked, h.started) == ("abc", 42, True, False)
    start = through_wire(msg.Start(2, tuple(ROSTER)), msg.TO_ROBOT)
    assert start.holder == 2
    rep = through_wire(msg.PlanReport(PlanId(0, 0, 2), a_plan(), 0.0, 12.5, 2,
                                      a_plan().digest()), msg.TO_WORLD)
    assert (rep.id, rep.hops, rep.at) == (PlanId(0, 0, 2), 2, 12.5)
    ev = through_wire(msg.Event(EventKind.REWIRE, 1.0,
                                {"robot": 2, "new": [1, None], "latency": 0.01}), msg.TO_WORLD)
    assert ev.flat() == {"kind": EventKind.REWIRE, "t": 1.0, "robot": 2, "new": [1, None],
                         "latency": 0.01}
    assert through_wire(msg.Stop("goal"), msg.TO_ROBOT).reason == "goal"
    assert isinstance(through_wire(msg.Exit(), msg.TO_ROBOT), msg.Exit)
    assert isinstance(through_wire(msg.Bye(), msg.TO_WORLD), msg.Bye)


def test_a_report_of_a_known_plan_keeps_the_known_one() -> None:
    plan = a_plan()
    body = msg.PlanReport(PlanId(0, 0, 2), plan, 0.0, 12.5, 2, plan.digest())
    known = Ctx(ROSTER, LIMITS, known=lambda pid: plan if pid == PlanId(0, 0, 2) else None)
    assert through_wire(body, msg.TO_WORLD, known).plan is plan
    assert through_wire(body, msg.TO_WORLD).plan is not plan


def test_issue4_relays_roundtrip() -> None:
    bid = through_wire(msg.BidBundle(0, ((1, msg.Bid(1, 4, PlanId(1, 3, 0), 2.5, 40.0, None)),)))
    got = bid.bids[0][1]
    assert (got.epoch, got.round, got.base, got.bid, got.cost) == (1, 4, PlanId(1, 3, 0), 2.5,
                                                                   40.0)
    assert msg.read(msg.Bid, msg.Bid(1, 4, PlanId(1, 3, 0), None, None, None).to_body(),
                    CTX).bid is None
    # after an e-stop cost(τ) is infinite: a plan to the goal is offered by its cost alone
    assert msg.read(msg.Bid, msg.Bid(1, 4, PlanId(1, 3, 0), None, 60.0, None).to_body(),
                    CTX).cost == 60.0
    with pytest.raises(ValueError):
        msg.Bid(1, 4, PlanId(1, 3, 0), 2.5, None, None)  # a bid needs its plan's cost
    win = through_wire(msg.Winner(1, 4, 3))
    assert (win.epoch, win.round, win.winner) == (1, 4, 3)
    obs = through_wire(msg.ObstaclesMsg(tuple(PAPER.world.obstacles))).obs
    assert [o.to_wire() for o in obs] == [o.to_wire() for o in PAPER.world.obstacles]
    assert through_wire(msg.Failure(3, "delete")).robot == 3


@pytest.mark.parametrize("tp, body, reason", [
    (msg.Tick, {"k": 1, "t": 0.0, "p": [1.0], "obs": None}, "bad_array"),
    (msg.Tick, {"k": -1, "t": 0.0, "p": [1.0, 2.0], "obs": None}, "bad_field"),
    (msg.Tick, {"k": 1, "t": 0.0, "p": [1.0, 2.0], "obs": [{"id": 1}]}, "bad_body"),
    (msg.Tick, {"k": 1, "t": 0.0, "p": [1.0, 2.0],
                "obs": [{"id": 1, "circle": [0.0, 0.0, -1.0]}]}, "bad_body"),
    (msg.Tick, {"k": 1, "t": 0.0, "p": [1.0, 2.0],
                "obs": [{"id": 1, "polygon": [[0, 0], [1, 1], [2, 2]]}]}, "bad_body"),
    (msg.Tick, {"k": 1, "t": 0.0, "p": [1.0, 2.0], "obs": None, "late": -1}, "bad_field"),
    (msg.Cmd, {"k": 1, "w": [True, 0.0], "plan": None}, "bad_array"),
    (msg.Cmd, {"k": 0, "w": [1.0], "plan": None}, "bad_array"),
    (msg.State, {"k": 1, "phi": "x", "plan": None}, "bad_field"),
    (msg.State, {"k": 1, "phi": 1e9, "plan": None}, "bad_body"),
    (msg.State, {"k": 1, "phi": None, "plan": [0, 0, 9]}, "bad_body"),
    (msg.Hello, {"inc": "a", "pid": 0, "linked": True, "started": True}, "bad_field"),
    (msg.Start, {"holder": 2, "roster": [0, 1, 2]}, "bad_body"),
    (msg.Bid, {"epoch": 0, "round": 0, "base": [0, 0, 0], "bid": -1.0, "cost": 3.0,
               "holder": None}, "bad_body"),
    (msg.Bid, {"epoch": 0, "round": 0, "base": [0, 0, 0], "bid": 1.0, "cost": None,
               "holder": None}, "bad_body"),
    (msg.Bid, {"epoch": 0, "round": 0, "base": [0, 0, 0], "bid": None, "cost": 3.0},
     "bad_body"),
    (msg.Winner, {"epoch": 0, "round": 0, "winner": 9}, "bad_body"),
    (msg.Winner, {"epoch": 0, "round": -1, "winner": 1}, "bad_body"),
    (msg.Failure, {"robot": 1, "cause": "boredom"}, "bad_body"),
    (msg.Event, {"kind": "x", "t": 0.0, "f": {"deep": [[1]]}}, "bad_body"),
    (msg.Event, {"kind": "x", "f": {}}, "bad_body"),
    (msg.Stop, {"reason": ""}, "bad_field"),
])
def test_bad_bodies_raise_wire_errors(tp: type[msg.Body], body: dict, reason: str) -> None:
    with pytest.raises(WireError) as err:
        msg.read(tp, body, CTX)
    assert err.value.reason == reason, err.value
    with pytest.raises(WireError) as err:  # the same from the bytes
        msg.read(tp, msgpack.packb(body), CTX)
    assert err.value.reason == reason, err.value


def test_a_non_finite_value_is_dropped_as_such() -> None:
    for tp, body in ((msg.Bid, {"epoch": 0, "round": 0, "base": [0, 0, 0], "bid": None,
                                "cost": float("nan"), "holder": None}),
                     (msg.Tick, {"k": 1, "t": float("inf"), "p": [0.0, 0.0], "obs": None})):
        with pytest.raises(WireError) as err:
            msg.read(tp, msgpack.packb(body), CTX)
        assert err.value.reason in ("nonfinite", "bad_body")
        with pytest.raises(WireError) as err:  # the plain reader drops it first
            wire.decode(wire.encode("k", {}, sender=0, seq=0)[:-1] + msgpack.packb(body))
        assert err.value.reason == "nonfinite"


def test_kinds_are_read_by_their_channel() -> None:
    payload = msg.encode(msg.Winner(0, 1, 2), sender=1, seq=3)
    with pytest.raises(WireError) as err:
        msg.decode(payload, msg.TO_WORLD, CTX)
    assert err.value.reason == DropReason.UNKNOWN_KIND
    assert msg.decode(payload, msg.RELAYS, CTX).body == msg.Winner(0, 1, 2)
    assert msg.TO_WORLD[msg.PLAN_REPORT] is msg.PlanReport and msg.RELAYS[msg.PLAN] is msg.PlanMsg
    with pytest.raises(WireError) as err:  # a relay body of the wrong kind's shape
        msg.decode(wire.encode(msg.WINNER, {"robot": 1, "cause": "delete"}, sender=1, seq=0),
                   msg.RELAYS, CTX)
    assert err.value.reason == DropReason.BAD_BODY


def test_every_struct_reads_back_from_its_plain_body() -> None:
    """A struct's plain body, through the codec, reads back as the same struct (what the
    robots and the world send and read)."""
    plan, pid = a_plan(), PlanId(0, 3, 2)
    obs = (circle(3, 1.0, 2.0, 3.0),)
    structs = [
        msg.PlanMsg(pid, plan.digest(), None, 0.0, plan.cost(), "first", plan),
        msg.PlanReport(pid, plan, 0.0, 1.0, 1, plan.digest()),
        msg.Tick(7, 0.35, np.array([1.0, 2.0]), obs, 3),
        msg.Start(2, tuple(ROSTER)),
        msg.Hello("abc", 42, True, False),
        msg.Cmd(7, np.array([0.5, -1.0]), pid),
        msg.State(5, 1.25, pid),
        msg.Bid(1, 4, pid, 2.5, 40.0, msg.Winner(1, 3, 2)),
        msg.Winner(1, 4, 3),
        msg.ObstaclesMsg(obs),
        msg.Failure(3, "delete"),
        msg.Stop("goal"),
        msg.BidBundle(2, ((1, msg.Bid(0, 5, pid, 1.5, 30.0, None)),)),
    ]
    for struct in structs:
        plain = wire.decode(wire.encode("k", struct.to_body(), sender=1, seq=0),
                            max_bytes=msg.PLAN_MAX_BYTES).body
        got = msg.read(type(struct), plain, CTX)
        assert msgpack.packb(got.to_body()) == msgpack.packb(struct.to_body()), struct
    ev = msg.Event("x", 1.0, {"robot": 2}).to_body()
    assert msg.read(msg.Event, ev, CTX).flat() == {"kind": "x", "t": 1.0, "robot": 2}
    rewire = {"robot": 3, "cause": "delete", "seen_at": 1.0, "done_at": 1.1, "latency": 0.1,
              "new": [1, 4]}
    assert msg.read(msg.Rewire, rewire, CTX).new == (1, 4)
    with pytest.raises(WireError):
        msg.read(msg.Rewire, {**rewire, "new": [1, 9]}, CTX)
    with pytest.raises(ValueError):
        msg.Bid(1, 4, pid, 2.5, None, None)  # a bid needs its plan's cost


def test_mission_draws_are_those_of_the_simulation() -> None:
    for seed in (0, 3, 11):
        d = mission_draws(SMALL, seed)
        sim = Simulation(SMALL, seed=seed)
        assert np.array_equal(d.positions, sim.p)
        assert (np.random.default_rng(d.noise_seed).bit_generator.state
                == sim.rng_noise.bit_generator.state)
        assert (np.random.default_rng(d.planner_seed).bit_generator.state
                == Simulation(SMALL, seed=seed).planner.rng.bit_generator.state)
    assert token_holder(3, ROSTER) in ROSTER
    assert len({token_holder(s, ROSTER) for s in range(40)}) == 5


def test_team_view_knows_only_known_obstacles() -> None:
    view = team_view(PAPER)
    assert all(o.known for o in view.world.obstacles)
    assert len(view.world.obstacles) == sum(o.known for o in PAPER.world.obstacles) < len(
        PAPER.world.obstacles)
    k = Knowledge(view)
    unknown = [o for o in PAPER.world.obstacles if not o.known]
    assert k.learn(view.world.obstacles) == []
    assert k.learn(unknown) == unknown and k.learn(unknown) == []
    assert bool(k.checker.collides(np.array([14.0, 112.0, 112.0, 0.0])))  # on the wall


def test_with_robots_and_faults() -> None:
    assert with_robots(SMALL, 30).team.robots == 30
    with pytest.raises(ValueError):
        with_robots(SMALL, 2)
    assert FaultSpec.parse("2@12.5", "kill") == FaultSpec(12.5, 2, "kill")
    assert FaultSpec.parse("2@12.5", "freeze").arg() == "2@12.5"
    assert FaultSpec.parse("holder@3", "kill").arg() == "holder@3.0"
    for bad in ("2", "x@1", "1@-1", "1@inf", "-1@2"):
        with pytest.raises(ValueError):
            FaultSpec.parse(bad, "kill")
    assert scenario_faults(SMALL) == []


def test_missing_neighbours_add_no_consensus_error() -> None:
    for phi, other in ((0.3, 2.0), (6.0, 0.1), (1.0, 1.0)):
        a, b = neighbour_angles(phi, None, other)
        assert phi_error(np.array(a), np.array(phi), np.array(b)) == pytest.approx(0.0)
        a, b = neighbour_angles(phi, other, None)
        assert phi_error(np.array(a), np.array(phi), np.array(b)) == pytest.approx(0.0)
    a, b = neighbour_angles(0.5, None, None)
    assert phi_error(np.array(a), np.array(0.5), np.array(b)) == pytest.approx(0.0)
    assert neighbour_angles(0.5, 0.1, 0.9) == (0.1, 0.9)


def test_sensor_matches_exact_distances() -> None:
    s = Sensor(PAPER.world.obstacles, PAPER.world.sensing_range)
    pts = np.random.default_rng(1).uniform(0, 200, (400, 2))
    got = s.in_range(pts)
    for i, p in enumerate(pts):
        want = [o.id for o in PAPER.world.obstacles if float(o.distance(p)) <= 25.0]
        assert [o.id for o in got[i]] == want


def test_ledger_spread_and_failures() -> None:
    led = Ledger()
    plan = a_plan()
    rep = msg.PlanReport(PlanId(0, 0, 2), plan, 0.0, 10.0, 0, plan.digest())
    rec = led.plan_report(2, rep)
    assert led.newest == PlanId(0, 0, 2) and led.plan is plan
    led.plan_report(1, msg.PlanReport(PlanId(0, 0, 2), plan, 0.0, 10.004, 1, plan.digest()))
    assert not led.check_everywhere(rec, [0, 1, 2], 10.01)
    led.plan_report(0, msg.PlanReport(PlanId(0, 0, 2), plan, 0.0, 10.006, 2,
                                      plan.digest()))
    assert led.check_everywhere(rec, [0, 1, 2], 10.01)
    assert rec.spread() == pytest.approx(0.006)
    led.failure(3, "kill", 5.0, 100.0)
    led.rewire(2, {"kind": EventKind.REWIRE, "robot": 3, "cause": "delete", "seen_at": 100.003,
                   "done_at": 100.004, "latency": 0.001, "new": [1, 4], "t": 5.0})
    led.rewire(4, {"kind": EventKind.REWIRE, "robot": 9, "cause": "delete", "seen_at": 1.0,
                   "done_at": 1.1, "latency": 0.1, "new": [2, 0], "t": 5.0})
    s = led.failures[3].summary()
    assert s["rewired_by"]["2"]["rewired"] == pytest.approx(0.004)
    assert 9 not in led.failures  # (the robots' word is not a failure: the world's signal is)
    led.failure(9, "lost", 6.0, None)
    assert [e["robot_from"] for e in led.failures[9].rewires] == [4]  # (filed once it is)


def test_at_goal() -> None:
    sc = SMALL.shape
    plan = Plan.rest(0.0, sc.goal)
    assert at_goal(plan, 0.0, sc) and not at_goal(Plan.rest(0.0, sc.start), 1.0, sc)
    assert math.isfinite(a_plan().cost())


def test_bids_bundles_roundtrip_and_reject_what_they_must() -> None:
    roster = [0, 1, 2, 3]
    ctx = Ctx(roster, LIMITS)
    base = PlanId(0, 2, 1)
    b1 = msg.Bid(0, 5, base, 1.5, 30.0, msg.Winner(0, 4, 2))
    b3 = msg.Bid(0, 5, base, None, None, msg.Winner(0, 4, 2))
    got = through_wire(msg.BidBundle(2, ((1, b1), (3, b3))), ctx=ctx)
    assert got.to == 2 and got.bids == ((1, b1), (3, b3))
    good = b1.to_body()
    for bad in (
        {"to": 2, "bids": []},  # empty
        {"to": 2, "bids": [[1, good]] * 5},  # more entries than robots
        {"to": 2, "bids": [[1, good], [1, good]]},  # one robot twice
        {"to": 9, "bids": [[1, good]]},  # holder not on the roster
        {"to": 2, "bids": [[7, good]]},  # bidder not on the roster
        {"to": 2, "bids": [[1, {**good, "bid": -1.0}]]},  # a bad bid inside
        {"to": 2, "bids": [[1, {**good, "holder": {"epoch": 0, "round": 4, "winner": 8}}]]},
        {"to": 2, "bids": [1, good]},  # entries not [robot, bid]
        {"to": 2},  # field missing
    ):
        with pytest.raises(WireError):
            msg.read(msg.BidBundle, bad, ctx)
        with pytest.raises(WireError):
            msg.read(msg.BidBundle, msgpack.packb(bad), ctx)


def test_tick_says_how_many_answered_late() -> None:
    tick = through_wire(msg.Tick(9, 0.45, np.zeros(2), None, 3), msg.TO_ROBOT)
    assert tick.late == 3
    body = tick.to_body()
    del body["late"]  # optional
    assert msg.read(msg.Tick, body, CTX).late == 0
    with pytest.raises(WireError):
        msg.read(msg.Tick, {**body, "late": -1}, CTX)
