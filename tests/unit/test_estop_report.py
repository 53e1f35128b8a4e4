"""The report's side of issue 17: the re-spread after a failure measured from the metrics
(:mod:`ringfence.report.recovery`), contacts and unavoidable stops in the table and the
event raster."""

from __future__ import annotations

import numpy as np

from ringfence.report.recovery import recoveries
from ringfence.report.table import contact_line, unavoidable_line
from ringfence.report.timefigs import event_row

DT = 0.05


def metrics(e_phi_of_t, robots=(0, 1, 2, 3), t_end: float = 30.0) -> dict[str, np.ndarray]:
    """Rows ``t, robot, e_phi`` (the columns the measure reads), ``e_phi_of_t(t, robot)``."""
    ts = np.arange(0.0, t_end, DT)
    t = np.repeat(ts, len(robots))
    r = np.tile(np.array(robots), len(ts))
    e = [e_phi_of_t(a, b) for a, b in zip(t, r, strict=True)]
    return {"t": t, "robot": r, "e_phi": np.array(e)}


def test_the_re_spread_is_timed_from_the_failure_to_the_noise_floor() -> None:
    rng = np.random.default_rng(0)
    noise = rng.uniform(-0.05, 0.05, 10_000)

    def e_phi(t: float, r: int) -> float:
        n = noise[int(t / DT) * 4 + r]
        if 10.0 <= t < 13.0:  # robot 2 failed at 10 s: a jump, decaying until 13 s
            return n + 0.6 * (13.0 - t) / 3.0
        return n

    rec = recoveries({"events": [{"t": 10.0, "kind": "robot_killed", "robot": 2},
                                 {"t": 11.0, "kind": "robot_lost", "robot": 2}]},
                     metrics(e_phi))
    assert len(rec) == 1  # (the same robot's later reports are not failures of their own)
    r = rec[0]
    assert 0.04 < r.floor <= 0.05 and r.peak > 0.3
    assert r.seconds is not None and 2.5 < r.seconds < 4.0  # the decay, plus the 1 s mean


def test_a_ring_that_never_settles_is_not_back() -> None:
    def e_phi(t: float, r: int) -> float:
        return 0.01 if t < 10.0 else 0.5

    rec = recoveries({"events": [{"t": 10.0, "kind": "robot_failed", "robot": 1}]},
                     metrics(e_phi))
    assert rec[0].t_back is None and rec[0].seconds is None


def test_contacts_and_unavoidable_stops_are_in_the_table_and_the_raster() -> None:
    s = {"contacts": {"obstacle": 3, "robot": 1, "ticks": 9}, "robot_radius": 0.5,
         "collisions_unavoidable": 1, "collisions_unavoidable_at": [12.5]}
    assert contact_line(s) == "3 robot–obstacle, 1 robot–robot (9 ticks; robot radius 0.50 m)"
    assert unavoidable_line(s) == "1 (at t = 12.50 s)"
    assert contact_line({}) == unavoidable_line({}) == "—"
    assert event_row({"kind": "contact", "t": 1.0}) == "contact"
    assert event_row({"kind": "collision_unavoidable", "t": 1.0}) == "collision unavoidable"
