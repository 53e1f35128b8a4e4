"""How long the ring takes to re-spread after a robot fails (the paper's Fig. 4(b)), from the
metrics alone.

The spacing error ``e_φ`` (Eq. 11) jumps when a robot fails: the survivors' ideal spacing
grows from ``2π/N`` to ``2π/(N−1)`` once the ring rewires around the gap. The *noise floor*
is the 95th percentile of the team's per-tick ``max |e_φ|`` over the ``FLOOR_WINDOW`` s before
the failure; once that per-tick maximum, averaged over ``SMOOTH`` s, has risen above the
floor after the failure, the ring has *recovered* at the first time from which it stays at or
below the floor for ``HOLD`` s. The
recovery time is that moment minus the failure's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.wire.events import FAILURE_KINDS

FLOOR_WINDOW = 10.0  # s before the failure the noise floor is taken from
FLOOR_QUANTILE = 0.95
SMOOTH = 1.0  # s: the running mean of the per-tick maximum
HOLD = 2.0  # s it must stay at the floor


@dataclass(frozen=True)
class Recovery:
    robot: Any
    t_fail: float
    floor: float  # rad: the noise floor of max |e_φ| before the failure
    peak: float  # rad: the largest (smoothed) max |e_φ| after it
    t_back: float | None  # when the errors were back at the floor (None: never, in the run)

    @property
    def seconds(self) -> float | None:
        return None if self.t_back is None else self.t_back - self.t_fail


def _per_tick_max(metrics: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    t = metrics["t"]
    if len(t) == 0:
        return np.zeros(0), np.zeros(0)
    ts, inv = np.unique(t, return_inverse=True)
    worst = np.zeros(len(ts))
    np.maximum.at(worst, inv, np.abs(metrics["e_phi"]))
    return ts, worst


def recoveries(summary: dict[str, Any], metrics: dict[str, np.ndarray]) -> list[Recovery]:
    """One :class:`Recovery` per robot failure in the run's events (first per robot)."""
    ts, worst = _per_tick_max(metrics)
    if len(ts) < 2:
        return []
    dt = float(np.median(np.diff(ts)))
    n = max(1, int(round(SMOOTH / dt)))
    smooth = np.convolve(worst, np.ones(n) / n, mode="full")[: len(worst)]  # trailing mean
    hold = max(1, int(round(HOLD / dt)))
    out, seen = [], set()
    for ev in summary.get("events") or []:
        robot, t_f = ev.get("robot"), ev.get("t")
        if ev.get("kind") not in FAILURE_KINDS or robot in seen:
            continue
        if not isinstance(t_f, (int, float)) or not math.isfinite(t_f):
            continue
        seen.add(robot)
        before = worst[(ts >= t_f - FLOOR_WINDOW) & (ts < t_f)]
        if len(before) == 0:
            continue
        floor = float(np.quantile(before, FLOOR_QUANTILE))
        after = np.flatnonzero(ts >= t_f)
        ok = smooth[after] <= floor
        t_back = None
        start = int(np.argmax(~ok)) if (~ok).any() else len(ok)  # (the rewire comes first)
        for i in range(start, len(after) - hold + 1):
            if ok[i] and ok[i:i + hold].all():
                t_back = float(ts[after[i]])
                break
        if start == len(ok):
            t_back = float(t_f)  # the errors never rose above the floor
        peak = float(smooth[after].max()) if len(after) else math.nan
        out.append(Recovery(robot, float(t_f), floor, peak, t_back))
    return out
