"""The messages of a distributed run and the pure pieces around them (no processes here)."""

from __future__ import annotations

import math
from pathlib import Path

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
from core.wire.codec import WireError
from core.wire.messages import PlanId, PlanLimits
from ringfence.sim import Simulation
from world.faults import FaultSpec, scenario_faults
from world.ledger import Ledger
from world.sensing import Sensor

ROOT = Path(__file__).resolve().parents[1]
SMALL = load(ROOT / "configs" / "small.toml")
PAPER = load(ROOT / "configs" / "paper.toml")
ROSTER = list(range(5))
LIMITS = PlanLimits.of(SMALL.shape)


def a_plan() -> Plan:
    sc = SMALL.shape
    acc = np.zeros((3, 4))
    acc[0, 1], acc[2, 1] = 0.5, -0.5
    return Plan.from_controls(0.0, sc.start, np.zeros(4), [2.0, 3.0, 2.0], acc)


def through_wire(kind: str, body: dict) -> dict:
    """Encode and decode like a real message (numpy arrays and bytes included)."""
    return wire.decode(wire.encode(kind, body, sender=1, seq=0),
                       max_bytes=msg.PLAN_MAX_BYTES).body


def test_plan_relay_roundtrip_and_identity() -> None:
    plan = a_plan()
    pid, base = PlanId(0, 3, 2), PlanId(0, 2, 2)
    body = through_wire("relay", msg.plan_body(pid, plan, base=base, t_switch=1.5,
                                               reason="improve"))
    got = msg.parse_plan_msg(body, ROSTER, LIMITS)
    assert (got.id, got.base, got.t_switch, got.reason) == (pid, base, 1.5, "improve")
    assert got.plan.digest() == plan.digest() == got.digest
    assert PlanId(1, 0, 0) > PlanId(0, 9, 4) > PlanId(0, 9, 3)  # epoch, then seq, then author


def _bad_plan_bodies() -> list[tuple[str, dict]]:
    plan = a_plan()
    good = msg.plan_body(PlanId(0, 1, 2), plan, base=None, t_switch=0.0, reason="first")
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
        ("v_max", msg.plan_body(PlanId(0, 1, 2), fast, base=None, t_switch=0.0,
                                reason="first")),
        ("truncated", {**good, "plan": {**good["plan"], "q": good["plan"]["q"][:-8]}}),
        ("dimension", {**good, "plan": {**good["plan"], "n": 3}}),
    ]
    return out


@pytest.mark.parametrize(("name", "body"), _bad_plan_bodies(), ids=lambda x: x
                         if isinstance(x, str) else "")
def test_bad_plans_are_refused(name: str, body: dict) -> None:
    with pytest.raises(WireError):
        msg.parse_plan_msg(through_wire("relay", body), ROSTER, LIMITS)


def test_world_and_robot_messages_roundtrip() -> None:
    obs = [circle(3, 1.0, 2.0, 3.0), polygon(4, [[0, 0], [1, 0], [0, 1]])]
    tick = msg.parse_tick(through_wire("tick", msg.tick_body(7, 0.35, np.array([1.0, 2.0]), obs)))
    assert (tick.k, tick.t, tick.p.tolist()) == (7, 0.35, [1.0, 2.0])
    assert [o.to_wire() for o in tick.obs] == [o.to_wire() for o in obs]
    assert msg.parse_tick(through_wire("tick", msg.tick_body(8, 0.4, np.zeros(2), None))).obs \
        is None
    cmd = msg.parse_cmd(through_wire("cmd", msg.cmd_body(7, np.array([0.5, -1.0]),
                                                         PlanId(0, 0, 2))), ROSTER)
    assert cmd.w.tolist() == [0.5, -1.0] and cmd.plan == PlanId(0, 0, 2)
    st = msg.parse_state(through_wire("state", msg.state_body(-1, None, None)), ROSTER)
    assert (st.k, st.phi, st.plan) == (-1, None, None)
    h = msg.parse_hello(through_wire("hello", msg.hello_body("abc", 42, linked=True,
                                                             started=False)))
    assert (h.inc, h.pid, h.linked, h.started) == ("abc", 42, True, False)
    start = msg.parse_start(msg.start_body(2, ROSTER), ROSTER)
    assert start.holder == 2
    rep = msg.parse_plan_report(through_wire("plan", msg.plan_report_body(
        PlanId(0, 0, 2), a_plan(), t_switch=0.0, at=12.5, hops=2)), ROSTER, LIMITS)
    assert (rep.id, rep.hops, rep.at) == (PlanId(0, 0, 2), 2, 12.5)
    ev = msg.parse_event(through_wire("event", msg.event_body("rewire", 1.0, robot=2,
                                                              new=[1, None], latency=0.01)))
    assert ev == {"kind": "rewire", "t": 1.0, "robot": 2, "new": [1, None], "latency": 0.01}


def test_issue4_relays_roundtrip() -> None:
    body = msg.bid_body(1, 4, PlanId(1, 3, 0), 2.5, 40.0)
    bid = msg.parse_bid(through_wire("relay", body), ROSTER)
    assert (bid.epoch, bid.round, bid.base, bid.bid, bid.cost) == (1, 4, PlanId(1, 3, 0), 2.5,
                                                                   40.0)
    assert msg.parse_bid(msg.bid_body(1, 4, PlanId(1, 3, 0), None), ROSTER).bid is None
    # after an e-stop cost(τ) is infinite: a plan to the goal is offered by its cost alone
    assert msg.parse_bid(msg.bid_body(1, 4, PlanId(1, 3, 0), None, 60.0), ROSTER).cost == 60.0
    with pytest.raises(ValueError):
        msg.bid_body(1, 4, PlanId(1, 3, 0), 2.5)  # a bid needs its plan's cost
    win = msg.parse_winner(msg.winner_body(1, 4, 3), ROSTER)
    assert (win.epoch, win.round, win.winner) == (1, 4, 3)
    obs = msg.parse_obstacles(through_wire("relay", msg.obstacles_body(PAPER.world.obstacles)))
    assert [o.to_wire() for o in obs] == [o.to_wire() for o in PAPER.world.obstacles]
    assert msg.parse_failure(msg.failure_body(3, "delete"), ROSTER).robot == 3


@pytest.mark.parametrize("parse, body", [
    (lambda b: msg.parse_tick(b), {"k": 1, "t": 0.0, "p": [1.0], "obs": None}),
    (lambda b: msg.parse_tick(b), {"k": -1, "t": 0.0, "p": [1.0, 2.0], "obs": None}),
    (lambda b: msg.parse_tick(b), {"k": 1, "t": 0.0, "p": [1.0, 2.0], "obs": [{"id": 1}]}),
    (lambda b: msg.parse_tick(b), {"k": 1, "t": 0.0, "p": [1.0, 2.0],
                                   "obs": [{"id": 1, "circle": [0.0, 0.0, -1.0]}]}),
    (lambda b: msg.parse_tick(b), {"k": 1, "t": 0.0, "p": [1.0, 2.0],
                                   "obs": [{"id": 1, "polygon": [[0, 0], [1, 1], [2, 2]]}]}),
    (lambda b: msg.parse_cmd(b, ROSTER), {"k": 1, "w": [True, 0.0], "plan": None}),
    (lambda b: msg.parse_state(b, ROSTER), {"k": 1, "phi": "x", "plan": None}),
    (lambda b: msg.parse_state(b, ROSTER), {"k": 1, "phi": 1e9, "plan": None}),
    (lambda b: msg.parse_hello(b), {"inc": "a", "pid": 0, "linked": True, "started": True}),
    (lambda b: msg.parse_start(b, ROSTER), {"holder": 2, "roster": [0, 1, 2]}),
    (lambda b: msg.parse_bid(b, ROSTER), {"epoch": 0, "round": 0, "base": [0, 0, 0],
                                          "bid": -1.0, "cost": 3.0}),
    (lambda b: msg.parse_bid(b, ROSTER), {"epoch": 0, "round": 0, "base": [0, 0, 0],
                                          "bid": 1.0, "cost": None}),
    (lambda b: msg.parse_bid(b, ROSTER), {"epoch": 0, "round": 0, "base": [0, 0, 0],
                                          "bid": None, "cost": float("nan")}),
    (lambda b: msg.parse_winner(b, ROSTER), {"epoch": 0, "round": 0, "winner": 9}),
    (lambda b: msg.parse_failure(b, ROSTER), {"robot": 1, "cause": "boredom"}),
    (lambda b: msg.parse_event(b), {"kind": "x", "t": 0.0, "deep": [[1]]}),
    (lambda b: msg.parse_event(b), {"kind": "x"}),
    (lambda b: msg.parse_event(b), [1, 2]),
])
def test_bad_bodies_raise_wire_errors(parse, body) -> None:
    with pytest.raises(WireError):
        parse(body)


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
    led.rewire(2, {"kind": "rewire", "robot": 3, "cause": "delete", "seen_at": 100.003,
                   "done_at": 100.004, "latency": 0.001, "new": [1, 4], "t": 5.0})
    led.rewire(4, {"kind": "rewire", "robot": 9, "cause": "delete", "seen_at": 1.0,
                   "done_at": 1.1, "latency": 0.1, "new": [2, 0], "t": 5.0})
    s = led.failures[3].summary()
    assert s["rewired_by"]["2"]["rewired"] == pytest.approx(0.004)
    assert led.failures[9].kind == "lost"  # seen by the robots first


def test_at_goal() -> None:
    sc = SMALL.shape
    plan = Plan.rest(0.0, sc.goal)
    assert at_goal(plan, 0.0, sc) and not at_goal(Plan.rest(0.0, sc.start), 1.0, sc)
    assert math.isfinite(a_plan().cost())


def test_bids_bundles_roundtrip_and_reject_what_they_must() -> None:
    roster = [0, 1, 2, 3]
    base = PlanId(0, 2, 1)
    b1 = msg.Bid(0, 5, base, 1.5, 30.0, msg.Winner(0, 4, 2))
    b3 = msg.Bid(0, 5, base, None, None, msg.Winner(0, 4, 2))
    got = msg.parse_bids(through_wire("relay", msg.bids_body(2, [(1, b1.to_body()),
                                                                (3, b3.to_body())])), roster)
    assert got.to == 2 and got.bids == ((1, b1), (3, b3))
    good = b1.to_body()
    for bad in (
        {"to": 2, "bids": []},  # empty
        {"to": 2, "bids": [[1, good]] * 5},  # more entries than robots
        {"to": 2, "bids": [[1, good], [1, good]]},  # one robot twice
        {"to": 9, "bids": [[1, good]]},  # holder not on the roster
        {"to": 2, "bids": [[7, good]]},  # bidder not on the roster
        {"to": 2, "bids": [[1, {**good, "bid": -1.0}]]},  # a bad bid inside
        {"to": 2, "bids": [1, good]},  # entries not [robot, bid]
        {"to": 2},  # field missing
    ):
        with pytest.raises(WireError):
            msg.parse_bids(bad, roster)


def test_tick_says_how_many_answered_late() -> None:
    body = through_wire("tick", msg.tick_body(9, 0.45, np.zeros(2), None, late=3))
    assert msg.parse_tick(body).late == 3
    del body["late"]  # optional
    assert msg.parse_tick(body).late == 0
    with pytest.raises(WireError):
        msg.parse_tick({**body, "late": -1})
