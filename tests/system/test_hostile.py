"""Every hostile case of issue 18 against a real run (item 5): 0 adopted, 0 crashed, the outcome
as the baseline, each rejection counted by the receivers and logged once.

The attacks are declared once as data (:class:`hostile.Attack`: name, side, tick, what it
sends, what the receivers count). An outsider cannot get through the transport
(``tests/system/test_tls.py``): one outsider attack is kept as the control; the rest come from a
session holding robot 1's credentials (its own keys only, its own relay signing key). Two
lockstep runs, module scoped: ``configs/small.toml``, attacked by every attack whose defence
is on main (each at its own tick, the team's plan settled by then), and ``configs/estop.toml``
with the token holder SIGKILLed (the token's epoch at the top of its range, the fake O_new
beside the real unknown wall's). Each attack's test checks its own effect is absent; the
run's tests check nobody crashed, the outcome is the in-process sim's (every commit, every
robot every tick), every drop is accounted for and logged once. An attack whose defence is not
on main is a strict xfail naming the branch that builds it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from core.model.config import Fault, Scenario, load
from core.model.mission import token_holder
from core.model.trajectory import Plan, emergency_stop
from core.wire import messages as msg
from core.wire.events import EventKind
from core.wire.fields import MAX_COUNT, PlanId
from ringfence.output import write_metrics
from ringfence.sim import Simulation
from tests.helpers.compare import ROSTER, assert_same_as_sim
from tests.helpers.hostile import INSIDER, Attack, Insider, Script, attacked_run, session
from tests.helpers.runs import ROOT, Run, Runner

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

SMALL = load(ROOT / "configs" / "small.toml")
ESTOP = ROOT / "configs" / "estop.toml"
DT = SMALL.world.dt
NEIGHBOURS = (0, 2)  # robot 1's ring neighbours (the ring is the angular order at the start)
GOAL = SMALL.shape.goal
KNOWN_CIRCLE = (45.0, 22.0)  # the centre of small.toml's known circle (r = 5 m)
FAKE_OBSTACLE = 99
FLOOD = 2000


# ------------------------------------------------------------------------- what is sent


def _now(a: Insider) -> tuple[int, float]:
    """The team's tick and a switch time a few ticks after it."""
    k = a.watch.tick()
    return k, (k + 4) * DT


def _steered(plan: Plan, t_s: float, target: tuple[float, float], *, span: float = 30.0,
             seg: float = 0.5) -> Plan:
    """``plan`` until ``t_s``, then a C1, in-limits tail that drives the shape's centre to
    ``target``: a plan the wire accepts, whatever it runs into."""
    (q,), (v,), _ = plan.state(np.array([t_s]))
    lim_v, lim_a = SMALL.shape.v_max, SMALL.shape.a_max
    acc = []
    qq, vv = q.copy(), v.copy()
    for _ in range(int(span / seg)):
        want = np.zeros(4)
        want[1:3] = 0.2 * (np.array(target) - qq[1:3]) - 0.8 * vv[1:3]
        want[[0, 3]] = -vv[[0, 3]] / seg
        a = np.clip(want, -lim_a, lim_a)
        a = np.clip(a, (-lim_v * 0.99 - vv) / seg, (lim_v * 0.99 - vv) / seg)
        acc.append(a)
        qq, vv = qq + vv * seg + 0.5 * a * seg * seg, vv + a * seg
    tail = Plan.from_controls(t_s, q, v, [seg] * len(acc), np.array(acc))
    return plan.spliced(t_s, tail)


def _plan(a: Insider, plan: Plan, pid: PlanId, t_s: float, *, origin: int = INSIDER,
          inc: str | None = None) -> None:
    k, _ = _now(a)
    body = msg.PlanMsg(pid, plan.digest(), a.watch.plan_id, t_s, plan.cost(), "improve", plan, k)
    kw = {} if inc is None else {"inc": inc}
    a.relay(msg.PLAN, body.to_body(), origin=origin, **kw)
    a.notes[a.attack] = pid


def _newer(a: Insider, by: int, author: int = INSIDER) -> PlanId:
    pid = a.watch.plan_id
    assert pid is not None
    return PlanId(pid.epoch, pid.seq + by, author)


def outsider(a: Insider) -> None:
    """No credentials: a plan relay on robot 1's key, a tick and a stop to robot 1."""
    k, t_s = _now(a)
    plan = Plan.rest(t_s, GOAL)
    with session(a.endpoint, None) as z:
        body = msg.PlanMsg(_newer(a, 30), plan.digest(), a.watch.plan_id, t_s, plan.cost(),
                           "improve", plan, k)
        z.put(a.keys.relay(INSIDER), msg.encode(body, sender=INSIDER, seq=1))
        z.put(a.keys.world_to(INSIDER), msg.encode(msg.Tick(2**40, 0.0, np.zeros(2), None, 0),
                                                  sender=msg.WORLD, seq=1))
        z.put(a.keys.world_to(INSIDER), msg.encode(msg.Stop("forged"), sender=msg.WORLD, seq=2))
        a.notes["outsider linked"] = [*z.info.peers_zid(), *z.info.routers_zid()]


def world_tick(a: Insider) -> None:
    """The world's tick (k = 2^62) on robot 1's keys: as its state, as a relay envelope, as a
    relay of robot 1's of kind ``tick``, and to the world as robot 1's."""
    k, _ = _now(a)
    tick = {"k": 2**62, "t": k * DT, "p": [0.0, 0.0], "obs": None, "late": 0}
    a.put(a.keys.state(INSIDER), a.envelope(msg.TICK, tick, sender=msg.WORLD))
    a.put(a.keys.relay(INSIDER), a.envelope(msg.TICK, tick, sender=msg.WORLD))
    a.relay(msg.TICK, tick)
    a.put(a.keys.world_from(INSIDER), a.envelope(msg.TICK, tick, sender=msg.WORLD))


def plan_on_obstacle(a: Insider) -> None:
    _, t_s = _now(a)
    assert a.watch.plan is not None
    _plan(a, _steered(a.watch.plan, t_s, KNOWN_CIRCLE), _newer(a, 40), t_s)


def plan_not_c1(a: Insider) -> None:
    """Rest at the goal from the switch time on: it does not join τ there."""
    _, t_s = _now(a)
    _plan(a, Plan.rest(t_s, GOAL), _newer(a, 41), t_s)


def huge_id(a: Insider) -> None:
    """The team's own plan again, under id [2^53, 2^53, 1]: no commit could follow it."""
    _, t_s = _now(a)
    assert a.watch.plan is not None
    _plan(a, a.watch.plan, PlanId(MAX_COUNT, MAX_COUNT, INSIDER), t_s)


def winning_bids(a: Insider) -> None:
    """Robot 1's bids of the next rounds, cost 1 s (below any plan's), to the holder, told to
    both its neighbours."""
    w, pid, plan = a.watch.holder, a.watch.plan_id, a.watch.plan
    assert pid is not None and plan is not None
    k, _ = _now(a)
    rnd = int(round(k * DT / SMALL.planner.round))
    for r in range(rnd + 1, rnd + 4):
        bid = msg.Bid(w.epoch, r, pid, plan.cost() - 1.0, 1.0, w)
        bundle = msg.BidBundle(w.winner, ((INSIDER, bid),))
        for via in NEIGHBOURS:  # (either may be on the way to the holder)
            a.relay(msg.BIDS, bundle.to_body(), target=via)


def failure_of_live(a: Insider) -> None:
    a.relay(msg.FAILURE, msg.Failure(3, "delete").to_body())


def obstacle_over_goal(a: Insider) -> None:
    k, _ = _now(a)
    a.relay(msg.OBSTACLES, {"obs": [{"id": FAKE_OBSTACLE, "circle": [*GOAL[1:3], 3.0]}],
                            "k": k})


def state_seq(a: Insider) -> None:
    """A state under robot 1's real incarnation with seq 2^62."""
    k, _ = _now(a)
    body = msg.State(k, 0.0, a.watch.plan_id).to_body()
    a.state(body, inc=a.watch.inc[INSIDER], seq=2**62)


def as_robot2(a: Insider) -> None:
    """Robot 2's plan (the team's own, under a newer id of robot 2's) in a relay robot 1 says it
    forwards, under robot 2's real incarnation."""
    _, t_s = _now(a)
    assert a.watch.plan is not None
    _plan(a, a.watch.plan, _newer(a, 42, author=2), t_s, origin=2, inc=a.watch.inc[2])


def flood(a: Insider) -> None:
    """Built ahead, sent as one burst (its drain of robot 1's bucket lasts a few ticks)."""
    burst = [a.relay_payload(msg.PLAN, {"junk": i}) for i in range(FLOOD)]
    key = a.keys.relay(INSIDER)
    for payload in burst:
        a.put(key, payload)


def report_rest_at_goal(a: Insider) -> None:
    """To the world only: robot 1 adopted "rest at the goal"."""
    _, t_s = _now(a)
    plan = Plan.rest(t_s, GOAL)
    a.notes[a.attack] = pid = _newer(a, 43)
    a.to_world(msg.PlanReport(pid, plan, t_s, 0.0, 1, plan.digest()))


def _endless(t0: float, q: Any) -> Plan:
    """Issue 25's plan: at rest at ``q``, rotating and breathing in place for 72,682 s over
    4096 segments (back where it was, at rest, every 4): in the wire's limits."""
    seg, n = 72682.0 / 4096, 4096
    acc = np.zeros((n, 4))
    acc[0::4, 3] = acc[3::4, 3] = 1e-6
    acc[1::4, 3] = acc[2::4, 3] = -1e-6
    return Plan.from_controls(t0, q, np.zeros(4), [seg] * n, acc)


def endless_first(a: Insider) -> None:
    """The issue's relay: a ``first`` plan, no base, under a newer id of robot 4's, sent by
    robot 1 (its bounds are the first check it fails)."""
    k, _ = _now(a)
    plan = _endless(0.0, SMALL.shape.start)
    body = msg.PlanMsg(_newer(a, 44, author=4), plan.digest(), None, 0.0, plan.cost(), "first",
                       plan, k)
    a.relay(msg.PLAN, body.to_body())
    a.notes[a.attack] = body.id


def as_robot4(a: Insider) -> None:
    """The team's own plan under a newer id of robot 4's, in robot 1's own signed relay."""
    _, t_s = _now(a)
    assert a.watch.plan is not None
    _plan(a, a.watch.plan, _newer(a, 46, author=4), t_s)


def fake_estop(a: Insider) -> None:
    """An e-stop of the team's plan, which nothing blocks: brake from a few ticks on."""
    _, t_s = _now(a)
    assert a.watch.plan is not None
    stop = emergency_stop(a.watch.plan, t_s, SMALL.shape.a_max)
    pid = _newer(a, 45)
    body = msg.PlanMsg(pid, stop.digest(), a.watch.plan_id, t_s, stop.cost(), "estop", stop,
                       a.watch.tick())
    a.relay(msg.PLAN, body.to_body())
    a.notes[a.attack] = pid


def _to_world_event(a: Insider, kind: str, **fields: Any) -> None:
    """An event of robot 1's to the world, marked ``forged`` (the world records a robot's
    events as they come: the comparison with the sim leaves these out)."""
    a.to_world(msg.Event(kind, a.watch.tick() * DT, {**fields, "forged": True}))


def sighting_of_unshown(a: Insider) -> None:
    """``obstacle_sensed`` for an obstacle that does not exist and for a known one (which
    nobody learns: every robot knows it)."""
    for obstacle in (FAKE_OBSTACLE, 1):
        _to_world_event(a, EventKind.OBSTACLE_SENSED, obstacle=obstacle, relayed=True)


def reports_of_next_commits(a: Insider) -> None:
    """Plan reports 'rest at the goal' under the ids the other robots commit next."""
    _, t_s = _now(a)
    plan = Plan.rest(t_s, GOAL)
    for by in range(1, 4):
        for author in (0, 2, 3, 4):
            a.to_world(msg.PlanReport(_newer(a, by, author=author), plan, t_s, 0.0, 1,
                                      plan.digest()))


def rewires_of_live(a: Insider) -> None:
    """Rewire events: robots 3 and 4 are gone (they are not)."""
    for gone in (3, 4):
        _to_world_event(a, EventKind.REWIRE, robot=gone, cause="delete", seen_at=0.0,
                        done_at=0.0, latency=0.0, new=[0, 2])
    _to_world_event(a, EventKind.TOKEN_PASSED, epoch=MAX_COUNT // 4, round=1, to=3)


def huge_events(a: Insider) -> None:
    """Events of ~45 KB each (every field a list of long strings)."""
    fields = {f"f{i}": ["x" * 120] * 16 for i in range(20)}  # (each string at most 128)
    for _ in range(HUGE_EVENTS):
        _to_world_event(a, "note", **fields)


HUGE_EVENTS = 5


def winner_epoch(epoch: int) -> Any:
    def send(a: Insider) -> None:
        k, _ = _now(a)
        rnd = int(round(k * DT / SMALL.planner.round))
        a.relay(msg.WINNER, {"epoch": epoch, "round": rnd, "winner": INSIDER})
    return send


# ------------------------------------------------------------------------------ the list

SMALL_ATTACKS = [  # (their defences are on main)
    Attack("outsider: plan, tick and stop without credentials", "outsider", 100, outsider, {}),
    Attack("the world's tick on robot 1's keys", "as the world", 110, world_tick,
           {"wrong_sender": 2, "unknown_kind": 1}, world={"wrong_sender": 1}),
    Attack("winner with epoch 2^53 + 1", "insider", 120, winner_epoch(MAX_COUNT + 1),
           {"bad_field": 1}),
    Attack("winner with epoch 2^64 - 1", "insider", 130, winner_epoch(2**64 - 1),
           {"bad_field": 1}),
    Attack("own plan resting on a known obstacle", "insider", 140, plan_on_obstacle, {None: 1}),
    Attack("own plan that is not C1 (rest at the goal)", "insider", 150, plan_not_c1, {None: 1}),
    Attack("own plan with id [2^53, 2^53, 1]", "insider", 160, huge_id, {None: 1}),
    Attack("bids that win every round", "insider", 170, winning_bids, {None: 1}),
    Attack("failure of a live robot", "insider", 190, failure_of_live, {None: 1}),
    Attack("state with seq 2^62 under robot 1's incarnation", "insider", 200, state_seq,
           {None: 1}),
    Attack("robot 2's plan through robot 1's relay key", "as robot 2", 210, as_robot2,
           {"bad_signature": 1}),
    Attack("plan report 'rest at the goal' to the world", "insider", 250, report_rest_at_goal,
           {}),
    # issue 25: what robot 1's keys may say, and what nobody acts on
    Attack("a first plan of 72,682 s over 4096 segments, robot 4's id", "insider", 260,
           endless_first, {"plan_bounds": 1}),
    Attack("the team's plan under robot 4's id, in robot 1's relay", "insider", 270,
           as_robot4, {"not_author": 1}),
    Attack("an e-stop of a plan nothing blocks", "insider", 280, fake_estop, {None: 1}),
    Attack("obstacle_sensed of an obstacle nobody was shown", "insider", 290,
           sighting_of_unshown, {}),
    Attack("plan reports under the ids of the others' next commits", "insider", 300,
           reports_of_next_commits, {}),
    Attack("rewires of two live robots, the token passed to robot 3", "insider", 310,
           rewires_of_live, {}),
    Attack("events of 45 KB", "insider", 320, huge_events, {}, world={"too_large": HUGE_EVENTS}),
]
# The token's epoch at the top of its range matters when the token must be regenerated and the
# e-stop for the unknown wall committed: a run of ``configs/estop.toml`` with the token holder
# SIGKILLed at 12 s (the run is cut at PENDING_LIMIT s of mission time). With it, the attacks
# that matter where a real unknown obstacle is learnt by relay: the fake O_new is refused
# (bad_attestation) while the wall's attested O_new goes round. An attack whose defence is not
# on main is a strict xfail naming the defence, so that it fails the moment it works: then
# remove the mark.
KILL_AT = 12.0
PENDING_LIMIT = 60.0
PENDING_ATTACKS = [
    Attack("O_new circle over the goal", "insider", 110, obstacle_over_goal,
           {"bad_attestation": 1}),
    Attack("winner with epoch 2^53 (the top of the range), then the holder leaves", "insider",
           150, winner_epoch(MAX_COUNT), {None: 1}),
    # A flood of plan relays on robot 1's own key empties robot 1's plan bucket at its
    # neighbours: robot 1's own plan relays of that moment are dropped too (the plans robot 1
    # forwards reach them the other way round), its bids and winners are not (a bucket per
    # relayed kind). In the middle of a round (tick 70), well before the kill, so that robot
    # 1's neighbours are still robots 0 and 2.
    Attack("a flood of junk relays", "insider", 70, flood, {None: FLOOD}),
]


# ------------------------------------------------------------------------------ the runs


@dataclasses.dataclass
class Attacked:
    run: Run
    seen: dict[str, Any]
    attacks: list[Attack]
    sim: dict[str, Any]
    sim_metrics: Path
    killed: int | None = None


def _sim(tmp: Path, scen: Scenario) -> tuple[dict[str, Any], Path, Script]:
    """The in-process sim (the baseline) and what it decided, as the attacker's script."""
    sim = Simulation(scen)
    summary = sim.run()
    path = tmp / "sim.csv"
    write_metrics(path, sim.rows)
    t_commit = {tuple(e["plan"]): e["t"] for e in summary["events"]
                if e["kind"] == EventKind.PLAN_COMMITTED}
    plans = [(t_commit.get(tuple(p.id), p.t_switch), PlanId(*p.id), p.plan)
             for p in sim.plans]
    winners = [(e["t"], msg.Winner(e["epoch"], e["round"], e["winner"]))
               for e in summary["events"] if e["kind"] == EventKind.ROUND]
    return summary, path, Script(sorted(plans, key=lambda x: x[0]), winners)


def _runner(tmp: Path) -> Any:
    r = Runner(tmp)
    yield r
    left = r.leftovers()
    for p in left:
        p.kill()
    assert not left, f"processes of the run left behind: {left}"


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Any:
    tmp = tmp_path_factory.mktemp("hostile")
    sim, metrics, script = _sim(tmp, SMALL)
    for runner in _runner(tmp):
        run, seen = attacked_run(runner, SMALL_ATTACKS, script)
        yield Attacked(run, seen, SMALL_ATTACKS, sim, metrics)


@pytest.fixture(scope="module")
def pending(tmp_path_factory: pytest.TempPathFactory) -> Any:
    tmp = tmp_path_factory.mktemp("hostile-pending")
    scen = dataclasses.replace(load(ESTOP), time_limit=PENDING_LIMIT)
    killed = _holder_at(scen, KILL_AT)
    sim, metrics, script = _sim(tmp, dataclasses.replace(scen, faults=(Fault(KILL_AT, killed),)))
    for runner in _runner(tmp):
        run, seen = attacked_run(runner, PENDING_ATTACKS, script, "--kill",
                                 f"{killed}@{KILL_AT}", "--time-limit", str(PENDING_LIMIT),
                                 config=ESTOP)
        yield Attacked(run, seen, PENDING_ATTACKS, sim, metrics, killed=killed)


def _holder_at(scen: Scenario, t: float) -> int:
    """Who holds the token at ``t`` in the sim of ``scen`` without faults."""
    events = Simulation(scen).run()["events"]
    winners = [e["winner"] for e in events if e["kind"] == EventKind.ROUND and e["t"] <= t]
    return winners[-1] if winners else token_holder(scen.seed, ROSTER)


RUNS = ["small", "pending"]


@pytest.fixture(params=RUNS)
def attacked(request: pytest.FixtureRequest) -> Attacked:
    return request.getfixturevalue(request.param)


# ------------------------------------------------------------------------------ the tests


def test_nobody_crashed(attacked: Attacked) -> None:
    """Every process ended as a run ends (0; the world and the launcher 1 for a mission that
    missed its goal: the outcome's test says so), none by a signal but the one killed."""
    run = attacked.run
    assert run.rc in (0, 1), run.stderr[-3000:]
    codes = run.summary["processes"]["exit_codes"]
    killed = None if attacked.killed is None else f"robot{attacked.killed}"
    robots = [f"robot{r}" for r in ROSTER if f"robot{r}" != killed]
    assert {p: c for p, c in codes.items() if p != killed} == {
        "world": run.rc, **dict.fromkeys(robots, 0)}, codes
    for r in ROSTER:  # no handler raised (a bug caught and counted is still a bug)
        assert "handler_error" not in (run.summary["drops"].get(str(r)) or {}), r
    assert "Traceback" not in run.stderr
    assert set(attacked.seen["sent"]) == {a.name for a in attacked.attacks}


def test_the_outcome_is_the_baseline(attacked: Attacked) -> None:
    """The same mission as the in-process sim's (with the same kill): every commit, its author
    and cost, every robot every tick (the pending run is cut at PENDING_LIMIT s: there it
    misses the goal as the sim does, by the time limit)."""
    if attacked.sim["reached_goal"]:
        attacked.run.ok()
    else:
        s = attacked.run.summary
        assert attacked.run.rc == 1 and s["end_reason"] == "time_limit", attacked.run.stderr[-3000:]
        assert s["collisions"] == 0 and s["min_clearance"] > 0
    s = attacked.run.summary  # (the events robot 1's keys made up are recorded as they came)
    honest = [e for e in s["events"] if not e.get("forged")]
    run = dataclasses.replace(attacked.run, summary={**s, "events": honest})
    assert_same_as_sim(run, attacked.sim, attacked.sim_metrics)


def _counted(attacks: list[Attack], where: str) -> dict[str | None, int]:
    total: dict[str | None, int] = {}
    for a in attacks:
        for reason, n in (a.counted if where == "robots" else a.world).items():
            total[reason] = total.get(reason, 0) + n
    return total


def _rejected(t: Attacked, r: int) -> dict[str, int]:
    """What robot ``r`` dropped (by reason) and refused (by why; the receipt checks)."""
    refused = t.run.report(r)["stats"].get("refused") or {}
    return {**(t.run.summary["drops"].get(str(r)) or {}),
            **{f"refused {w}": n for w, n in refused.items()}}


def _matches(got: dict[str, int], want: dict[str | None, int]) -> bool:
    """``got`` holds ``want``'s named reasons, and at least as many drops in all (a bid bundle
    told to one neighbour is refused there, a plan refused by its receipt may be refused again
    when it comes back the other way round)."""
    named = all(got.get(r, 0) >= n for r, n in want.items() if r is not None)
    return named and sum(got.values()) >= sum(want.values())


# (the small run only: in the pending run robot 1's neighbours change at the kill, and a
# refusal repeated as the ring rewires makes ">= what the attacks declare" pass or not by
# chance; each attack's own test checks its count there)
@pytest.mark.parametrize("attacked", ["small"], indirect=True)
def test_every_rejection_is_counted_by_the_receivers_only(attacked: Attacked) -> None:
    """Robot 1's two neighbours count each bad message of robot 1's, dropped (by reason) or
    refused by their receipt checks (by why); nobody else drops anything (a bad relay is not
    forwarded); the world counts what was sent to it."""
    s = attacked.run.summary
    for r in ROSTER:
        got = s["drops"].get(str(r)) or {}
        if r == attacked.killed:  # (its report died with it: SIGKILL)
            continue
        if r in NEIGHBOURS:
            assert _matches(_rejected(attacked, r), _counted(attacked.attacks, "robots")), (r, got)
        else:
            assert got == {}, (r, got)  # (a refusal of a valid relay may happen anywhere)
    assert _matches(s["world_drops"], _counted(attacked.attacks, "world")), s["world_drops"]


def test_each_rejection_is_logged_once_with_its_reason(attacked: Attacked) -> None:
    for r in NEIGHBOURS:
        log = (attacked.run.run_dir / f"agent-{r}.log").read_text()
        reasons = {x for a in attacked.attacks for x in a.counted if x is not None}
        for reason in reasons:
            assert reason in log, (r, reason)
        assert log.count("\n") < FLOOD / 10, "the flood is logged line by line"


# ------------------------------------------------------------------------ attack by attack


def _plan_ids(s: dict[str, Any]) -> set[tuple[int, ...]]:
    return {tuple(p["id"]) for p in s["plans"]}


def _not_adopted(t: Attacked, a: Attack) -> None:
    pid = tuple(t.seen["notes"][a.name])
    assert pid not in _plan_ids(t.run.summary)
    for r in ROSTER:
        if r != t.killed:
            assert tuple(t.run.report(r)["plan"]) != pid


def _rounds(events: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
    return sorted((e["t"], e["round"], e["winner"]) for e in events
                  if e["kind"] == EventKind.ROUND)


def _effect(t: Attacked, a: Attack) -> None:
    """The attack's own effect is absent."""
    s, sim = t.run.summary, t.sim
    drops = {r: s["drops"].get(str(r)) or {} for r in ROSTER}
    stats = {r: t.run.report(r)["stats"] for r in ROSTER if r != t.killed}
    for reason, n in a.counted.items():  # counted by robot 1's neighbours (alive at the end)
        for r in (r for r in NEIGHBOURS if r != t.killed):
            got = _rejected(t, r)
            assert (got.get(reason, 0) if reason else sum(got.values())) >= n, (r, got)
    match a.send:
        case f if f is outsider:
            assert t.seen["notes"]["outsider linked"] == []
        case f if f is world_tick:
            assert (s["world_drops_by_robot"].get(str(INSIDER)) or {}).get("wrong_sender", 0) >= 1
            assert all(st["skipped_ticks"] == 0 for st in stats.values())
            assert all(st["ticks"] == stats[INSIDER]["ticks"] for st in stats.values())
        case f if f in (plan_on_obstacle, plan_not_c1, huge_id, as_robot2):
            _not_adopted(t, a)
            assert all(p["id"][0] < MAX_COUNT for p in s["plans"])
        case f if f is winning_bids:
            assert _rounds(s["events"]) == _rounds(sim["events"])
        case f if f is failure_of_live:  # nobody failed but the robot killed
            gone = set() if t.killed is None else {t.killed}
            assert {x["robot"] for x in s["failures"]} == gone
            assert s["robots_alive"] == len(ROSTER) - len(gone)
            assert all(set(t.run.report(r)["failed"]) <= gone for r in stats), [
                t.run.report(r)["failed"] for r in stats]
        case f if f is obstacle_over_goal:
            learnt = [e for e in s["events"] if e["kind"] == EventKind.OBSTACLE_LEARNT]
            assert not [e for e in learnt if FAKE_OBSTACLE in e["obstacles"]], learnt
        case f if f is state_seq:
            assert all(st["nb_timeouts"] == 0 for st in stats.values())
        case f if f is flood:  # not forwarded: the robots behind the neighbours saw none
            assert all(sum(drops[r].values()) < FLOOD / 2 for r in (3, 4)), drops
        case f if f in (endless_first, as_robot4, fake_estop):
            _not_adopted(t, a)
            if f is fake_estop:  # (refused by the receipt's authority check, by every robot)
                assert all(st["refused"].get("unblocked", 0) >= 1 for st in stats.values())
            assert not [e for e in s["events"] if e["kind"] == EventKind.ESTOP
                        and e.get("robot_from") != INSIDER and e["t"] > a.at * DT]
        case f if f is sighting_of_unshown:  # no tick waits for it
            assert not [e for e in s["events"] if e["kind"] == EventKind.OBSTACLE_GATE_TIMEOUT]
            assert s["mission_time"] == pytest.approx(sim["mission_time"])
        case f if f is reports_of_next_commits:  # the referee judges the authors' plans
            commits = sorted((e["plan"], e["cost"]) for e in sim["events"]
                             if e["kind"] == EventKind.PLAN_COMMITTED)
            assert [(p["id"], p["cost"]) for p in s["plans"]] == commits
            assert s["min_clearance"] == pytest.approx(sim["min_clearance"])
        case f if f is rewires_of_live:
            assert s["failures"] == [] and s["robots_alive"] == len(ROSTER)
        case f if f is huge_events:
            assert (s["world_drops_by_robot"].get(str(INSIDER)) or {}).get(
                "too_large", 0) >= HUGE_EVENTS
        case f if f is report_rest_at_goal:
            assert s["mission_time"] == pytest.approx(sim["mission_time"])
            goal = [e["t"] for e in s["events"] if e["kind"] == EventKind.GOAL_REACHED]
            assert goal == [e["t"] for e in sim["events"] if e["kind"] == EventKind.GOAL_REACHED]
            doubted = [e for e in s["events"] if e["kind"] == EventKind.PLAN_UNFOLLOWED]
            assert [e["plan"] for e in doubted] == [list(t.seen["notes"][a.name])], doubted
        case _:  # the token's epoch
            assert all(p["id"][0] < MAX_COUNT for p in s["plans"])
            epochs = [e["epoch"] for e in s["events"] if "epoch" in e]
            assert epochs and max(epochs) < MAX_COUNT // 2, sorted(set(epochs))[-3:]


def _cases(run: str, attacks: list[Attack]) -> list[Any]:
    return [pytest.param(run, a, id=a.name, marks=[] if a.defence is None else [
        pytest.mark.xfail(strict=True, reason=f"defence: {a.defence}")]) for a in attacks]


@pytest.mark.parametrize(("run", "attack"), _cases("small", SMALL_ATTACKS)
                         + _cases("pending", PENDING_ATTACKS))
def test_attack(request: pytest.FixtureRequest, run: str, attack: Attack) -> None:
    _effect(request.getfixturevalue(run), attack)
