"""The distributed runtime for real: ``ringfence run`` starts a world process and one process per
robot, all on real Zenoh sessions over loopback; faults are real SIGKILL / SIGSTOP.

The tests run ``configs/small.toml`` (about 33 s of mission time; one adds an unknown obstacle)
in ``lockstep`` (one in ``realtime``) and check, after each run, that no process of it is left
(psutil, by run id in the command line).

Agreement with ``ringfence sim``: a lockstep run draws the same start positions and noise, its
token holder grows the same first tree, robots read their neighbours' states of the same tick,
and the world holds every tick at or after a new plan's switch time until every robot has it.
So the outcome does not depend on machine load and equals the in-process simulation's (the same
robot cores over an in-process ring): the tests assert the same mission time and plan cost
(1e-9), every metrics row, every committed plan (id, author, cost, switch time) and every event
the robots decide equal, with and without SIGKILLs (a random robot; the token holder) and over
the shipped configs (unknown obstacles sensed and braked for: ``estop.toml``, ``paper.toml``).
(Waits end by a message or a death; the wall-clock failsafes, at their defaults, fire only for
a frozen robot: the run and the sim each report the ones that fired, ``failsafes``, and the
comparison asserts there were none.)

Spacing after failures: after ``--settle 10`` s past the goal, every survivor's mean ``|e_φ|``
over the last 2 s is below 0.12 rad and its largest below 0.35 rad (the gap is 2π/(N−k), over
1.5 rad); what remains is the localization noise (3 m mean on an 8 m radius).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import psutil
import pytest
import zenoh

from core.model.config import Fault, Scenario, load
from core.model.mission import token_holder
from core.planner.planning import lower_bound
from core.team.protocol import next_epoch
from core.wire import codec as wire
from core.wire.codec import DropReason
from core.wire.events import EventKind
from core.wire.keys import RunKeys
from core.wire.messages import PLAN_MAX_BYTES
from ringfence.launcher import agent_nice
from ringfence.output import METRICS_HEADER
from ringfence.sim import Simulation
from runtime.credentials import Identity
from runtime.session import zenoh_config
from tests.helpers import DATA
from tests.helpers.compare import (
    ROSTER,
    SCEN,
    N,
    assert_no_failsafe,
    assert_rewired,
    assert_same_as_sim,
    assert_uniform,
    ring_neighbours,
    sim_of,
)
from tests.helpers.runs import CONFIG, ROOT, Runner
from tests.helpers.wire import BAD_PAYLOADS, check_keys, free_port

# an obstacle the team does not know, ~10 m off the route: sensed (20 m range), never hit
UNKNOWN_OBSTACLE = "\n[[world.obstacles]]\ncircle = [40.0, 6.0, 3.0]\nknown = false\n"

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]


# ======================================================================================
# harness
















# ======================================================================================
# tests


def test_run_reaches_goal_and_equals_sim(runner: Runner, tmp_path: Path) -> None:
    run = runner.run()
    run.ok()
    run.no_timeouts()
    s = run.summary
    sim, sim_metrics = sim_of(tmp_path)
    assert_same_as_sim(run, sim, sim_metrics)
    # outputs of a distributed run
    assert set(s["processes"]["robots"]) == {str(r) for r in ROSTER}
    assert s["processes"]["agent_nice"] == agent_nice(len(ROSTER))  # (from the team size)
    pids = [s["processes"]["world"], *s["processes"]["robots"].values()]
    assert len(set(pids)) == N + 1 and os.getpid() not in pids
    # every round's bids reached the holder in one bundle per robot, nobody waited in vain
    assert all(a["stats"]["bundle_timeouts"] == 0 for a in s["agents"].values())
    assert s["topology"] == {"kind": "ring", "socket_dir": None,  # the default: routers ...
                             "transport": "mtls+acl",  # ... over mutual TLS (test_tls.py)
                             "signed": True}  # relays signed by their origin (test_signing.py)
    assert s["drops_total"] == 0 and s["world_drops"] == {}
    kinds = Counter(e["kind"] for e in s["events"])
    assert s["undeclared_events"] == {}  # every kind a process emitted is an EventKind
    # the world watched the boundary and judged small.toml's three intruders from its truth
    # (the same as the sim: assert_same_as_sim): some are seen, some walk through a gap
    i = s["intruders"]
    assert i["detected"] >= 1 and i["breached"] >= 1 and i["undecided"] == 3 - i["detected"] - i[
        "breached"]
    assert (kinds[EventKind.INTRUDER_DETECTED], kinds[EventKind.INTRUDER_BREACHED]) == (
        i["detected"], i["breached"])
    assert s["watch"]["never_visited"] == 0 and 1.0 <= s["watch"]["worst_over_ideal"] < 3.0
    assert kinds[EventKind.PLAN_COMMITTED] == 1 + s["improvements"]
    assert kinds[EventKind.PLAN_EVERYWHERE] == kinds[EventKind.PLAN_COMMITTED]
    assert kinds[EventKind.GOAL_REACHED] == 1
    holder = token_holder(SCEN.seed, ROSTER)
    assert s["token_holder"] == holder
    # anytime improvement by the team: the same commits, by the same robots, as the sim's
    authors = [p["id"][2] for p in s["plans"]]
    assert authors == [e["author"] for e in sim["events"] if e["kind"] == EventKind.PLAN_COMMITTED]
    assert authors[0] == holder and s["improvements"] >= 1
    costs = [p["cost"] for p in s["plans"]]
    assert costs == sorted(costs, reverse=True)  # the committed cost only falls
    # (an open map: the first plan comes refined by shortcuts to within 1% of the bound, so
    # what is left to improve is small; issue 22)
    assert costs[-1] <= 1.01 * lower_bound(SCEN)
    assert s["token"]["conflicts"] == 0 and s["token"]["regenerations"] == 0
    assert s["divergence"]["effective_s"] == 0.0
    assert all(p["adopted_by"] == N and p["spread"] < 1.0 for p in s["plans"])
    # every robot heard a copy of every relay within floor(N/2) hops (RelayFlood), but for at
    # most one: a relay of the last moments, whose short-way copy was still in flight (or not
    # yet forwarded by a neighbour that stopped first) when the mission stopped
    # (no "some relay in 1 hop": a robot none of whose neighbours originated a relay hears
    # every one in 2 hops or more; with a first plan refined to near the bound few robots
    # commit, issue 22)
    for a in s["agents"].values():
        fewest = {int(h): k for h, k in a["relay_hops"]["fewest"].items()}
        assert sum(fewest.values()) > 10, fewest
        assert sum(k for h, k in fewest.items() if h > N // 2) <= 1, fewest
    final = {tuple(run.report(r)["plan"]) for r in ROSTER}
    assert final == {tuple(s["plans"][-1]["id"])}
    assert run.metrics.read_text().splitlines()[0] == ",".join(METRICS_HEADER)


def test_sigkill_random_robot_equals_sim_and_keys_stay_local(runner: Runner,
                                                            tmp_path: Path) -> None:
    rng = random.Random(20240611)
    victim = rng.randrange(N)
    t_kill = round(rng.uniform(4.0, 20.0), 2)
    run = runner.run("--kill", f"{victim}@{t_kill}", "--settle", "10")
    run.ok()
    run.no_timeouts()
    survivors = [r for r in ROSTER if r != victim]
    prev, nxt = ring_neighbours(ROSTER, victim)
    assert run.summary["robots_alive"] == N - 1
    assert_uniform(run, survivors)
    sim, sim_metrics = sim_of(tmp_path, (Fault(t_kill, victim),), settle=10.0)
    assert_same_as_sim(run, sim, sim_metrics)
    keys = RunKeys(run.summary["run_id"])
    for r in survivors:
        rep = run.report(r)
        check_keys(keys, r, {"inc": rep["incarnation"], "rewires": rep["rewires"],
                             "declared": rep["declared_keys"],
                             "nb": [r for r in rep["neighbours"] if r is not None],
                             "queried": rep["queried_keys"]}, N)
    rewired = assert_rewired(run, victim, by={prev, nxt}, within=0.5)["rewired_by"]
    assert rewired[str(prev)]["new"][1] == nxt and rewired[str(nxt)]["new"][0] == prev


def first_estop(scen: Scenario) -> float:
    """Mission time of the sim's first e-stop (the sim stepped only until then)."""
    sim = Simulation(scen)
    assert sim.plan_first()
    while not any(e["kind"] == EventKind.ESTOP for e in sim.events):
        assert sim.t < scen.time_limit and not sim.at_goal(), "no e-stop in the mission"
        sim.step()
    return next(e["t"] for e in sim.events if e["kind"] == EventKind.ESTOP)


@pytest.mark.timeout(400)
@pytest.mark.parametrize(("config", "cut"), [("estop.toml", False), ("paper.toml", True)])
def test_shipped_config_run_equals_sim(runner: Runner, tmp_path: Path, config: str,
                                       cut: bool) -> None:
    """Unknown obstacles sensed, relayed and braked for (an e-stop), then planned around: a
    lockstep run and the sim decide the same (paper.toml: cut three rounds after the sim's
    first e-stop, so the run is short and the e-stop in)."""
    path = ROOT / "configs" / config
    scen = load(path)
    limit = None
    if cut:
        limit = round(first_estop(scen) + 3 * scen.planner.round, 6)
        scen = dataclasses.replace(scen, time_limit=limit)
    run = runner.run(*(["--time-limit", str(limit)] if limit else []), config=path,
                     timeout=350)
    assert run.rc == (0 if limit is None else 1), run.stderr[-3000:]
    if limit is not None:  # a mission that fails (its time limit) exits 1, saying why
        assert not run.summary["reached_goal"]
        assert run.summary["end_reason"] == "time_limit"
    run.no_timeouts()
    sim, sim_metrics = sim_of(tmp_path, scen=scen)
    assert_same_as_sim(run, sim, sim_metrics)
    assert sim["reached_goal"] == (limit is None)
    sensed = [e["t"] for e in sim["events"] if e["kind"] == EventKind.OBSTACLE_SENSED]
    stops = [e["t"] for e in sim["events"] if e["kind"] == EventKind.ESTOP]
    # one e-stop, or one per robot that sensed the obstacle in the same tick (abreast)
    assert stops and len(set(stops)) == 1 and sim["estops"] <= sensed.count(stops[0])


BOUNDARY = DATA / "boundary.toml"  # the wall first sensed on a round's boundary tick
BOUNDARY_LIMIT = 12.0  # s: the e-stop (t = 9 s) and the rounds after it


@pytest.mark.timeout(300)
@pytest.mark.parametrize("kill", [None, 1])
def test_sensing_on_a_round_boundary_run_equals_sim(runner: Runner, tmp_path: Path,
                                                    kill: int | None) -> None:
    """The wall is sensed on a round-boundary tick and the e-stop goes out during it (with a
    robot killed at that tick, or not): whether another robot learns them before or after it
    ends its round no longer depends on timing (relays tagged with their tick, the world's
    obstacle and plan gates), so the run decides as the sim."""
    scen = dataclasses.replace(load(BOUNDARY), time_limit=BOUNDARY_LIMIT)
    t_sense = 9.0
    assert (t_sense / scen.planner.round).is_integer()
    faults = () if kill is None else (Fault(t_sense, kill),)
    args = ["--time-limit", str(BOUNDARY_LIMIT)]
    run = runner.run(*args, *(["--kill", f"{kill}@{t_sense}"] if faults else []),
                     config=BOUNDARY, timeout=250)
    assert run.rc == 1, run.stderr[-3000:]  # (the time limit)
    run.no_timeouts()
    sim, sim_metrics = sim_of(tmp_path, faults, scen=scen)
    assert_same_as_sim(run, sim, sim_metrics)
    sensed = [e for e in sim["events"] if e["kind"] == EventKind.OBSTACLE_SENSED]
    learnt = [e for e in sim["events"] if e["kind"] == EventKind.OBSTACLE_LEARNT]
    assert [e["t"] for e in sensed] == [t_sense] and sim["estops"] == 1
    assert len(learnt) == scen.team.robots - 1 - len(faults)  # every other live robot
    assert all(e["t"] == t_sense for e in learnt)  # before the next tick, after their rounds'
    rounds = [e for e in run.summary["events"]
              if e["kind"] == EventKind.ROUND and e["t"] == t_sense]
    assert rounds  # the boundary tick ended a round


def test_sigkill_token_holder_and_sensing(runner: Runner, tmp_path: Path) -> None:
    """The holder dies; an unknown obstacle ~10 m off the route is sensed and relayed."""
    config = tmp_path / "small_unknown.toml"
    config.write_text(CONFIG.read_text() + UNKNOWN_OBSTACLE)
    run = runner.run("--kill", "holder@7.5", "--settle", "10", config=config)
    run.ok()
    (killed,) = [f for f in run.summary["failures"] if f["kind"] == "kill"]
    holder = killed["robot"]
    passes = [e for e in run.summary["events"]
              if e["kind"] == EventKind.TOKEN_TAKEN and e["t"] < 7.5]
    assert holder == (passes[-1]["robot_from"] if passes else token_holder(SCEN.seed, ROSTER))
    survivors = [r for r in ROSTER if r != holder]
    assert_rewired(run, holder, by=set(ring_neighbours(ROSTER, holder)), within=0.5)
    assert_uniform(run, survivors)
    # its successor on the ring regenerates the token, once, in a new epoch of its own
    regen = [e for e in run.summary["events"] if e["kind"] == EventKind.TOKEN_REGENERATED]
    successor = ring_neighbours(ROSTER, holder)[1]
    epoch = next_epoch(0, successor, N)
    assert [(e["robot_from"], e["epoch"], e["lost"]) for e in regen] == [
        (successor, epoch, holder)]
    assert run.summary["token"]["conflicts"] == 0
    assert all(run.report(r)["token"]["epoch"] == epoch for r in survivors)
    sensed = [e for e in run.summary["events"] if e["kind"] == EventKind.OBSTACLE_SENSED]
    assert sensed and all(e["obstacle"] == 2 for e in sensed)
    for r in survivors:  # sensed it, or got it relayed as O_new
        st = run.summary["agents"][str(r)]["stats"]
        assert st["obstacles_sensed"] + st["obstacles_learnt"] >= 1, (r, st)
    # and the sim of the same kill decides the same: plans, token, regeneration, outcome
    sim, sim_metrics = sim_of(tmp_path, (Fault(7.5, holder),), settle=10.0,
                              scen=load(config))
    assert_same_as_sim(run, sim, sim_metrics)


def test_sigkill_two_adjacent_robots(runner: Runner) -> None:
    a, b = 1, 2
    run = runner.run("--kill", f"{a}@12", "--kill", f"{b}@12", "--settle", "4")
    run.ok()
    # every wait ended by a message or a death: a robot wired to the holder tells it its bids
    # straight, so its other neighbour does not wait for them (a bundle_wait each round before)
    assert_no_failsafe(run.summary, "two adjacent kills")
    survivors = [r for r in ROSTER if r not in (a, b)]
    before, after = a - 1, b + 1
    # The two signals are microseconds apart, but on a busy machine either side may first wire
    # to the other failed robot (its token outlived the first by a few ms) and then move on;
    # the failed robot itself may even rewire before it dies. What must hold: both sides of
    # the gap rewired within 0.5 s of the kills and ended up as each other's neighbours.
    recs = [f for f in run.summary["failures"] if f["robot"] in (a, b)]
    assert len(recs) == 2
    moves: dict[int, list[dict[str, Any]]] = {}
    for rec in recs:
        for who, item in rec["rewired_by"].items():
            assert 0 <= item["latency"] < 0.5 and 0 < item["rewired"] < 0.5, item
            moves.setdefault(int(who), []).append(item)
    assert {before, after} <= set(moves) <= {before, after, a, b}
    assert max(moves[before], key=lambda m: m["rewired"])["new"][1] == after
    assert max(moves[after], key=lambda m: m["rewired"])["new"][0] == before
    assert run.summary["robots_alive"] == 3
    assert_uniform(run, survivors)


def test_sigstop_detected_by_the_lease(runner: Runner) -> None:
    victim = 3
    run = runner.run("--freeze", f"{victim}@6", "--settle", "4")
    run.ok()
    rec = assert_rewired(run, victim, by=set(ring_neighbours(ROSTER, victim)), within=3.0)
    assert rec["kind"] == "freeze"
    for item in rec["rewired_by"].values():
        assert 0.3 < item["detect"] < 3.0  # the 1 s lease, not a socket close
    assert_uniform(run, [r for r in ROSTER if r != victim])
    frozen = run.summary["agents"][str(victim)]  # resumed by the launcher at the end, only
    assert frozen is None or (frozen["stop_reason"] == "terminated"
                              and frozen["stats"]["ticks"] < run.summary["ticks"] / 2)


def test_malformed_messages_are_dropped_and_counted(runner: Runner) -> None:
    run_id = runner.new_id()
    port = free_port()
    cmd, d = runner.command(run_id, "--listen", f"tls/127.0.0.1:{port}", "--settle", "6")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    keys = RunKeys(run_id)
    try:
        cred = d / "credentials"  # robot 1's identity: its keys are the ones it may put on
        deadline = time.monotonic() + 60
        while not (cred / "robot1.key").exists():
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.05)
        robot1 = Identity(ca=str(cred / "ca.pem"), cert=str(cred / "robot1.pem"),
                          key=str(cred / "robot1.key"))
        with zenoh.open(zenoh_config(listen=[], connect=[f"tls/127.0.0.1:{port}"],
                                     identity=robot1)) as z:
            expect, expect_world = inject(z, keys, str(cred / "robot1.sign.key"))
        _, err = proc.communicate(timeout=100)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    summary = json.loads((d / "summary.json").read_text())
    assert proc.returncode == 0, err[-3000:]
    assert summary["reached_goal"] and summary["collisions"] == 0
    for r in (0, 2):  # robot 1's neighbours heard everything on its keys
        assert summary["drops"][str(r)] == dict(expect), r
    for r in (1, 3, 4):  # the bad plan (signed by robot 1) went no further: read before forwarded
        assert summary["drops"][str(r)] == {}, r
    for r in ROSTER:  # ... and reached no robot's core
        rep = summary["agents"][str(r)]
        assert rep["stats"]["rejected"] == {}
        assert rep["plan"] == summary["plans"][-1]["id"]
    assert summary["world_drops_by_robot"] == {"1": dict(expect_world)}


def inject(z: zenoh.Session, keys: RunKeys,
           sign_key: str) -> tuple[Counter[str], dict[str, int]]:
    """Once every robot is up, put bad messages on robot 1's keys and world/from/1 (``z``
    holds robot 1's identity: world/to/0 is not its to put on, test_tls.py; ``sign_key`` is
    robot 1's: its bad plan is signed, so only its body is wrong)."""
    from core.wire import messages as msg
    from core.wire.relay import RelayReader, parse_state, relay_body, signed_part
    from runtime.signing import RelaySeal, load_signing_key

    deadline = time.monotonic() + 120  # start-up: a loaded machine can take long
    while time.monotonic() < deadline:
        alive = {str(r.ok.key_expr).split("/")[3] for r in
                 z.liveliness().get(f"{keys.prefix}/alive/*/*", timeout=1.0) if r.ok}
        if alive >= {str(r) for r in ROSTER}:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("the robots did not come up")
    block = zenoh.CongestionControl.BLOCK
    pubs = {name: z.declare_publisher(key, congestion_control=block)
            for name, key in (("state", keys.state(1)), ("relay", keys.relay(1)),
                              ("from1", keys.world_from(1)))}
    deadline = time.monotonic() + 5
    while not all(p.matching_status.matching for p in pubs.values()):
        assert time.monotonic() < deadline
        time.sleep(0.01)
    time.sleep(0.3)
    expect: Counter[str] = Counter()
    # the reason each is dropped for, as a robot's receive path reads robot 1's keys (the
    # typed headers name some reasons otherwise than the bare envelope decoder)
    ctx = msg.Ctx(ROSTER, msg.PlanLimits.of(SCEN.shape))
    reader = RelayReader(ROSTER, 0, ctx, max_bytes=PLAN_MAX_BYTES)
    reads = (lambda p: parse_state(1, p, 0.0, ctx, max_bytes=PLAN_MAX_BYTES),
             lambda p: reader.read(1, p))
    for _name, payload, _reason in BAD_PAYLOADS:
        pubs["state"].put(payload)
        pubs["relay"].put(payload)
        for read in reads:
            try:  # robots accept plans, so their size bound is larger than the default
                read(payload)
                raise AssertionError("a bad payload is read")
            except wire.WireError as err:
                expect[err.reason.value] += 1
    # a well-formed relay carrying a plan that breaks the limits (and its digest)
    plan_body = {"id": [99, 99, 1], "digest": "0" * 16, "base": None, "t_switch": 0.0,
                 "cost": 1.0, "reason": "improve",
                 "plan": {"v": 1, "n": 4, "m": 1, "t": np.array([0.0, 1.0]).tobytes(),
                          "q": np.zeros(4).tobytes(), "vel": np.full(4, 50.0).tobytes(),
                          "a": np.zeros(4).tobytes()}}
    signed = signed_part(1, "forged", 0, "plan", plan_body)
    sig = RelaySeal(keys.run_id, {}, load_signing_key(sign_key)).sign(signed)
    pubs["relay"].put(wire.encode("relay", relay_body(1, 0, signed, sig), sender=1, seq=10**6))
    expect[DropReason.BAD_BODY.value] += 1
    world_bad = [b"\xc1", wire.encode("cmd", {"k": 0, "w": [0.0, 0.0], "plan": None},
                                      sender=3, seq=0),
                 wire.encode("cmd", {"k": 0, "w": [1.0], "plan": None}, sender=1, seq=0),
                 wire.encode("dance", {}, sender=1, seq=0),
                 msgpack.packb({"v": 1, "k": "cmd", "s": 1, "n": 0, "b": {"w": math.inf}})]
    from world.intake import Intake

    intake = Intake(SCEN, ROSTER, 0)  # (the reason each is dropped for, as the world reads it)
    expect_world: Counter[str] = Counter()
    for payload in world_bad:
        pubs["from1"].put(payload)
        try:
            intake.receive(1, payload, k=0, t=0.0, now=0.0)
            raise AssertionError("a bad payload is read")
        except wire.WireError as err:
            expect_world[err.reason.value] += 1
    assert set(expect_world) >= {"malformed", "wrong_sender", "unknown_kind"}, expect_world
    time.sleep(0.5)
    for p in pubs.values():
        p.undeclare()
    return expect, expect_world


def test_ring_topology_with_a_mesh_option_is_refused() -> None:
    """--topology ring (one host's Unix sockets) cannot honour --multicast: said, exit 2."""
    proc = subprocess.run([sys.executable, "-m", "ringfence.cli", "run", str(CONFIG),
                           "--headless", "--topology", "ring", "--multicast"],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 2
    assert "--topology ring" in proc.stderr and "--multicast" in proc.stderr


def test_obstacle_refreshes_are_spread_over_the_robots() -> None:
    from world.sensing import SENSE_REFRESH, refresh_due

    for n in (5, SENSE_REFRESH, 30, 61):
        per_tick = [sum(refresh_due(k, r) for r in range(n)) for k in range(3 * SENSE_REFRESH)]
        assert max(per_tick) == math.ceil(n / SENSE_REFRESH)  # not all on one tick
        for r in range(n):  # and each robot's once every SENSE_REFRESH ticks
            due = [k for k in range(3 * SENSE_REFRESH) if refresh_due(k, r)]
            assert len(due) == 3 and set(np.diff(due)) == {SENSE_REFRESH}


def test_world_does_not_import_robot_code() -> None:
    code = ("import sys, world.cli, world.server, core.wire.messages; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('agent', 'ringfence')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, timeout=30)
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.parametrize("how", ["sigint", "sigterm"])
def test_interrupted_launcher_leaves_nothing(runner: Runner, how: str) -> None:
    """Ctrl-C / SIGTERM mid-mission, with one robot frozen: exit 130, every child gone."""
    run_id = runner.new_id()
    cmd, d = runner.command(run_id, "--freeze", "2@1", "--settle", "30")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            ws = d / "world.log"
            if (d / "pids.json").exists() and ws.exists() and _robot_frozen(run_id):
                break
            time.sleep(0.1)
        else:
            raise AssertionError("robot 2 never got frozen")
        proc.send_signal(signal.SIGINT if how == "sigint" else signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err[-2000:]
    summary = json.loads((d / "summary.json").read_text())
    assert not summary["reached_goal"] and summary["end_reason"] == "terminated"


def _robot_frozen(run_id: str) -> bool:
    for p in psutil.process_iter(["cmdline", "status"]):
        cmd = p.info["cmdline"] or []
        if run_id in cmd and "agent" in cmd and p.info["status"] == psutil.STATUS_STOPPED:
            return True
    return False


def test_wall_clock_limit_ends_everything(runner: Runner) -> None:
    run = runner.run("--wall-limit", "2", "--settle", "1000")
    assert run.rc == 1
    assert run.summary["end_reason"] == "wall_limit" and not run.summary["reached_goal"]


def test_realtime_clock_ticks_at_wall_speed(runner: Runner) -> None:
    run = runner.run("--clock", "realtime", "--time-limit", "4")
    s = run.summary
    assert run.rc == 1 and s["end_reason"] == "time_limit" and s["clock"] == "realtime"
    assert s["ticks"] == 80 and 0.5 < s["realtime_factor"] <= 1.05
    assert set(s["late_ticks"]) == {str(r) for r in ROSTER}
    # every robot ended its rounds (after answering their boundary ticks) and grew its tree
    # (in its window at the end of the tick period)
    stats = [a["stats"] for a in s["agents"].values()]
    rounds = s["ticks"] * SCEN.world.dt / SCEN.planner.round
    assert all(st["rounds"] >= rounds - 1 and st["iterations"] > 0 for st in stats), stats
    # and published its state every tick (in that window, not with its answer): both
    # neighbours heard it
    heard = [a["traffic"].get("rx state", 0) for a in s["agents"].values()]
    assert all(h >= 1.8 * s["ticks"] for h in heard), heard



def test_a_launcher_killed_leaves_the_worlds_record_and_its_keys_go_at_the_next_start(
        runner: Runner) -> None:
    """Issue 25: the launcher SIGKILLed mid-mission. The world survives its stdout gone
    (EPIPE), sees its parent gone and ends the mission; what it recorded was appended as it
    happened (events, metrics, plans) and its summary is written; the private keys the
    launcher could not remove go at the next start (``remove_dead_keys``)."""
    from runtime.credentials import remove_dead_keys

    run_id = runner.new_id()
    cmd, d = runner.command(run_id, "--settle", "30")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 120
        while not ((d / "metrics.csv").exists()
                   and len((d / "metrics.csv").read_text().splitlines()) > 20):
            assert time.monotonic() < deadline and proc.poll() is None, "no ticks"
            time.sleep(0.1)
        proc.kill()  # (SIGKILL: no summary, no cleanup from the launcher)
        proc.wait()
        deadline = time.monotonic() + 30
        while not (d / "world-summary.json").exists():
            assert time.monotonic() < deadline, "the world did not end on its own"
            time.sleep(0.1)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    world = json.loads((d / "world-summary.json").read_text())
    assert world["end_reason"] == "terminated"
    log = (d / "world.log").read_text()
    assert "Traceback" not in log and "BrokenPipe" not in log, log[-2000:]
    events = [json.loads(x) for x in (d / "events.jsonl").read_text().splitlines()]
    assert events and any(e["kind"] == EventKind.PLAN_COMMITTED for e in events)
    assert len((d / "plans.jsonl").read_text().splitlines()) >= 1
    assert not (d / "summary.json").exists()  # (the launcher's: it died)
    assert list((d / "credentials").glob("*.key"))  # (nobody removed them) ...
    deadline = time.monotonic() + 30
    while remove_dead_keys(d.parent, young=0.0) == [] and list(
            (d / "credentials").glob("*.key")):  # ... until every process of it is gone
        assert time.monotonic() < deadline, "the run's processes outlived it"
        time.sleep(0.2)
    assert not list((d / "credentials").glob("*.key"))
