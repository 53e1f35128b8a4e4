"""The referee judges from the truth (issue 18 item 4), not from what the robots report.

Pure parts first: the goal rule on true positions (:class:`core.model.referee.GoalRing`,
:class:`GoalWatch`), what each robot follows (:class:`world.following.Following`: its plan's
clearance to the true obstacles, its motion against that plan) and a plan report nobody follows
(event ``plan_unfollowed``: counted, doubted, never the committed plan, never the end of the
mission). Then one real run: a session holding robot 1's credentials tells the world that the
team rests at the goal at t ≈ 2 s of a ``configs/small.toml`` lockstep run; the goal is still
reached only when the true robots ring it, as in the same run unattacked (the sim's outcome).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.model.config import load
from core.model.referee import GoalRing, GoalWatch, goal_offset
from core.model.trajectory import Plan, emergency_stop
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.events import EventKind
from core.wire.messages import PlanId
from tests.helpers.runs import CONFIG
from world.following import Following, followed_plans, unfollowed_grace
from world.intake import Intake
from world.truth import WorldSim
from world.verdict import Verdict

SCEN = load(CONFIG)
N = SCEN.team.robots
ROSTER = list(range(N))
RULE = GoalRing.of(SCEN)
GOAL = np.asarray(SCEN.shape.goal, float)
SHAPE = SCEN.shape.shape


def ring_at(q: np.ndarray, robots: int = N, phase: float = 0.3) -> np.ndarray:
    """``robots`` points on the boundary of the shape at ``q``, evenly spread."""
    phi = (phase + 2 * math.pi * np.arange(robots) / robots) % (2 * math.pi)
    return SHAPE.boundary(q, phi=phi)


# ------------------------------------------------------------------ the goal rule


def test_the_tolerance_follows_from_the_scenario() -> None:
    kdt = SCEN.team.k_rho * SCEN.world.dt
    noise = SCEN.noise.max_error * math.sqrt(kdt / (2 - kdt))
    offset = goal_offset(SHAPE, GOAL, SCEN.shape.goal_tolerance)
    assert RULE.tolerance == pytest.approx(SCEN.robot_radius + noise + offset)
    assert 0 < offset < 0.2 and GoalRing.of(SCEN, noise=False).tolerance < RULE.tolerance
    assert RULE.max_gap(5) == pytest.approx(4 * math.pi / 5)


def test_robots_ringing_the_goal_reach_it() -> None:
    xy = ring_at(GOAL)
    rng = np.random.default_rng(1)
    jitter = rng.uniform(-1, 1, xy.shape) * RULE.tolerance / 2  # (each within the tolerance)
    assert RULE.ringed(xy) and RULE.ringed(xy + jitter)


def test_the_plan_at_the_goal_with_the_robots_40_m_away_is_not_the_goal() -> None:
    away = ring_at(GOAL) - np.array([40.0, 0.0])
    watch = GoalWatch(RULE)
    assert watch.tick(2.0, True, away) == (True, False)  # the plan's fact, not the goal
    assert watch.plan_at == 2.0 and watch.reached_at is None and watch.last.radial > 30
    assert watch.tick(2.05, True, away) == (False, False)
    assert watch.tick(9.0, False, ring_at(GOAL)) == (False, False)  # robots there, plan not
    assert watch.tick(9.05, True, ring_at(GOAL)) == (False, True) and watch.reached_at == 9.05


def test_one_robot_off_the_ring_or_a_bunched_ring_is_not_the_goal() -> None:
    xy = ring_at(GOAL)
    rho, phi = SHAPE.to_body(xy[2], GOAL)
    out = xy.copy()
    out[2] = xy[2] + (xy[2] - GOAL[1:3]) / rho * 1.5 * RULE.tolerance  # radially outwards
    assert not RULE.ringed(out) and RULE.measure(out).radial == pytest.approx(
        1.5 * RULE.tolerance, rel=0.05)
    bunched = SHAPE.boundary(GOAL, phi=np.linspace(0.0, 2.5, N))  # all in one 2.5 rad arc
    assert RULE.measure(bunched).radial < 1e-9 and not RULE.ringed(bunched)


def test_after_a_kill_the_rule_is_that_of_the_survivors() -> None:
    five = ring_at(GOAL)
    four = np.delete(five, 2, axis=0)  # robot 2 gone: its place empty, a 2·2π/5 gap
    assert RULE.measure(four).gap == pytest.approx(4 * math.pi / 5)
    assert RULE.ringed(four)  # within 2·2π/4 for four
    three = np.delete(five, [1, 2], axis=0)  # two adjacent places empty: 3·2π/5 < 2·2π/3
    assert RULE.measure(three).gap == pytest.approx(6 * math.pi / 5) and RULE.ringed(three)
    lopsided = SHAPE.boundary(GOAL, phi=np.array([0.0, 0.4, 0.8, 1.2]))
    assert not RULE.ringed(lopsided)  # four robots in a quarter: a gap over π


# ------------------------------------------------------------------ plans, per robot


def moving(t0: float = 0.0) -> Plan:
    """From the start, 10 m along x and back to rest (the team's plan in these tests)."""
    acc = np.zeros((2, SHAPE.n))
    acc[0, 1], acc[1, 1] = 0.2, -0.2
    return Plan.from_controls(t0, SCEN.shape.start, np.zeros(SHAPE.n), [10.0, 10.0], acc)


def report(intake: Intake, rid: int, pid: PlanId, plan: Plan, t_switch: float = 0.0,
           t: float = 0.0) -> None:
    body = msg.PlanReport(pid, plan, t_switch, 0.0, 0, plan.digest()).to_body()
    intake.handle(rid, wire.Message(msg.PLAN_REPORT, rid, 0, body), k=0, t=t, now=0.0)


def command(intake: Intake, rid: int, k: int, pid: PlanId) -> None:
    body = msg.Cmd(k, np.zeros(2), pid).to_body()
    intake.handle(rid, wire.Message(msg.CMD, rid, k, body), k=k, t=k * SCEN.world.dt, now=0.0)


def test_collisions_of_the_plan_each_robot_follows_are_its_own() -> None:
    truth = WorldSim.of(SCEN, SCEN.seed)
    intake = Intake(SCEN, ROSTER, 0)
    real, p0 = PlanId(0, 0, 0), moving()
    on_circle = np.array([8.0, 45.0, 22.0, 0.0])  # over the known circle (45, 22, r 5)
    bad = PlanId(0, 1, 1)
    for r in ROSTER:
        report(intake, r, real, p0)
    report(intake, 1, bad, Plan.rest(0.0, on_circle))
    for r in ROSTER:
        command(intake, r, 0, bad if r == 1 else real)
    truth.p[:] = ring_at(p0.state(np.array(0.0))[0])
    truth.p[1] = ring_at(on_circle)[1]  # robot 1 is where its plan says
    f = Following(SHAPE, truth.checker, ROSTER, tolerance=RULE.tolerance, grace=1.0)
    for _ in range(3):  # (an episode counted once)
        f.tick(0.0, ROSTER, truth.p, followed_plans(intake.answers, intake.ledger, ROSTER, 0))
    s = f.summary()
    assert s["1"]["plan_collisions"] == 1 and s["1"]["plan_collision_ticks"] == 3
    assert s["1"]["plan_min_clearance"] < -4 and s["1"]["plan"] == bad.to_wire()
    assert all(s[str(r)]["plan_collisions"] == 0 and s[str(r)]["plan_min_clearance"] > 0
               for r in ROSTER if r != 1)
    assert all(s[str(r)]["off_plan_ticks"] == 0 for r in ROSTER)
    truth.p[3] += 3 * RULE.tolerance  # robot 3's motion no longer shows its plan
    f.tick(0.0, ROSTER, truth.p, followed_plans(intake.answers, intake.ledger, ROSTER, 0))
    assert f.summary()["3"]["off_plan_ticks"] == 1


def test_contacts_of_the_true_robots_are_reported_per_robot() -> None:
    truth = WorldSim.of(SCEN, SCEN.seed)
    verdict = Verdict(SCEN, truth, ROSTER)
    truth.p[:] = ring_at(SCEN.shape.start)
    truth.p[1] = [45.0, 22.0]  # robot 1 inside the known circle
    truth.p[3] = truth.p[4] + [0.1, 0.0]  # robots 3 and 4 touching
    truth.judge(ROSTER, moving())
    followed = verdict.summary([])["followed"]
    assert followed["1"]["contacts"] == {"obstacle": 1, "robot": 0}
    assert followed["3"]["contacts"] == followed["4"]["contacts"] == {"obstacle": 0, "robot": 1}
    assert followed["0"]["contacts"] == {"obstacle": 0, "robot": 0}


def test_a_plan_report_no_robot_follows_is_an_anomaly_never_the_plan() -> None:
    intake = Intake(SCEN, ROSTER, 0)
    grace = unfollowed_grace(SCEN)
    assert grace == max(SCEN.planner.round, 2 * SCEN.world.dt)
    f = Following(SHAPE, WorldSim.of(SCEN, SCEN.seed).checker, ROSTER,
                  tolerance=RULE.tolerance, grace=grace)
    real, p0 = PlanId(0, 0, 0), moving()
    for r in ROSTER:
        report(intake, r, real, p0)
    rest_at_goal = PlanId(2**40, 0, 1)
    report(intake, 1, rest_at_goal, Plan.rest(0.0, GOAL), t=2.0)  # robot 1's credentials
    assert rest_at_goal in intake.ledger.doubted  # it continues no plan anyone holds
    plausible = PlanId(2**40, 1, 1)  # joins τ at its switch time, then brakes: nobody follows
    report(intake, 1, plausible, emergency_stop(p0, 2.5, SCEN.shape.a_max), 2.5, t=2.0)
    assert plausible not in intake.ledger.doubted and intake.ledger.newest == plausible
    events = []
    for k in range(40, 40 + round(grace / SCEN.world.dt) + 2):
        t = k * SCEN.world.dt
        for r in ROSTER:
            command(intake, r, k, real)
        assert intake.committed().id == real  # held by robot 1 alone, followed by nobody
        if plausible not in intake.ledger.doubted:  # (the lockstep gate would wait once)
            assert intake.answers.behind(ROSTER, plausible) == [0, 2, 3, 4]
        f.tick(t, ROSTER, np.zeros((N, 2)), followed_plans(intake.answers, intake.ledger,
                                                           ROSTER, k))
        events += f.reports(t, intake.ledger)
    assert [(e["kind"], tuple(e["plan"]), e["reported_by"]) for e in events] == [
        (EventKind.PLAN_UNFOLLOWED, tuple(rest_at_goal.to_wire()), [1]),
        (EventKind.PLAN_UNFOLLOWED, tuple(plausible.to_wire()), [1])]
    assert events[0]["t"] == pytest.approx(2.0 + grace)
    assert intake.ledger.newest == real and intake.answers.of[1].held == real
    assert [p["id"] for p in intake.ledger.plans_summary()] == [real.to_wire()]


def test_a_forged_plan_under_the_next_id_does_not_keep_it_from_the_real_one() -> None:
    intake = Intake(SCEN, ROSTER, 0)
    real, p0 = PlanId(0, 0, 0), moving()
    for r in ROSTER:
        report(intake, r, real, p0)
    nxt = PlanId(0, 1, 1)
    report(intake, 1, nxt, Plan.rest(0.0, GOAL))  # first, under the id robot 1 commits next
    assert nxt in intake.ledger.doubted and intake.ledger.newest == real
    estop = emergency_stop(p0, 3.0, SCEN.shape.a_max)
    for r in ROSTER:
        report(intake, r, nxt, estop, 3.0)  # the real one
    assert nxt not in intake.ledger.doubted and intake.ledger.conflicts == 1
    assert intake.ledger.plans[nxt].plan.digest() == estop.digest()
    assert intake.committed().id == nxt


def test_one_robots_commands_do_not_make_the_committed_plan() -> None:
    intake = Intake(SCEN, ROSTER, 0)
    real, p0 = PlanId(0, 0, 0), moving()
    for r in ROSTER:
        report(intake, r, real, p0)
    forged = PlanId(2**40, 1, 1)  # plausible: joins τ at its switch time
    report(intake, 1, forged, emergency_stop(p0, 2.5, SCEN.shape.a_max), 2.5)
    for r in ROSTER:  # robot 1's credentials also name it in robot 1's commands
        command(intake, r, 40, forged if r == 1 else real)
    assert intake.committed().id == real
    for r in (0, 2):  # most of the ring following it (a plan spreading in realtime) is it
        report(intake, r, forged, emergency_stop(p0, 2.5, SCEN.shape.a_max), 2.5)
        command(intake, r, 41, forged)
    assert intake.committed().id == forged


def test_a_superseded_plan_nobody_followed_is_no_anomaly() -> None:
    intake = Intake(SCEN, ROSTER, 0)
    f = Following(SHAPE, WorldSim.of(SCEN, SCEN.seed).checker, ROSTER,
                  tolerance=RULE.tolerance, grace=1.0)
    p0 = moving()
    a, b, c = PlanId(0, 0, 0), PlanId(0, 1, 2), PlanId(0, 1, 3)  # sibling e-stops b < c
    for r in ROSTER:
        report(intake, r, a, p0)
    report(intake, 2, b, emergency_stop(p0, 3.0, SCEN.shape.a_max), 3.0)
    for r in ROSTER:
        report(intake, r, c, emergency_stop(p0, 3.1, SCEN.shape.a_max), 3.1)
    for k in range(60):
        for r in ROSTER:
            command(intake, r, k, c)
        f.tick(k * 0.05, ROSTER, np.zeros((N, 2)),
               followed_plans(intake.answers, intake.ledger, ROSTER, k))
        assert f.reports(k * 0.05, intake.ledger) == []
    assert not intake.ledger.doubted and intake.committed().id == c






# ------------------------------------------------------------------ one real run




