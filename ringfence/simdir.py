"""The run directory of ``ringfence sim --run-dir``: the files ``ringfence report`` reads.

``summary.json``, ``metrics.csv`` and ``plans.json`` (every committed plan, the scenario and
a bounded sample of the planner's last tree), the same names a distributed run leaves.
"""

from __future__ import annotations

import os
from pathlib import Path

from ringfence.sim import Simulation
from world.output import write_metrics, write_summary
from world.runfiles import PlanEntry, write_plans


def write_sim_dir(run_dir: str | os.PathLike, sim: Simulation, summary: dict) -> None:
    """Write the simulation's outputs into ``run_dir`` (created if missing)."""
    d = Path(run_dir)
    d.mkdir(parents=True, exist_ok=True)
    write_summary(d / "summary.json", summary)
    write_metrics(d / "metrics.csv", sim.rows)
    plans = sim.plans
    if not plans and sim.plan is not None:  # a plan handed to the simulation, not planned
        plans = [PlanEntry([0, 0, "sim"], sim.plan.t0, sim.plan, "given")]
    write_plans(d / "plans.json", sim.scen, plans, trees={"planner": sim.planner.edge_sample()})
