"""The boundary's watch and the intruders (world/watch.py, world/intruders.py) on hand-made
cases: robots at known angles on a circle at known angular speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.model.config import Intruder
from core.model.shapes import make_shape
from core.wire.events import EventKind
from world.intruders import Intruders
from world.watch import BoundaryWatch, boundary_by_arc, ideal_refresh, widest_run

R = 10.0
SHAPE = make_shape("ellipse_fixed_area", area=math.pi * R * R)
Q = np.array([R, 0.0, 0.0, 0.0])  # a circle of radius 10 at the origin
DT = 0.05


def ring_positions(n: int, t: float, omega: float, r: float = R) -> np.ndarray:
    a = 2 * math.pi * np.arange(n) / n + omega * t
    return r * np.stack([np.cos(a), np.sin(a)], -1)


def run_ring(n: int, omega: float, seconds: float, radius: float = 1.0,
             alive=None) -> BoundaryWatch:
    w = BoundaryWatch(SHAPE, radius, n, omega, v_max=100.0)
    for k in range(int(round(seconds / DT)) + 1):
        t = k * DT
        ring = list(range(n)) if alive is None else alive(t)
        w.observe(t, Q, ring_positions(n, t, omega), ring)
    return w


def test_samples_are_equally_spaced_by_arc_length() -> None:
    ell = np.array([4.0, 1.0, 2.0, 0.3])  # an ellipse of a = 4, b = 25/4
    pts, perimeter = boundary_by_arc(SHAPE, ell, 360)
    gaps = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    assert gaps.std() / gaps.mean() < 1e-3
    a, b = 4.0, R * R / 4.0  # Ramanujan's perimeter of an ellipse
    h = ((a - b) / (a + b)) ** 2
    assert perimeter == pytest.approx(math.pi * (a + b) * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h))),
                                      rel=1e-4)


@pytest.mark.parametrize("n", [3, 5, 9])
def test_an_even_ring_meets_the_ideal_refresh(n: int) -> None:
    omega = 0.5
    ideal = 2 * math.pi / (n * omega)
    w = run_ring(n, omega, seconds=3 * 2 * math.pi / omega)
    s = w.summary()
    assert s["ideal_s"] == pytest.approx(ideal)
    assert s["refresh_mean_s"] == pytest.approx(ideal, abs=DT)
    assert s["refresh_worst_s"] <= ideal + 2 * DT
    # a sample is watched while a robot is within 1 m: 2 m of the 2π·10/n between robots
    spacing = 2 * math.pi * R / n
    assert s["age_max_s"] == pytest.approx((spacing - 2.0) / (omega * R), abs=2 * DT)
    assert s["unwatched_arc_max_m"] == pytest.approx(spacing - 2.0, abs=2 * math.pi * R / 360 + 0.2)
    assert s["never_visited"] == 0


def test_a_failure_doubles_the_refresh_where_the_gap_is() -> None:
    n, omega = 4, 0.5
    ideal = 2 * math.pi / (n * omega)
    w = run_ring(n, omega, seconds=40.0, alive=lambda t: [0, 1, 2, 3] if t < 20 else [0, 1, 2])
    before = w.refreshes(0.0, 19.9)
    assert before.max() <= ideal + 2 * DT
    s = w.summary({"failure": [20.0]})
    (after,) = s["after_failure"]
    # robots 0, 1, 2 keep their places (nobody re-spreads here): behind robot 3's place, a
    # sample waits for robot 2, two spacings on
    assert after["refresh_worst_s"] == pytest.approx(2 * ideal, abs=2 * DT)
    assert after["ideal_s"] == pytest.approx(2 * math.pi / (3 * omega))


def test_a_frozen_ring_leaves_the_rest_of_the_boundary_unvisited() -> None:
    w = run_ring(3, omega=0.0, seconds=5.0)
    s = w.summary()
    assert s["refresh_mean_s"] is None and s["age_max_s"] == pytest.approx(5.0)  # (no revisit)
    assert s["refresh_worst_s"] == pytest.approx(5.0)  # the open refreshes count
    assert s["ideal_s"] is None  # (ω = 0: nobody goes round)


def test_widest_run_wraps_round_the_boundary() -> None:
    u = np.array([1, 1, 0, 0, 1, 0, 1, 1, 1], bool)
    assert widest_run(u) == (5, 8)  # samples 6, 7, 8, 0, 1: the middle is 8
    assert widest_run(np.zeros(4, bool)) == (0, -1)
    assert widest_run(np.ones(4, bool))[0] == 4


def test_ideal_refresh_is_limited_by_the_robots_speed() -> None:
    assert ideal_refresh(100.0, 5, 0.2, 100.0) == pytest.approx(2 * math.pi / (5 * 0.2))
    assert ideal_refresh(100.0, 5, 0.2, 1.0) == pytest.approx(100.0 / 5)


def _intruders(*specs: Intruder) -> Intruders:
    return Intruders(specs, SHAPE, 1.0, DT)


def test_an_intruder_walking_into_a_robot_is_detected_and_one_through_a_gap_breaches() -> None:
    n, omega = 3, 0.0  # three robots standing at 0°, 120°, 240°
    w = BoundaryWatch(SHAPE, 1.0, n, omega, 100.0)
    caught = _intruders(Intruder(start=(20.0, 0.0), speed=2.0, at=1.0),  # at robot 0
                        Intruder(start=(-20.0, 0.1), speed=2.0, at=1.0),  # between 1 and 2
                        Intruder(start=(20.0, 20.0), speed=2.0, at=100.0))  # never starts
    events = []
    for k in range(200):
        t = k * DT
        now = w.observe(t, Q, ring_positions(n, 0.0, omega), [0, 1, 2])
        events += caught.tick(t, Q, ring_positions(n, 0.0, omega), [0, 1, 2], now)
    kinds = {e["intruder"]: e for e in events}
    assert kinds[0]["kind"] == EventKind.INTRUDER_DETECTED and kinds[0]["by"] == [0]
    assert kinds[0]["after_s"] == pytest.approx((20.0 - R - 1.0) / 2.0, abs=DT)
    assert kinds[1]["kind"] == EventKind.INTRUDER_BREACHED
    assert kinds[1]["x"] == pytest.approx(-R, abs=2.0 * DT + 1e-6)
    assert 2 not in kinds
    s = caught.summary()
    assert (s["declared"], s["detected"], s["breached"], s["undecided"]) == (3, 1, 1, 1)


def test_a_gap_seeking_intruder_aims_at_the_widest_unwatched_arc() -> None:
    w = BoundaryWatch(SHAPE, 1.0, 4, 0.0, 100.0)
    p = ring_positions(4, 0.0, 0.0)  # robots at 0°, 90°, 180°, 270°; robot 3 gone
    now = w.observe(0.0, Q, p, [0, 1, 2])
    assert now.arc == pytest.approx(math.pi * R - 2.0, abs=0.5)  # 180° to 360°, less 2 radii
    seeker = _intruders(Intruder(start=(0.0, -30.0), speed=5.0, strategy="widest_gap",
                                 target=(30.0, 0.0)))
    events = []
    for k in range(400):
        events += seeker.tick(k * DT, Q, p, [0, 1, 2], now)
    (ev,) = events
    assert ev["kind"] == EventKind.INTRUDER_BREACHED and ev["y"] < -R + 0.5
