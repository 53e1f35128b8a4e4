"""The referee's robot contacts (issue 17): robots are discs of ``team.robot_radius``; a robot
touching a true obstacle or another robot is an episode, counted once until it parts, an
event with its place, and in the summary of the sim and of a run."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from core.model.collision import CollisionChecker
from core.model.config import ConfigError, load, parse
from core.model.geometry import circle, polygon
from core.model.referee import Referee

ROOT = Path(__file__).resolve().parents[2]


def referee(radius: float) -> Referee:
    scen = load(ROOT / "configs" / "small.toml")
    sc = scen.shape
    obstacles = (circle(0, 50.0, 50.0, 2.0), polygon(1, [[70, 10], [80, 10], [80, 20], [70, 20]]))
    truth = CollisionChecker(sc.shape, obstacles, scen.world.bounds, sc.margin, sc.q_min,
                             sc.q_max)
    return Referee(sc.shape, truth, robot_radius=radius)


def positions(*xy: tuple[float, float]) -> np.ndarray:
    return np.array(xy, float)


def test_a_robot_touching_an_obstacle_or_a_robot_is_one_episode_until_it_parts() -> None:
    ref = referee(0.5)
    q = np.array([8.0, 20.0, 20.0, 0.0])
    ring = [0, 1, 2]
    far = positions((10, 10), (30, 10), (10, 40))
    ref.measure(0.0, q, far, ring)
    assert (ref.obstacle_contacts, ref.robot_contacts, ref.contact_ticks) == (0, 0, 0)
    touching = positions((52.3, 50.0), (30, 10), (30.9, 10.0))  # 0.3 m into the circle's r+0.5
    for k in range(3):  # three ticks in contact: one episode each
        ref.measure(0.05 * (k + 1), q, touching, ring)
    assert (ref.obstacle_contacts, ref.robot_contacts, ref.contact_ticks) == (1, 1, 3)
    ev = [e for e in ref.events if e["kind"] == "contact"]
    assert {e.get("obstacle") for e in ev} == {0, None} and ev[0]["t"] == 0.05
    assert ev[0]["xy"] == [52.3, 50.0] and ev[0]["depth"] == pytest.approx(0.2)
    assert next(e for e in ev if "other" in e)["other"] == 2
    ref.measure(0.2, q, far, ring)  # they part ...
    ref.measure(0.25, q, positions((75, 15), (30, 10), (10, 40)), ring)  # ... inside the box
    assert (ref.obstacle_contacts, ref.robot_contacts, ref.contact_ticks) == (2, 1, 4)
    s = ref.safety([{"t": 3.0, "kind": "collision_unavoidable"}, {"t": 1.0, "kind": "estop"}])
    assert s["contacts"] == {"obstacle": 2, "robot": 1, "ticks": 4}
    assert s["collisions_unavoidable"] == 1 and s["collisions_unavoidable_at"] == [3.0]


def test_a_robot_just_clear_is_no_contact_and_radius_zero_counts_only_inside() -> None:
    ref = referee(0.5)
    q = np.array([8.0, 20.0, 20.0, 0.0])
    ref.measure(0.0, q, positions((52.51, 50.0), (30, 10), (31.01, 10.0)), [0, 1, 2])
    assert ref.obstacle_contacts == ref.robot_contacts == 0
    ref0 = referee(0.0)
    ref0.measure(0.0, q, positions((51.9, 50.0), (30, 10), (30.0, 10.0)), [0, 1, 2])
    assert (ref0.obstacle_contacts, ref0.robot_contacts) == (1, 0)  # (points: no touching)


def test_the_robot_radius_is_derived_from_the_scenario_or_given() -> None:
    """Default: a tenth of the team's spacing round the least radius the shape may take,
    ``0.1 · 2π ρ_min / N``; ``team.robot_radius`` overrides it; a negative one is refused."""
    scen = load(ROOT / "configs" / "paper.toml")
    sc = scen.shape
    n_c = sc.shape.n_c
    rho = float(sc.shape.radius_lower_bound(sc.q_min[:n_c], sc.q_max[:n_c]))
    assert 6.0 < rho <= 7.0  # the fixed-area ellipse at its narrowest: a = 7 m
    assert scen.robot_radius == pytest.approx(0.1 * 2 * math.pi * rho / 5)
    data = tomllib.loads((ROOT / "configs" / "paper.toml").read_text())
    data["team"]["robot_radius"] = 0.3
    assert parse(data).robot_radius == 0.3
    data["team"]["robot_radius"] = -1.0
    with pytest.raises(ConfigError, match="robot_radius"):
        parse(data)
