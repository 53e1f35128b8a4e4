"""The distributed planning protocol for real (issue 4): real processes, real Zenoh, SIGKILL.

Outcomes are measured by the world (the referee): clearance of the true shape to every true
obstacle, errors of the true robot positions, which plan each robot followed at every tick
(divergence), and the robots' own events (bids, winners, tokens, e-stops) that it collects.

- ``configs/paper.toml``: the paper's map; an unknown wall blocks the first plan: sensed,
  e-stop, new plan, goal, clearance >= 0 throughout, robots on the boundary.
- ``configs/estop.toml``: a short mission whose route an unknown wall crosses; with SIGKILL of
  the token holder, of a winner the moment it is announced, and of a robot while the team is
  stopped, each mission completes and no epoch ever had two tokens.
- ``--drop-rate 0.1``: relays are lost at the sender; anti-entropy converges the team.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from core.model.config import load
from core.team.protocol import next_epoch
from core.wire.events import EventKind
from ringfence.output import read_metrics
from tests.helpers.runs import ROOT, Run, Runner

PAPER = ROOT / "configs" / "paper.toml"
ESTOP = ROOT / "configs" / "estop.toml"
SMALL = ROOT / "configs" / "small.toml"

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]


def events(run: Run, kind: str) -> list[dict[str, Any]]:
    return [e for e in run.summary["events"] if e["kind"] == kind]


def unknown_ids(config) -> set[int]:
    return {o.id for o in load(config).world.obstacles if not o.known}


def assert_one_token_per_epoch(run: Run) -> None:
    tok = run.summary["token"]
    assert tok["conflicts"] == 0, tok
    regen = [e["epoch"] for e in events(run, EventKind.TOKEN_REGENERATED)]
    assert len(regen) == len(set(regen)), regen


def assert_estop_then_new_plan(run: Run, config) -> dict[str, Any]:
    """An e-stop for a sensed unknown obstacle was committed, then a plan to the goal."""
    stops = events(run, EventKind.ESTOP)
    assert stops, "no emergency stop"
    first = stops[0]
    assert first["why"] == "obstacle_sensed" and set(first["obstacles"]) <= unknown_ids(config)
    commits = events(run, EventKind.PLAN_COMMITTED)
    estop_commits = [e for e in commits if e["reason"] == "estop"]
    assert estop_commits and estop_commits[0]["t"] == first["t"]
    after = [e for e in commits if e["reason"] == "improve" and e["t"] > first["t"]]
    assert after, "no plan after the e-stop"
    # the e-stop and the plans after it reached every robot
    plans = {tuple(p["id"]): p for p in run.summary["plans"]}
    for e in (estop_commits[0], after[0]):
        p = plans[tuple(e["plan"])]
        assert p["adopted_by"] == run.summary["robots_alive"] or p["adopted_by"] >= 3
    return first


def test_paper_mission_estop_replan_goal(runner: Runner) -> None:
    run = runner.run(config=PAPER, timeout=800)
    run.ok()
    s = run.summary
    assert s["min_clearance"] >= 0 and s["collision_ticks"] == 0
    first = assert_estop_then_new_plan(run, PAPER)
    # the unknown wall blocked the plan first committed (that is why it was stopped)
    first_plan = min(s["plans"], key=lambda p: p["id"])
    assert first_plan["id"][:2] == [0, 0] and first["collision_at"] > first["t"]
    # robots stay on the moving boundary: e_δρ bounded once they reached it
    rows = read_metrics(run.metrics)
    t = np.array([r["t"] for r in rows])
    e_drho = np.abs([r["e_drho"] for r in rows])
    assert e_drho[t > 15.0].max() < 0.5 and np.percentile(e_drho[t > 15.0], 99) < 0.25
    assert_one_token_per_epoch(run)
    assert len(s["plan_authors"]) >= 2  # improvements won by more than one robot


def test_estop_and_kill_during_the_stop(runner: Runner) -> None:
    """A robot is SIGKILLed while the team is braked (between the e-stop and the new plan)."""
    victim, t_kill = 4, 11.0
    run = runner.run("--kill", f"{victim}@{t_kill}", config=ESTOP, timeout=600)
    run.ok()
    first = assert_estop_then_new_plan(run, ESTOP)
    after = [e for e in events(run, EventKind.PLAN_COMMITTED) if e["t"] > first["t"]]
    assert first["t"] < t_kill < after[0]["t"], (first["t"], after[0]["t"])
    assert run.summary["robots_alive"] == 4
    assert_one_token_per_epoch(run)


def test_kill_the_token_holder_mid_mission(runner: Runner) -> None:
    run = runner.run("--kill", "holder@12", config=ESTOP, timeout=600)
    run.ok()
    (killed,) = [f for f in run.summary["failures"] if f["kind"] == "kill"]
    regen = events(run, EventKind.TOKEN_REGENERATED)
    assert [e["lost"] for e in regen] == [killed["robot"]]
    epoch = regen[0]["epoch"]
    assert epoch == next_epoch(0, regen[0]["robot_from"], 5)
    # planning went on in the new epoch, and nothing of epoch 0 was committed after it
    later = [e for e in events(run, EventKind.PLAN_COMMITTED) if e["t"] > regen[0]["t"]]
    assert later and all(e["plan"][0] == epoch for e in later)
    assert_one_token_per_epoch(run)


def test_kill_the_winner_when_it_is_announced(runner: Runner) -> None:
    """Robot 3 kills itself when it is announced a winner, before it commits its plan."""
    victim = 3
    run = runner.run("--kill-on-win", str(victim), config=ESTOP, timeout=600)
    run.ok()
    passes = [e for e in events(run, EventKind.TOKEN_PASSED) if e["to"] == victim]
    assert passes, "robot 3 never won a round"
    lost = [f for f in run.summary["failures"] if f["robot"] == victim]
    assert lost, "the winner did not die"
    authors = {tuple(p["id"])[2] for p in run.summary["plans"]}
    assert victim not in authors  # it died before committing anything
    regen = events(run, EventKind.TOKEN_REGENERATED)
    assert [e["lost"] for e in regen] == [victim]
    assert regen[0]["epoch"] == next_epoch(0, regen[0]["robot_from"], 5)
    assert run.summary["robots_alive"] == 4
    assert_one_token_per_epoch(run)


def test_message_loss_converges_on_one_plan(runner: Runner) -> None:
    # lost bids and bundles end their waits by the failsafes (lockstep): shorter ones here, so
    # the ~20 lost ones cost ~20 s, not ~60 (the bid wait outlasts the bundles' waits on the way)
    # (estop.toml: an e-stop and the improvements after it; on small.toml the refined first
    # plan is within 0.1% of the bound and nothing is left to improve)
    run = runner.run("--drop-rate", "0.1", "--bundle-wait", "0.5", "--bid-wait", "1.5",
                     config=ESTOP, timeout=300)
    run.ok()
    s = run.summary
    injected = sum(a["injected_drops"] for a in s["agents"].values())
    assert injected > 0
    final = {tuple(run.report(r)["plan"]) for r in range(5)}
    assert final == {tuple(max(p["id"] for p in s["plans"]))}  # one plan at the end
    div = s["divergence"]
    assert div["longest_s"] <= 1.0 and div["effective_s"] <= 3.0, div
    assert s["improvements"] >= 1
    assert_one_token_per_epoch(run)
    assert s["failsafes"]["bundle_wait"] + s["failsafes"]["bid_wait"] > 0  # (the losses' cost)


def test_frozen_holder_is_replaced_and_its_old_epoch_ignored(runner: Runner) -> None:
    """SIGSTOP of the holder: noticed at the Zenoh lease (~1 s), the token is regenerated; when
    the launcher resumes it at the end, whatever it says from its old epoch changes nothing."""
    run = runner.run("--freeze", "holder@12", config=ESTOP, timeout=600)
    run.ok()
    (frozen,) = [f for f in run.summary["failures"] if f["kind"] == "freeze"]
    regen = events(run, EventKind.TOKEN_REGENERATED)
    assert [e["lost"] for e in regen] == [frozen["robot"]]
    assert regen[0]["t"] >= 12.0
    later = [e for e in events(run, EventKind.PLAN_COMMITTED) if e["t"] > regen[0]["t"]]
    assert all(e["plan"][0] == regen[0]["epoch"] for e in later)
    assert run.summary["robots_alive"] == 4
    assert_one_token_per_epoch(run)
