"""Keep searching (a first plan the budget missed is found later; an unsolvable map ends at the
time limit, said so) and the paper's CPU budget per round (``[planner] budget = "cpu"``)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from core.model.config import ConfigError, Scenario, load, parse
from core.model.trajectory import Plan
from core.planner.rounds import RoundPlanner
from core.team.clock import Lockstep, RobotConfig, VirtualTime
from core.wire.events import EventKind
from ringfence.sim import Simulation

SMALL_TOML = Path("configs/small.toml").read_text()
# a wall across the whole world between the start (x = 18) and the goal (x = 68)
WALL = "\n[[world.obstacles]]\npolygon = [[50.0, 0.0], [52.0, 0.0], [52.0, 80.0], [50.0, 80.0]]\n"
_WALLED = parse(tomllib.loads(SMALL_TOML + WALL), "walled.toml")


def _planner(scen: Scenario, **kw: object) -> Scenario:
    return dataclasses.replace(scen, planner=dataclasses.replace(scen.planner, **kw))


def test_a_first_plan_the_budget_missed_is_found_by_the_team_later() -> None:
    """first_plan_budget of 10 iterations finds nothing on the small map: the holder commits
    ``hold`` (rest at x_0), the mission clock runs, and a round's winner commits the first plan;
    the mission then reaches the goal."""
    scen = _planner(load("configs/small.toml"), first_plan_budget=10)
    sim = Simulation(scen, 3, noise=False)
    s = sim.run()
    kinds = [(e["kind"], e.get("reason")) for e in s["events"]
             if e["kind"] in (EventKind.NO_PLAN, EventKind.PLAN_COMMITTED)]
    assert kinds[:3] == [(EventKind.NO_PLAN, None), (EventKind.PLAN_COMMITTED, "hold"),
                         (EventKind.PLAN_COMMITTED, "first")]
    first = next(e for e in s["events"] if e.get("reason") == "first")
    assert first["t"] >= scen.planner.round  # found in a round of the mission, not at t = 0
    assert any(e["kind"] == EventKind.PLANNING and e["nodes"] > 0 for e in s["events"])
    assert s["reached_goal"] and not s["no_plan"] and s["collisions"] == 0
    assert s["plan_cost"] >= s["lower_bound"]


def test_an_unsolvable_map_ends_at_the_time_limit_saying_no_plan(tmp_path: Path) -> None:
    """A wall across the world: nobody gives up at t = 0; the team searches (progress events)
    until the time limit, and the command says "no plan within the time limit" (exit 1)."""
    cfg = tmp_path / "walled.toml"
    cfg.write_text(SMALL_TOML.replace("first_plan_budget = 3000", "first_plan_budget = 200")
                   .replace("time_limit = 120.0", "time_limit = 4.0") + WALL)
    summary = tmp_path / "summary.json"
    proc = subprocess.run([sys.executable, "-m", "ringfence.cli", "sim", str(cfg), "--quiet",
                           "--summary-json", str(summary)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr
    assert "no plan within the time limit" in proc.stderr
    s = json.loads(summary.read_text())
    assert s["no_plan"] is True and s["reached_goal"] is False and s["plan_cost"] is None
    assert s["mission_time"] == pytest.approx(4.0)
    searching = [e for e in s["events"] if e["kind"] == EventKind.PLANNING]
    assert {e["robot_from"] for e in searching} == set(range(5))  # every robot's tree
    assert s["collisions"] == 0




def _clock(scen: Scenario) -> tuple[Lockstep, RoundPlanner]:
    rp = RoundPlanner(scen, 4)
    rp.start(Plan.rest(0.0, scen.shape.start), "hold", 0.0, 0, 0.1)  # the persistent tree
    clock = Lockstep(scen, RobotConfig(), VirtualTime())
    return clock, rp


def test_the_cpu_budget_grows_a_tick_of_cpu_and_the_iteration_budget_a_chunk() -> None:
    scen = load("configs/small.toml")
    cpu_scen = _planner(scen, budget="cpu")
    clock, rp = _clock(cpu_scen)
    assert clock.cpu_share == pytest.approx(scen.world.dt)  # a round's CPU, tick by tick
    clock.answered(0, 0.0, 5)
    cpu = time.thread_time()
    done = clock.grow(rp)
    spent = time.thread_time() - cpu
    assert done > 5 * rp.chunk and spent >= 0.9 * clock.cpu_share  # not a chunk: the CPU
    assert clock.round_end_growth(rp) == 0  # (spent tick by tick)
    # the deterministic mode: exactly a chunk per tick, the same tree every time
    trees = []
    for _ in range(2):
        clock, rp = _clock(scen)
        assert clock.cpu_share is None
        for k in range(3):
            clock.answered(k, 0.0, 5)
            assert clock.grow(rp) == rp.chunk
        trees.append(rp.tree.segments())
    np.testing.assert_array_equal(*trees)


def test_a_bad_budget_names_the_field(tmp_path: Path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(SMALL_TOML.replace("first_plan_budget = 3000", 'budget = "seconds"'))
    with pytest.raises(ConfigError, match="planner.budget"):
        load(str(cfg))


def test_a_full_search_tree_restarts_so_the_search_goes_on() -> None:
    """A tree that reaches ``max_nodes`` restarts within its growth (issue 22, item 3): it is
    re-rooted at the same root on the next stream of its seed, so the round's whole budget is
    grown and a long search never stalls; the same restarts for the same seed."""
    scen = _planner(_WALLED, max_nodes=60, iterations_per_round=400)
    rp, again = RoundPlanner(scen, 4), RoundPlanner(scen, 4)
    hold = Plan.rest(0.0, scen.shape.start)
    for r in (rp, again):
        r.start(hold, "hold", 0.0, 0, 0.1)
        r.grow_rest()
    tree = rp.tree
    assert rp.left == 0 and tree.stats.iterations == 400  # the whole budget was grown
    assert tree.stats.restarts >= 1 and tree.size <= 60
    assert tree.stats.restarts == again.tree.stats.restarts
    np.testing.assert_array_equal(tree.segments(), again.tree.segments())
    rp.start(hold, "hold", 1.0, 1, 0.1)
    assert rp.left == 400 and rp.grow(10) == 10
