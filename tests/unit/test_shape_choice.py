"""The shape chosen by clearance (core/planner/shape_choice.py): free, at least as clear as the
shape drawn, the drawn one in open space, elongated through a gap narrower than the start
shape, deterministic per seed; the sampler's pool built with it is free."""

from __future__ import annotations

import numpy as np
import pytest

from core.model.collision import CollisionChecker
from core.model.geometry import polygon
from core.model.shapes import make_shape
from core.planner.rrt import DimtRRT, RRTSettings
from core.planner.shape_choice import ShapeChooser

AREA = np.pi * 10.0**2  # a circle of radius 10 m: 22 m wide with the 1 m margin
Q_MIN = np.array([5.0, 0.0, 0.0, -np.pi / 2])
Q_MAX = np.array([20.0, 160.0, 160.0, np.pi / 2])


def _gap_checker() -> CollisionChecker:
    """A vertical wall at x = 60..62 whose only gap (y = 52..68) is 16 m wide: narrower than
    the circle, passable by an ellipse with its short axis across the gap."""
    wall = [polygon(0, [[60, 0], [62, 0], [62, 52], [60, 52]]),
            polygon(1, [[60, 68], [62, 68], [62, 160], [60, 160]])]
    shape = make_shape("ellipse_fixed_area", area=AREA)
    return CollisionChecker(shape, wall, (0.0, 0.0, 160.0, 160.0), 1.0, Q_MIN, Q_MAX)


def _in_gap(n: int, rng: np.random.Generator) -> np.ndarray:
    """Circles (a = 10) at positions inside the gap, random headings: all collide."""
    x = rng.uniform(60.5, 61.5, n)
    y = rng.uniform(58.0, 62.0, n)
    return np.stack([np.full(n, 10.0), x, y, rng.uniform(-np.pi / 2, np.pi / 2, n)], axis=1)


def test_in_a_gap_narrower_than_the_shape_the_chosen_shape_is_free_and_elongated():
    ch = _gap_checker()
    chooser = ShapeChooser(ch, candidates=8, levels=4)
    drawn = _in_gap(200, np.random.default_rng(0))
    assert ch.collides(drawn).all()
    q, free, tight = chooser.choose(drawn, np.random.default_rng(1))
    np.testing.assert_array_equal(q[:, 1:3], drawn[:, 1:3])  # the position is kept
    assert free.mean() > 0.15  # none as drawn; ~7% of random shapes fit, 8 candidates
    assert not ch.collides(q[free]).any()
    assert tight[free].all()  # near the wall: short of the top clearance level
    a = q[free, 0]
    b = AREA / (np.pi * a)
    assert (np.minimum(a, b) + 1.0 < 8.0).all()  # elongated: its short side fits the gap


def test_the_chosen_shape_is_at_least_as_clear_as_the_drawn_one_and_its_level_is_exact():
    """Levels never fall, and a configuration free at level j has a clearance (the referee's
    exact ellipse distance) of at least the margin plus that level's extra."""
    ch = _gap_checker()
    chooser = ShapeChooser(ch, candidates=8, levels=4)
    rng = np.random.default_rng(3)
    drawn = rng.uniform(Q_MIN, Q_MAX, size=(300, 4))
    drawn[:, 1] = rng.uniform(30.0, 90.0, 300)  # near the wall
    q, free, _ = chooser.choose(drawn, np.random.default_rng(4))
    before, after = chooser.levels(drawn), chooser.levels(q)
    assert (after >= before).all() and (after > before).any()
    assert (free == (after > 0)).all()
    extras = [0.0] + [lv.margin - ch.margin for lv in chooser.ladder[1:]]
    for qi, lv in zip(q[free][:60], after[free][:60], strict=True):
        assert ch.clearance(qi) >= ch.margin + extras[lv - 1] - 1e-6


def test_in_open_space_the_drawn_shape_is_kept_and_the_choice_is_deterministic():
    ch = _gap_checker()
    chooser = ShapeChooser(ch, candidates=8, levels=4)
    rng = np.random.default_rng(5)
    drawn = rng.uniform(Q_MIN, Q_MAX, size=(100, 4))
    drawn[:, 1:3] = rng.uniform(110.0, 130.0, size=(100, 2))  # ≥ 28 m from the wall, bounds
    q, free, tight = chooser.choose(drawn, np.random.default_rng(6))
    np.testing.assert_array_equal(q, drawn)
    assert free.all() and not tight.any()
    again = chooser.choose(drawn, np.random.default_rng(6))[0]
    np.testing.assert_array_equal(q, again)
    assert ShapeChooser(ch, 1, 4).choose(drawn, np.random.default_rng(6))[0] is not None


def test_along_moves_a_shape_by_its_longest_radius_along_its_long_axis():
    ch = _gap_checker()
    chooser = ShapeChooser(ch, candidates=8, levels=4)
    q = np.array([[20.0, 80.0, 80.0, 0.3]])
    moved = chooser.along(q)
    assert moved.shape == (2, 4)
    np.testing.assert_array_equal(moved[:, [0, 3]], np.repeat(q[:, [0, 3]], 2, axis=0))
    step = moved[0, 1:3] - q[0, 1:3]
    np.testing.assert_allclose(moved[1, 1:3] - q[0, 1:3], -step)
    np.testing.assert_allclose(np.hypot(*step), 20.0, rtol=1e-3)  # a = 20: the long radius
    np.testing.assert_allclose(np.arctan2(step[1], step[0]), 0.3, atol=np.pi / 16)


def _pool(seed: int, candidates: int) -> np.ndarray:
    """Eight refills of a tree's sampler on the gap map."""
    p = DimtRRT(_gap_checker(), [1.5, 3.0, 3.0, 0.15], [0.5, 1.0, 1.0, 0.05],
                [10.0, 110.0, 60.0, 0.0], RRTSettings(step=1.0, shape_candidates=candidates),
                seed=seed)
    p.reset(0.0, [10.0, 25.0, 60.0, 0.0], np.zeros(4))
    pools = []
    for _ in range(8):
        p.sampler.refill()
        pools.append(np.array(p.sampler.pool))
    return np.concatenate(pools)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_pool_with_the_shape_choice_is_free_and_crowds_the_gap(seed):
    """Every pooled configuration is free, and the choice (with the moves along the long axis)
    puts several times more of them around the gap than the shapes as drawn do."""
    near = []
    for k in (1, 8):
        pool = _pool(seed, k)
        assert not _gap_checker().collides(pool).any()
        near.append(int(np.sum((np.abs(pool[:, 1] - 61.0) < 12.0)
                               & (np.abs(pool[:, 2] - 60.0) < 12.0))))
    assert near[1] >= 3 * max(near[0], 1), near
