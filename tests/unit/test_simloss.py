"""Message loss in the in-process ring (``ringfence sim --drop-rate``): a publication's fate is
one draw, the same for every receiver; a receiver gets a relay when one way round from the
origin is unbroken; over many relays the loss is near its rate."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from ringfence.simloss import SenderLoss, draw


def net(n: int, alive: set[int] | None = None) -> SimpleNamespace:
    return SimpleNamespace(roster=list(range(n)), alive=set(range(n)) if alive is None else alive)


def test_draws_are_determined_and_uniform() -> None:
    xs = [draw(7, p, 0, s) for p in range(5) for s in range(2000)]
    assert xs == [draw(7, p, 0, s) for p in range(5) for s in range(2000)]
    assert all(0.0 <= x < 1.0 for x in xs)
    assert sum(x < 0.1 for x in xs) / len(xs) == pytest.approx(0.1, abs=0.01)
    assert draw(8, 1, 0, 5) != draw(7, 1, 0, 5)


def test_a_receiver_gets_a_relay_over_either_unbroken_way() -> None:
    loss = SenderLoss(net(6), 0.0, 1)
    assert all(loss(0, r, "plan", 3) == 0.0 for r in range(1, 6)) and loss.lost == 0
    everyone = SenderLoss(net(6), 0.999999, 1)  # (every publication lost)
    assert all(everyone(0, r, "plan", 3) == math.inf for r in range(1, 6))
    # the rule itself: lost iff both ways round hold a lost publication
    loss = SenderLoss(net(6), 0.3, 11)
    for seq in range(300):
        lost = {x for x in range(6) if draw(11, x, 2, seq) < 0.3}
        for r in (0, 1, 3, 4, 5):
            up = [(2 + h) % 6 for h in range((r - 2) % 6)]
            down = [(2 - h) % 6 for h in range((2 - r) % 6)]
            got = all(x not in lost for x in up) or all(x not in lost for x in down)
            assert (loss(2, r, "plan", seq) == 0.0) == got


def test_dead_robots_are_skipped_and_the_rate_checked() -> None:
    loss = SenderLoss(net(5, {0, 1, 3}), 0.5, 3)
    for seq in range(50):
        loss(0, 3, "plan", seq)
    assert {x for x, _, _ in loss._lost} <= {0, 1, 3}
    with pytest.raises(ValueError, match="drop rate"):
        SenderLoss(net(3), 1.0, 0)
