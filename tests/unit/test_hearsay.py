"""The obstacle hearsay rules alone (core/team/hearsay.py), pure: what a robot learns of a
relayed ``O_new``, what it refuses and why, what its own sensing makes it forget."""

from __future__ import annotations

import numpy as np

from core.model.config import load
from core.model.geometry import circle
from core.model.mission import team_view
from core.model.trajectory import Plan
from core.team.hearsay import Hearsay
from core.team.receipt import Refused

SMALL = team_view(load("configs/small.toml"))
START = SMALL.shape.start  # the shape's centre at (18, 20)
REACH = 20.0  # how far from the shape's centre a robot of it senses
FIELD = SMALL.world.sensing_range - SMALL.noise.max_error  # what a field surely shows: 12.5 m
ACC = np.array([0.0, 0.5, 0.0, 0.0])


def _hearsay() -> Hearsay:
    return Hearsay(SMALL, REACH)


def _whys(hs: Hearsay, obs: list, plan: Plan | None = None, k: int = 20) -> tuple[list, list]:
    seen = hs.screen(obs, plan, k, k)
    return [o.id for o in seen.learn], [r.why for r in seen.refusals]


def test_an_unknown_obstacle_in_sight_is_learnt_and_stays_hearsay() -> None:
    hs = _hearsay()
    near = circle(70, 30.0, 20.0, 1.0)  # 12 m from the start's centre
    assert _whys(hs, [near]) == ([70], [])
    hs.learnt([near], due=1.5)
    assert hs.heard == (near,)


def test_a_relayed_obstacle_changing_a_known_one_is_refused() -> None:
    hs = _hearsay()
    known = SMALL.world.obstacles[0]
    moved = circle(known.id, 68.0, 45.0, 9.0)
    assert _whys(hs, [moved]) == ([], [Refused.KNOWN])
    assert _whys(hs, [known]) == ([known.id], [])  # told as it is: nothing to refuse


def test_a_relayed_obstacle_out_of_sight_is_refused_until_the_shape_could_have_seen_it() -> None:
    hs = _hearsay()
    far = circle(71, 18.0 + REACH + 3.0, 20.0, 1.0)  # 2 m beyond reach of the start
    assert _whys(hs, [far]) == ([], [Refused.UNSIGHTED])
    tau = Plan.from_controls(0.0, START, np.zeros(4), [4.0, 4.0], [ACC, -ACC])  # 8 m along x
    dt = SMALL.world.dt
    assert _whys(hs, [far], tau, k=int(round(1.0 / dt))) == ([], [Refused.UNSIGHTED])
    assert _whys(hs, [far], tau, k=int(round(8.0 / dt))) == ([71], [])  # once τ got there


def test_an_obstacle_my_full_field_covers_and_does_not_show_is_forgotten() -> None:
    hs = _hearsay()
    ghost, beyond = circle(72, 20.0, 40.0, 1.0), circle(73, 20.0, 60.0, 1.0)
    hs.learnt([ghost, beyond], due=1.5)
    p = np.array([20.0, 40.0 - 1.0 - FIELD + 0.5])  # the ghost within the field, not beyond
    assert hs.disproved_by((), p) == [ghost]
    assert hs.heard == (beyond,)
    assert hs.disproved_by((), p) == []  # (forgotten once)
    assert hs.disproved_by((ghost,), np.array([20.0, 40.0])) == []  # (nothing learnt left)


def test_a_disproved_obstacle_is_not_learnt_again() -> None:
    hs = _hearsay()
    ghost = circle(72, 20.0, 40.0, 1.0)
    hs.learnt([ghost], due=1.5)
    hs.disproved_by((), np.array([20.0, 40.0]))
    assert _whys(hs, [ghost]) == ([], [Refused.DISPROVED])
    elsewhere = circle(72, 25.0, 30.0, 1.0)  # the same id somewhere else: another claim
    assert _whys(hs, [elsewhere]) == ([72], [])


def test_a_sensed_obstacle_stops_being_hearsay_and_is_not_forgotten() -> None:
    hs = _hearsay()
    post = circle(74, 20.0, 30.0, 1.0)
    hs.learnt([post], due=1.5)
    hs.sensed([post])
    assert hs.heard == ()
    assert hs.disproved_by((), np.array([20.0, 30.0])) == []  # mine now: sensing decides


def test_the_check_of_obstacles_learnt_by_relay_is_due_once_at_its_time() -> None:
    hs = _hearsay()
    a, b = circle(75, 20.0, 30.0, 1.0), circle(76, 22.0, 30.0, 1.0)
    hs.learnt([a], due=1.5)
    hs.learnt([b], due=9.0)  # (joins the check still to come)
    hs.learnt([], due=0.0)
    assert hs.due(None) is None and hs.due(1.4) is None
    assert hs.due(1.5) == [75, 76]
    assert hs.due(2.0) is None


def test_the_checks_run_in_order_and_each_refusal_is_said() -> None:
    hs = _hearsay()
    known = SMALL.world.obstacles[0]
    ghost, near = circle(72, 20.0, 40.0, 1.0), circle(77, 25.0, 25.0, 1.0)
    hs.learnt([ghost], due=0.0)
    hs.disproved_by((), np.array([20.0, 40.0]))
    told = [circle(known.id, 1.0, 1.0, 1.0), circle(78, 90.0, 70.0, 1.0), ghost, near]
    assert _whys(hs, told) == ([77], [Refused.KNOWN, Refused.UNSIGHTED, Refused.DISPROVED])
