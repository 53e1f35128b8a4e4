"""Concurrent e-stops and improvements (issue 17): the team always ends on a plan free of the
union of what every robot sensed, whatever the order (docs/protocol.md, "Emergency stops and
O_new").

The in-memory team (``ringfence sim``'s robots over :class:`core.team.memnet.MemNet`) is fed
chosen sensings (robot, obstacle, tick) of ``configs/estop2.toml``'s two unknown walls instead
of its sensor's, and its relays are held back by drawn delays (``MemNet.delay``), so e-stops,
the ``O_new`` relays and the round's improvements cross each other in the orders hypothesis
draws. The 20-seed sweep of the config and the paper map is ``bench/bench_estop.py``; here 3.
"""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from core.model.config import load
from core.model.mission import team_view
from core.model.trajectory import Plan, emergency_stop
from core.planner.knowledge import Knowledge
from core.team.planbook import PlanBook
from core.wire.messages import PlanId
from ringfence.sim import Simulation
from world.truth import Sensed

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "estop2.toml"
UNTIL = 10.0  # s of mission: the walls are sensed by 4 s, the braking is over by then
DELAYS = (0.0, 0.0, 0.02, 0.06, 0.12)  # s a relay may be held back for one receiver


def accounted(summary: dict[str, Any]) -> None:
    """Every e-stop a robot announced is a committed e-stop plan, and the summary counts them."""
    evs = summary["events"]
    stops = [e for e in evs if e["kind"] == "estop"]
    commits = [e for e in evs if e["kind"] == "plan_committed" and e.get("reason") == "estop"]
    assert len(stops) == len(commits) == summary["estops"]
    for s, c in zip(stops, commits, strict=True):
        assert s["t"] == c["t"] and s["t_switch"] == c["t_switch"]


def run_injected(senses: list[tuple[int, int, int]], delay_seed: int | None,
                 seed: int = 1) -> tuple[Simulation, dict[str, Any]]:
    """The team of estop2 to ``UNTIL``: robot r senses obstacle o from tick k on (nothing
    else unknown), its relays held back by delays drawn from ``delay_seed``."""
    scen = load(CONFIG)
    sim = Simulation(scen, seed=seed, team=True)
    unknown = {o.id: o for o in scen.world.obstacles if not o.known}
    real = sim.truth.sense

    def sense(ring: list[int]) -> Sensed:
        s = real(ring)
        seen = [[o for o in s.seen[i] if o.known]
                + [unknown[o] for rr, o, k0 in senses if rr == r and sim.k >= k0]
                for i, r in enumerate(ring)]
        return Sensed(s.est, seen)

    sim.truth.sense = sense  # type: ignore[method-assign]
    if delay_seed is not None:
        def delay(origin: int, receiver: int, kind: str, seq: int) -> float:
            return random.Random(f"{delay_seed}/{origin}/{receiver}/{seq}").choice(DELAYS)
        sim.team.net.delay = delay
    assert sim.plan_first()
    while sim.t < UNTIL:
        sim.step()
    sim.team.stop("time_limit")
    return sim, sim.summary(False)


def check_outcome(sim: Simulation, summary: dict[str, Any],
                  senses: list[tuple[int, int, int]]) -> None:
    """0 shape collisions; every robot on one plan; that plan free of every sensed obstacle
    from now on (unless a stop was announced unavoidable); every e-stop accounted for."""
    assert summary["collisions"] == 0
    accounted(summary)
    ids = {core.team.book.id for core in sim.team.cores.values()}
    assert len(ids) == 1, ids
    know = Knowledge(team_view(sim.scen))  # what the team knew at the start ...
    unknown = {o.id: o for o in sim.scen.world.obstacles if not o.known}
    know.learn([unknown[o] for _, o, _ in senses])  # ... and what it sensed
    plan = sim.team.cores[0].team.plan
    assert plan is not None
    hit = know.checker.first_collision(plan, t_from=sim.t)
    assert hit is None or summary["collisions_unavoidable"] > 0, hit


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_estop2_in_lockstep_no_collision_every_estop_accounted(seed: int) -> None:
    """The config of two walls, sensed by different robots (often in one tick), in lockstep
    via the sim: the goal, 0 shape collisions, every e-stop accounted for."""
    s = Simulation(load(CONFIG), seed=seed, team=True).run()
    assert s["reached_goal"] and s["collisions"] == 0
    accounted(s)
    assert s["estops"] >= 1
    sensors = {e["obstacle"]: e["robot_from"] for e in s["events"]
               if e["kind"] == "obstacle_sensed"}
    assert len(sensors) == 2  # both walls, each by some robot


def test_two_robots_sense_two_walls_in_one_tick_and_the_team_ends_free_of_both() -> None:
    """The case of the issue, forced: robots 1 and 3 sense the left and the right wall in the
    same tick, each commits its own e-stop (checked only against its own wall); the team ends
    on one plan free of both."""
    senses = [(1, 2, 60), (3, 3, 60)]
    # (seed 3: a first plan that both walls block; with seed 1 the refined first plan of the
    # anytime planner passes the right wall, so robot 3 has nothing to stop for)
    sim, s = run_injected(senses, None, seed=3)
    stops = [e for e in s["events"] if e["kind"] == "estop"]
    assert {e["robot_from"] for e in stops if e["why"] == "obstacle_sensed"} == {1, 3}
    assert len({e["collision_at"] for e in stops}) == 2  # each wall alone needs its braking
    check_outcome(sim, s, senses)


sense_ticks = st.integers(40, 80)
robots = st.integers(0, 4)


# (no shrinking: an example is a mission of seconds; the failing one is printed as drawn)
PROPS = {"deadline": None, "derandomize": True, "phases": [Phase.explicit, Phase.generate],
         "suppress_health_check": [HealthCheck.too_slow]}


@settings(max_examples=6, **PROPS)
@given(k1=sense_ticks, dk=st.integers(0, 25), r1=robots, r2=robots,
       delay_seed=st.none() | st.integers(0, 10**6))
def test_two_concurrent_estops_in_any_order(k1: int, dk: int, r1: int, r2: int,
                                            delay_seed: int | None) -> None:
    """Two walls sensed by two robots up to 25 ticks apart (across a round boundary: the
    round's improvement may cross the e-stops), relays in drawn orders."""
    senses = [(r1, 2, k1), (r2, 3, k1 + dk)]
    sim, s = run_injected(senses, delay_seed)
    check_outcome(sim, s, senses)


@settings(max_examples=4, **PROPS)
@given(ks=st.lists(sense_ticks, min_size=3, max_size=3),
       rs=st.lists(robots, min_size=3, max_size=3, unique=True),
       obs=st.lists(st.sampled_from([2, 3]), min_size=3, max_size=3),
       delay_seed=st.integers(0, 10**6))
def test_three_concurrent_estops_in_any_order(ks: list[int], rs: list[int], obs: list[int],
                                              delay_seed: int) -> None:
    senses = list(zip(rs, obs, ks, strict=True))
    sim, s = run_injected(senses, delay_seed)
    check_outcome(sim, s, senses)


# ---------------------------------------------------------------------- the plan book's rule

def line(t0: float, t1: float, x0: float, v: float) -> Plan:
    """A 1-D plan ``x = x0 + v (t − t0)`` (as a 4-D shape q = [8, x, 20, 0])."""
    q0 = np.array([8.0, x0, 20.0, 0.0])
    v0 = np.array([0.0, v, 0.0, 0.0])
    return Plan.from_controls(t0, q0, v0, np.array([t1 - t0]), np.zeros((1, 4)))


def test_a_sibling_estop_that_braked_earlier_supersedes_the_newer_one() -> None:
    """Robot 0 held its e-stop braking at 2 s; robot 1's sibling (same base, higher id) brakes
    at 5 s: adopting it, robot 0 brakes by 2 s again (a newer plan, the earlier braking)."""
    scen = load(CONFIG)
    a_max = scen.shape.a_max
    base = line(0.0, 30.0, 10.0, 1.0)
    book = PlanBook(0)
    b = PlanId(0, 0, 0)
    book.adopt(b, base, {}, "first", 0.0, None)
    book.adopt(PlanId(0, 1, 0), emergency_stop(base, 2.0, a_max), {}, "estop", 2.0, b)
    book.adopt(PlanId(0, 1, 1), emergency_stop(base, 5.0, a_max), {}, "estop", 5.0, b)
    got = book.check_blocked(Knowledge(scen), 1.0, 0.1, 0.05, a_max)
    assert got is not None and got.stop is not None and got.t_switch == 2.0
    assert np.allclose(got.stop.state(np.array(9.0))[0],
                       emergency_stop(base, 2.0, a_max).state(np.array(9.0))[0])
    assert book.check_blocked(Knowledge(scen), 1.0, 0.1, 0.05, a_max) is None  # (once)


def test_a_stop_that_cannot_stay_clear_is_unavoidable_and_brakes_at_once() -> None:
    """A wall 2 m ahead of a shape at 2 m/s: no stop stays clear; the best one brakes at the
    next tick and the contact is reported with its time."""
    scen = load(CONFIG)
    a_max = scen.shape.a_max
    wall = [o for o in scen.world.obstacles if not o.known][1]  # the right one, across y = 20
    know = Knowledge(scen)
    know.learn([wall])
    x_hit = float(np.min(wall.vertices[:, 0])) - 8.0 - scen.shape.margin
    plan = line(0.0, 30.0, x_hit - 2.0 - 4 * 2.0, 2.0)  # the wall's margin in 4 s
    book = PlanBook(0)
    book.adopt(PlanId(0, 0, 0), plan, {}, "first", 0.0, None)
    got = book.check_blocked(know, 3.0, 0.1, 0.05, a_max)
    assert got is not None and got.stop is not None and got.unavoidable is not None
    assert got.t_switch == pytest.approx(3.05) and got.unavoidable > got.t_hit - 1e-9
