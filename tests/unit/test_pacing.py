"""Realtime pacing of a robot's tree (:mod:`core.team.pacing`): its share, its yield, its window."""

from __future__ import annotations

import math

import pytest

from core.team.pacing import TickPhase, Yield, grow_share


def test_the_realtime_tree_share_shrinks_with_robots_per_core() -> None:
    assert grow_share(0.4, 0.25, 2, 1) == 0.4  # few robots per core: the cap
    assert abs(grow_share(0.4, 0.25, 2, 30) - 0.25 * 2 / 30) < 1e-12
    assert grow_share(0.4, 0.25, 2, 30) < grow_share(0.4, 0.25, 4, 30)
    assert grow_share(0.4, 0.25, 2, 0) == 0.4  # (an empty team: no division by zero)


def test_the_trees_give_way_while_robots_answer_late() -> None:
    y = Yield(recover_per_tick=0.05)
    assert y.tick(0) == 1.0  # prompt answers: the full share
    assert y.tick(3) == 0.5 and y.tick(1) == 0.25  # every late tick halves it
    for _ in range(5):
        y.tick(0)
    assert abs(y.scale - 0.5) < 1e-12  # and prompt ticks give it back step by step
    for _ in range(100):
        y.tick(0)
    assert y.scale == 1.0 and y.backoffs == 2  # never above the full share
    with pytest.raises(ValueError):
        Yield(0.0)


def test_the_phase_is_the_earliest_arrival_over_the_window() -> None:
    ph = TickPhase(0.05, fraction=0.4, margin=0.1, window=3)
    assert math.isnan(ph.offset)
    assert ph.grow_window(0, now=7.0) == (7.0, 7.0 + 0.4 * 0.05)  # no tick yet: from now on
    for k, late in ((0, 0.004), (1, 0.001), (2, 0.030)):
        ph.observe(k, 100.0 + k * 0.05 + late)
    assert ph.offset == pytest.approx(100.001)  # the least delay, not the latest
    assert ph.due(3) == pytest.approx(100.151)
    ph.observe(3, 100.15 + 0.020)
    ph.observe(4, 100.20 + 0.010)  # tick 1 has left the window of 3
    assert ph.offset == pytest.approx(100.010)


def test_the_tree_grows_at_the_end_of_the_period_before_the_next_tick() -> None:
    dt = 0.05
    ph = TickPhase(dt, fraction=0.4, margin=0.1)
    ph.observe(10, 10 * dt)  # offset 0: tick k is due at k·dt
    start, end = ph.grow_window(10, now=10 * dt + 0.003)  # answered 3 ms after it came
    assert start == pytest.approx(10.5 * dt) and end == pytest.approx(10.9 * dt)
    start, end = ph.grow_window(10, now=10.7 * dt)  # a late answer: what is left of it
    assert start == pytest.approx(10.7 * dt) and end == pytest.approx(10.9 * dt)
    start, end = ph.grow_window(10, now=10.95 * dt)  # too late: no growth this tick
    assert start >= end


@pytest.mark.parametrize("kw", [{"fraction": 0.0}, {"fraction": 0.95}, {"margin": 1.0},
                                {"window": 0}])
def test_phase_refuses_bad_settings(kw: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        TickPhase(0.05, **kw)
    with pytest.raises(ValueError):
        TickPhase(0.0)
