"""The world's one tick pipeline (world/tick.py) over a scripted port, without Zenoh or robots:
the order of a tick's phases, the fault path, the ends of a mission; and the one summary builder
both shells use (world/summary.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from core.model.config import load
from core.model.trajectory import Plan
from core.wire.messages import PlanId
from ringfence.sim import Simulation
from runtime.faults import HOLDER, FaultSpec
from world.answers import Divergence
from world.gate import gate_of
from world.intake import Intake
from world.summary import RunFacts, world_summary
from world.tick import WorldTick
from world.truth import WorldSim

ROOT = Path(__file__).resolve().parents[2]
SMALL = load(ROOT / "configs" / "small.toml")
PID = PlanId(0, 0, 2)


class Port:
    """A team that answers at once, at rest, and writes down what the pipeline asked of it."""

    def __init__(self, ring: list[int], holder: int = 0) -> None:
        self.live, self.holder, self.calls = list(ring), holder, []
        self.plan = Plan.rest(0.0, SMALL.shape.start)
        self.ledger = None
        self.stop = False

    def ring(self) -> list[int]:
        return list(self.live)

    def holder_now(self) -> int:
        return self.holder

    def fault(self, f: FaultSpec) -> None:
        self.calls.append(("fault", f.robot, f.kind))
        self.live.remove(f.robot)

    def fault_skipped(self, f: FaultSpec, why: str) -> None:
        self.calls.append(("skipped", f.robot, why))

    def send(self, k: int, t: float, ring: list[int], est: np.ndarray, obs: list[Any]) -> None:
        assert est.shape == (len(ring), 2) and len(obs) == len(ring)
        self.calls.append(("send", k, tuple(ring)))

    def collect(self, k: int, t: float, ring: list[int]) -> None:
        self.calls.append(("collect", k, tuple(ring)))

    def committed(self) -> tuple[PlanId, Plan]:
        self.calls.append(("committed",))
        return PID, self.plan

    def followed(self, ring: list[int], k: int) -> dict[int, tuple[PlanId, Plan]]:
        return {r: (PID, self.plan) for r in ring}

    def commands(self, ring: list[int]) -> np.ndarray:
        self.calls.append(("commands", tuple(ring)))
        return np.zeros((len(ring), 2))

    def stopped(self) -> bool:
        return self.stop


def pipeline(port: Port, faults: list[FaultSpec] = ()) -> tuple[WorldTick, list[dict]]:
    events: list[dict] = []
    truth = WorldSim.of(SMALL, 1, faults)
    return WorldTick(SMALL, truth, port, events.append), events


def test_a_tick_goes_faults_sense_out_judge_answers_verdict_advance() -> None:
    port = Port([0, 1, 2, 3, 4])
    tick, _ = pipeline(port, [FaultSpec(0.0, 3)])
    p0 = tick.truth.p.copy()
    assert tick.step() is None
    assert port.calls == [("fault", 3, "kill"), ("committed",), ("send", 0, (0, 1, 2, 4)),
                          ("collect", 0, (0, 1, 2, 4)), ("commands", (0, 1, 2, 4)),
                          ("committed",)]
    assert [r[1] for r in tick.rows] == [0, 1, 2, 4]  # the referee's rows of the live ring
    assert (tick.truth.k, tick.truth.t) == (1, SMALL.world.dt)
    assert np.array_equal(tick.truth.p, p0)  # (commanded to rest)


def test_a_fault_of_a_robot_not_live_or_the_last_is_skipped_and_holder_is_resolved() -> None:
    port = Port([0, 1], holder=1)
    tick, _ = pipeline(port, [FaultSpec(0.0, HOLDER), FaultSpec(0.0, 1), FaultSpec(0.0, 0),
                              FaultSpec(0.0, 7)])  # (7: no such robot, dropped)
    tick.step()
    assert [c for c in port.calls if c[0] in ("fault", "skipped")] == [
        ("fault", 1, "kill"), ("skipped", 0, "not live"), ("skipped", 1, "not live")]


def test_the_mission_ends_at_the_time_limit_no_robots_or_a_stop() -> None:
    port = Port([0, 1, 2, 3, 4])
    tick, _ = pipeline(port)
    ticks = []
    assert tick.play(0.2, 0.0, lambda: ticks.append(tick.truth.k)) == "time_limit"
    assert ticks == [1, 2, 3, 4] and tick.truth.t >= 0.2
    port.stop = True
    assert tick.step() == "terminated"
    assert port.calls[-1] == ("collect", 4, (0, 1, 2, 3, 4))  # not advanced: the world stops
    port.live = []
    assert tick.play(10.0, 0.0) == "no_robots"


def test_the_sim_and_the_world_share_every_summary_key_of_the_sim() -> None:
    """One builder: a distributed run's summary has every key of the sim's, the same for the
    same facts, and adds only what only it has."""
    scen = dataclasses.replace(SMALL, time_limit=1.0)
    sim = Simulation(scen)
    s = sim.run()
    intake = Intake(scen, sim.roster, sim.holder)
    intake.ledger.events.extend(sim.events)
    facts = RunFacts("r1", sim.seed, "lockstep", sim.holder, sim.t, sim.k, None, 2.0, 1.0, 0.5)
    w = world_summary(scen, "time_limit", facts, sim.referee, intake,
                      gate_of("lockstep", sim.roster, scen.world.dt, 1.0), Divergence(),
                      sim.verdict)
    assert set(s) < set(w)
    assert set(w) - set(s) == {
        "clock", "run_id", "end_reason", "rounds", "divergence", "token_holder", "ticks",
        "mission_wall", "realtime_factor", "world_overruns", "world_cpu_s",
        "world_mission_cpu_s", "late_ticks", "late_by_tick", "failures", "plans",
        "plan_conflicts", "world_drops", "world_drops_by_robot"}
    for key in set(s) - {"mode", "plan_cost"}:  # (no plan was reported to this intake)
        assert w[key] == s[key], key
    assert (s["mode"], w["mode"]) == ("sim", "run")
    assert list(w)[-1] == list(s)[-1] == "events"
