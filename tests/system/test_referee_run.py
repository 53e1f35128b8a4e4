"""The referee judges from its own truth, on whole missions: the sim reaches the goal only when
the robots ring it, and a real run's world is not fooled by a robot that says it rests at the
goal."""

from __future__ import annotations

import json
import subprocess
import time

import numpy as np
import pytest
import zenoh

from core.model.config import load
from core.model.trajectory import Plan
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.events import EventKind
from core.wire.keys import RunKeys
from core.wire.messages import PlanId
from runtime.credentials import Identity
from runtime.session import zenoh_config
from tests.helpers.compare import sim_of
from tests.helpers.runs import CONFIG, ROOT, Run, Runner

SCEN = load(CONFIG)
ROSTER = list(range(SCEN.team.robots))
GOAL = np.asarray(SCEN.shape.goal, float)


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """``ringfence sim`` of small.toml: the unattacked outcome (a lockstep run equals it)."""
    return sim_of(tmp_path_factory.mktemp("sim"))[0]


def test_the_sim_reaches_the_goal_when_the_plan_does_and_the_robots_ring_it(sim: dict) -> None:
    s = sim
    g = s["goal"]
    assert s["reached_goal"] and g["reached_at"] == s["mission_time"] >= g["plan_at"]
    assert g["radial"] <= g["tolerance"] and g["gap"] <= g["max_gap"]
    assert s["plans_unfollowed"] == 0 and all(
        v["plan_collisions"] == 0 and v["plan_min_clearance"] > 0 for v in s["followed"].values())
    kinds = [e["kind"] for e in s["events"]]
    assert kinds.count(EventKind.GOAL_REACHED) == 1 and kinds.count(EventKind.PLAN_AT_GOAL) == 1


def _wait(pred, proc: subprocess.Popen, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        assert proc.poll() is None, f"the run ended before {what}"
        assert time.monotonic() < deadline, f"no {what}"
        time.sleep(0.05)


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_rest_at_the_goal_told_to_the_world_is_not_the_goal(runner: Runner, sim: dict) -> None:
    """Robot 1's credentials tell the world (``world/from/1``) that the team rests at the goal,
    once the mission runs: no ``goal_reached`` until the true robots ring the goal, the report
    is one ``plan_unfollowed``, the outcome is the unattacked one (the sim's)."""
    run_id = runner.new_id()
    cmd, d = runner.command(run_id)
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    keys = RunKeys(run_id)
    try:
        _wait(lambda: (d / "manifest.json").exists(), proc, 60, "manifest")
        endpoint = json.loads((d / "manifest.json").read_text())["world"]["listen"][0]
        cred = d / "credentials"
        robot1 = Identity(ca=str(cred / "ca.pem"), cert=str(cred / "robot1.pem"),
                          key=str(cred / "robot1.key"))
        with zenoh.open(zenoh_config(listen=[], connect=[endpoint], identity=robot1)) as z:
            ticks: list[int] = []
            z.declare_subscriber(keys.world_to(1), lambda s: ticks.append(1))
            _wait(lambda: len(ticks) > 40, proc, 90, "ticks")  # the mission runs (t ≈ 2 s)
            forged = Plan.rest(0.0, GOAL)
            body = msg.PlanReport(PlanId(2**40, 0, 1), forged, 0.0, 0.0, 0,
                                  forged.digest()).to_body()
            z.put(keys.world_from(1), wire.encode(msg.PLAN_REPORT, body, sender=1, seq=10**6),
                  congestion_control=zenoh.CongestionControl.BLOCK)
            _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    run = Run(proc.returncode, json.loads((d / "summary.json").read_text()), d, d / "out.csv",
              err)
    run.ok()
    s = run.summary
    unfollowed = [e for e in s["events"] if e["kind"] == EventKind.PLAN_UNFOLLOWED]
    assert s["plans_unfollowed"] == 1 and len(unfollowed) == 1
    assert unfollowed[0]["plan"] == [2**40, 0, 1] and unfollowed[0]["reported_by"] == [1]
    goal = next(e for e in s["events"] if e["kind"] == EventKind.GOAL_REACHED)
    assert goal["t"] == s["mission_time"] == pytest.approx(sim["mission_time"], abs=1e-9)
    assert goal["radial"] <= s["goal"]["tolerance"] and s["goal"]["plan_at"] <= goal["t"]
    assert unfollowed[0]["t"] < goal["t"] - 10  # reported at ~2 s, the goal near 30 s
    assert [p["id"] for p in s["plans"]] == [  # the forged report is none of them
        e["plan"] for e in sim["events"] if e["kind"] == EventKind.PLAN_COMMITTED]
    for key in ("collisions", "improvements", "plan_cost", "robots_alive"):
        assert s[key] == pytest.approx(sim[key]), key
    assert all(v["plan_collisions"] == 0 for v in s["followed"].values())
    assert set(s["followed"]) == {str(r) for r in ROSTER}
    kinds = {e["kind"] for e in s["events"]}  # the plan gate never waited for it
    assert EventKind.PLAN_BARRIER_TIMEOUT not in kinds and EventKind.PLAN_EVERYWHERE in kinds

