"""A lockstep run keeps searching as the sim does, when the first plan's budget ran out."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from core.model.config import load
from core.wire.events import EventKind
from ringfence.sim import Simulation
from tests.helpers import ROOT
from tests.helpers.runs import Runner

SMALL_TOML = (ROOT / "configs" / "small.toml").read_text()


def test_a_run_keeps_searching_as_the_sim_does(runner: Runner, tmp_path: Path) -> None:
    """Real processes: the holder's budget runs out, the world does not stop on ``no_plan``,
    starts the clock on ``hold`` and the team's rounds find the first plan: the same commits,
    by the same robots, as the sim's (the default budget stays deterministic)."""
    cfg = tmp_path / "tiny_budget.toml"
    cfg.write_text(SMALL_TOML.replace("first_plan_budget = 3000", "first_plan_budget = 10"))
    run = runner.run("--time-limit", "3", config=cfg)
    assert run.rc == 1 and run.summary["end_reason"] == "time_limit", run.stderr[-2000:]
    sim = Simulation(dataclasses.replace(load(str(cfg)), time_limit=3.0)).run()
    commits = [(e["plan"], e["cost"], e["t_switch"], e["reason"]) for e in sim["events"]
               if e["kind"] == EventKind.PLAN_COMMITTED]
    assert [c[3] for c in commits][:2] == ["hold", "first"]
    assert [(p["id"], p["cost"], p["t_switch"]) for p in run.summary["plans"]] == [
        c[:3] for c in commits]
    assert run.summary["no_plan"] is False and run.summary["plan_cost"] == commits[-1][1]

