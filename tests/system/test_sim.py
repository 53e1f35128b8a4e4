"""``ringfence sim``: the in-process mission end to end (the CLI as a user runs it)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from core.model.config import Fault, load, parse
from core.model.mission import token_holder
from core.team.protocol import next_epoch
from core.wire.events import EventKind
from ringfence.output import read_metrics
from ringfence.sim import Simulation


def _sim_cli(tmp_path, config: str, *extra: str) -> tuple[int, dict, list[dict], str]:
    summary, metrics = tmp_path / "summary.json", tmp_path / "metrics.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "ringfence.cli", "sim", config, "--summary-json", str(summary),
         "--metrics", str(metrics), "--quiet", *extra],
        capture_output=True, text=True, timeout=600)
    data = json.loads(summary.read_text()) if summary.exists() else {}
    rows = read_metrics(metrics) if metrics.exists() else []
    return proc.returncode, data, rows, proc.stderr


def test_paper_mission_reaches_goal_without_collision(tmp_path):
    rc, s, rows, err = _sim_cli(tmp_path, "configs/paper.toml")
    assert rc == 0, err
    assert s["reached_goal"] is True
    assert s["collisions"] == 0 and s["min_clearance"] > 0
    assert s["plan_cost"] >= s["lower_bound"] > 0
    assert s["improvements"] >= 1  # the anytime rounds shortened the committed plan
    assert set(s["robots"]) == {"0", "1", "3", "4"}  # robot 2 fails at 40 s (Fig. 4(b))
    for r in s["robots"].values():
        assert abs(r["e_drho"]) < 0.5 and abs(r["e_phi"]) < 1.0  # noisy, but on the boundary
    # metrics: one row per live robot per tick, clearance column equals the referee's minimum
    ticks, fail = round(s["mission_time"] / 0.05), round(40.0 / 0.05)  # ticks 0 .. t − dt
    assert len(rows) == 5 * fail + 4 * (ticks - fail)
    assert min(r["clearance"] for r in rows) == pytest.approx(s["min_clearance"], rel=1e-4)


def test_mission_with_a_robot_failure_still_reaches_goal(tmp_path):
    with open("configs/paper.toml", "rb") as f:
        data = tomllib.load(f)
    data["faults"] = [{"at": 20.0, "kill": 2}]
    data["noise"] = {"mean_error": 0.0, "max_error": 0.0}
    scen = parse(data, "fault")
    sim = Simulation(scen, seed=3, team=False)
    s = sim.run(settle=30.0)
    assert s["reached_goal"] and s["collisions"] == 0
    assert s["robots_alive"] == 4 and "2" not in s["robots"]
    assert any(e["kind"] == EventKind.ROBOT_FAILED and e["robot"] == 2 for e in s["events"])
    # the survivors re-spread uniformly: 2π/4 gaps, |e_φ| small after settling
    assert max(abs(r["e_phi"]) for r in s["robots"].values()) < 0.02
    assert max(abs(r["e_drho"]) for r in s["robots"].values()) < 0.02


def test_bad_config_is_reported_with_file_and_field(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(open("configs/paper.toml").read().replace("robots = 5", "robots = 2"))
    rc, _, _, err = _sim_cli(tmp_path, str(bad))
    assert rc == 2
    assert "bad.toml" in err and "team.robots" in err and "at least 3" in err


def test_same_seed_same_outcome():
    with open("configs/paper.toml", "rb") as f:
        data = tomllib.load(f)
    # the open field (no start fence) keeps this quick
    data["world"]["obstacles"] = data["world"]["obstacles"][3:]
    scen = parse(data, "open")
    a = Simulation(scen, seed=4, team=False).run()
    b = Simulation(scen, seed=4, team=False).run()
    assert a["plan_cost"] == b["plan_cost"] and a["mission_time"] == b["mission_time"]
    np.testing.assert_allclose([r["e_phi"] for r in a["robots"].values()],
                               [r["e_phi"] for r in b["robots"].values()])


def test_the_sim_senses_unknown_obstacles_and_brakes_for_them():
    """The sim's robots know only the known obstacles: the unknown wall is sensed, relayed,
    braked for (an e-stop) and planned around, as in a distributed run."""
    s = Simulation(load("configs/estop.toml")).run()
    assert s["reached_goal"] and s["collisions"] == 0
    sensed = [e for e in s["events"] if e["kind"] == EventKind.OBSTACLE_SENSED]
    learnt = [e for e in s["events"] if e["kind"] == EventKind.OBSTACLE_LEARNT]
    assert sensed and learnt  # by some robots in range, by the others as O_new
    # one e-stop per robot that sensed the wall in its first tick (robots abreast of a plan
    # that meets it head-on sense it together: each commits its own, docs/protocol.md)
    stops = [e for e in s["events"] if e["kind"] == EventKind.ESTOP]
    t_sense = min(e["t"] for e in sensed)
    first = [e for e in sensed if e["t"] == t_sense]
    assert 1 <= s["estops"] == len(stops) <= len(first)
    assert all(e["t"] == t_sense for e in stops)
    commits = [e for e in s["events"] if e["kind"] == EventKind.PLAN_COMMITTED]
    seqs = [e["plan"][1] for e in commits]  # one token epoch; concurrent e-stops share a seq
    assert seqs == sorted(seqs) and sorted(set(seqs)) == list(range(seqs[-1] + 1))
    assert len(seqs) - len(set(seqs)) <= len(stops) - 1


def test_the_sim_regenerates_the_token_of_a_killed_holder():
    scen = load("configs/small.toml")
    first = Simulation(scen).run()
    taken = [e for e in first["events"] if e["kind"] == EventKind.TOKEN_TAKEN and e["t"] < 7.5]
    holder = taken[-1]["robot_from"] if taken else token_holder(scen.seed, list(range(5)))
    s = Simulation(dataclasses.replace(scen, faults=(Fault(7.5, holder),))).run(settle=5.0)
    assert s["reached_goal"] and s["collisions"] == 0 and s["robots_alive"] == 4
    regen = [e for e in s["events"] if e["kind"] == EventKind.TOKEN_REGENERATED]
    successor = (holder + 1) % 5
    assert [(e["robot_from"], e["epoch"], e["lost"]) for e in regen] == [
        (successor, next_epoch(0, successor, 5), holder)]
    assert s["token"]["conflicts"] == 0
