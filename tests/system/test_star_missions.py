"""The star-shape missions: the Fourier star of configs/star.toml deforming through its gap, in
process and as a distributed run equal to the sim."""

from __future__ import annotations

import numpy as np
import pytest

from core.model.config import load
from core.model.mission import with_robots
from ringfence.sim import Simulation
from tests.helpers.runs import ROOT, Runner

STAR_CONFIG = ROOT / "configs" / "star.toml"


def test_star_mission_deforms_through_the_gap_in_process() -> None:
    scen = load(STAR_CONFIG)
    sc = scen.shape
    assert sc.shape.n_c >= 6
    sim = Simulation(scen)
    s = sim.run()
    assert s["reached_goal"] and s["collisions"] == 0 and s["min_clearance"] > 0
    # the start shape does not fit through the gap (x = 50, y = 40) at any heading ...
    nc = sc.shape.n_c
    at_gap = np.array([[*sc.start[:nc], 50.0, 40.0, th] for th in np.linspace(-1.5, 1.5, 13)])
    assert np.all(sim.truth.checker.collides(at_gap))
    # ... the flown one did: its q_C when the centre crossed the wall is another shape
    t = np.linspace(sim.plan.t0, sim.plan.tf, 4001)
    q = sim.plan.state(t)[0]
    crossing = q[np.argmin(np.abs(q[:, nc] - 50.0))]
    assert abs(crossing[nc + 1] - 40.0) < 7.5
    assert np.linalg.norm(crossing[:nc] - sc.start[:nc]) > 0.5
    assert not bool(sim.truth.checker.collides(crossing))


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_star_mission_as_a_distributed_run_equals_the_sim(runner: Runner) -> None:
    """``ringfence run`` in lockstep, three robot processes over Zenoh: the goal, no collision,
    and the in-process simulation's mission time and plan cost."""
    run = runner.run("--robots", "3", "--viewer", "none", config=STAR_CONFIG)
    run.ok()
    run.no_timeouts()
    assert len(run.summary["processes"]["robots"]) == 3
    sim = Simulation(with_robots(load(STAR_CONFIG), 3)).run()
    for key in ("mission_time", "plan_cost", "min_clearance"):
        assert run.summary[key] == pytest.approx(sim[key], abs=1e-9), key

