"""How well the fence watches its boundary, judged from the truth (docs/watch.md).

Pure, one part for both shells (the world process and ``ringfence sim`` call it from the same
point of a tick, :meth:`world.tick.WorldTick.step`). Every tick the true shape's boundary
``Φ(·, τ(t))`` is sampled at ``samples`` points equally spaced by arc length (sample ``i`` at
the arc fraction ``i / samples`` from the body frame's ``φ = 0``, so a sample stays the same
part of the boundary while the shape moves and deforms), and each sample is *watched* at a tick
when a live robot's true position is within the watch radius ``r`` of it.

- ``age``: time since a sample was last watched (0 while watched).
- A *visit*: a robot comes within ``r`` of a sample (it was not, the tick before), and it is
  another robot than the sample's last visitor, or that one came back after the sample went
  unwatched half an ideal refresh time (it went round: a robot whose noisy track crosses the
  radius's edge a few times is one visit). A sample's *refresh time* is the time between two
  successive visits of it. With ``N``
  robots evenly spread, circulating at angular speed ``ω`` (Eq. 8–10), each sample is visited
  every ``2π / (N |ω|)`` s whatever the boundary's length ``P``; robots are limited to the
  speed ``v_max``, so the ideal is ``max(2π / (N |ω|), P / (N v_max))`` = ``P / (N v)`` with
  ``v`` their tangential speed: :func:`ideal_refresh`.
- The *unwatched arc*: the longest run of samples no robot watches now, in metres.

The robots start at random angles inside the start shape (:func:`core.model.mission.
initial_positions`) and spread first, so the whole mission's worst refresh includes that; a
mission longer than two turns of the ring (``2π / |ω|`` each) also reports ``steady``: the
refreshes after the first turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.model.config import Scenario
from core.model.shapes import Shape

WATCH_SAMPLES = 360  # boundary samples, by arc length
DENSITY = 8  # polar samples per arc-length sample (the arc length's own quadrature)


def boundary_by_arc(shape: Shape, q: np.ndarray, m: int) -> tuple[np.ndarray, float]:
    """``m`` world points of the boundary ``Φ(·, q)`` equally spaced by arc length from the
    body frame's ``φ = 0``, and the boundary's length ``P``."""
    k = DENSITY * m
    pts = shape.boundary(q, k)
    seg = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    perimeter = float(cum[-1])
    closed = np.vstack([pts, pts[:1]])
    s = np.arange(m) * (perimeter / m)
    return np.stack([np.interp(s, cum, closed[:, 0]), np.interp(s, cum, closed[:, 1])], -1), \
        perimeter


def ideal_refresh(perimeter: float, n: int, omega: float, v_max: float) -> float:
    """The refresh time of ``n`` robots evenly spread on a boundary of length ``perimeter``,
    circulating at angular speed ``omega`` but no faster than ``v_max``: ``P / (n v)``."""
    if n <= 0:
        return math.inf
    by_rate = 2.0 * math.pi / (n * abs(omega)) if omega else math.inf
    return max(by_rate, perimeter / (n * v_max))


def widest_run(unwatched: np.ndarray) -> tuple[int, int]:
    """The longest circular run of True in ``unwatched``: ``(length, index of its middle)``
    (``(0, -1)`` when every sample is watched)."""
    m = len(unwatched)
    if not unwatched.any():
        return 0, -1
    if unwatched.all():
        return m, 0
    start = int(np.argmin(unwatched))  # a watched sample: the runs do not wrap past it
    roll = np.roll(unwatched, -start)
    best, best_mid, run = 0, -1, 0
    for i, u in enumerate(roll):
        run = run + 1 if u else 0
        if run > best:
            best, best_mid = run, (start + i - run // 2) % m
    return best, best_mid


@dataclass(frozen=True)
class WatchNow:
    """One tick's watch: the samples' ``points (m, 2)`` and ``age (m,)``, the widest unwatched
    arc (``arc`` m, its middle sample ``arc_mid``, -1: none), the boundary's length and the
    ideal refresh time for the live robots."""

    t: float
    points: np.ndarray
    age: np.ndarray
    arc: float
    arc_mid: int
    perimeter: float
    ideal: float

    @property
    def age_max(self) -> float:
        return float(self.age.max())


class BoundaryWatch:
    """The boundary's watch over a mission (see the module docstring): ``observe`` each tick,
    then :meth:`summary`."""

    def __init__(self, shape: Shape, radius: float, robots: int, omega: float, v_max: float,
                 samples: int = WATCH_SAMPLES) -> None:
        if radius <= 0 or samples < 3 or robots < 1:
            raise ValueError("radius > 0, samples >= 3 and robots >= 1 needed")
        self.shape, self.radius, self.samples = shape, float(radius), samples
        self.omega, self.v_max = float(omega), float(v_max)
        self._inside = np.zeros((samples, robots), bool)  # sample i within r of robot j
        self._seen = np.full(samples, np.nan)  # last tick watched
        self._visit = np.full(samples, np.nan)  # last visit's time
        self._visitor = np.full(samples, -1)  # and its robot
        self._t0: float | None = None
        self.refresh_t: list[np.ndarray] = []  # the time each refresh ended (a visit) ...
        self.refresh: list[np.ndarray] = []  # ... and its length
        self.series: list[tuple[float, float, float, float, float]] = []  # t, age max, arc,
        # ideal, perimeter
        self.last: WatchNow | None = None

    def observe(self, t: float, q: np.ndarray, p: np.ndarray, ring: list[int]) -> WatchNow:
        """Tick at mission time ``t``: the true shape ``q``, true positions ``p (N, 2)`` (by
        robot id), the live ``ring``."""
        if self._t0 is None:
            self._t0 = t
        pts, perimeter = boundary_by_arc(self.shape, q, self.samples)
        now = np.zeros_like(self._inside)
        if ring:
            d = np.linalg.norm(pts[:, None, :] - p[ring][None, :, :], axis=-1)
            now[:, ring] = d <= self.radius
        ideal = ideal_refresh(perimeter, len(ring), self.omega, self.v_max)
        entered = now & ~self._inside
        rows = np.arange(self.samples)
        known = self._visitor >= 0
        again = np.zeros(self.samples, bool)
        again[known] = entered[rows[known], self._visitor[known]]
        others = entered.copy()
        others[rows[known], self._visitor[known]] = False
        age_before = t - np.where(np.isnan(self._seen), self._t0, self._seen)
        visited = others.any(axis=1) | (again & (age_before >= ideal / 2)) | (
            ~known & entered.any(axis=1))
        self._visitor[visited] = np.where(others[visited].any(axis=1),
                                          np.argmax(others[visited], axis=1),
                                          np.argmax(entered[visited], axis=1))
        prev = self._visit[visited]
        done = ~np.isnan(prev)
        if done.any():
            self.refresh.append(t - prev[done])
            self.refresh_t.append(np.full(int(done.sum()), t))
        self._visit[visited] = t
        watched = now.any(axis=1)
        self._seen[watched] = t
        self._inside = now
        age = t - np.where(np.isnan(self._seen), self._t0, self._seen)
        run, mid = widest_run(~watched)
        w = WatchNow(t, pts, age, run * perimeter / self.samples, mid, perimeter, ideal)
        self.series.append((t, w.age_max, w.arc, w.ideal, perimeter))
        self.last = w
        return w

    def _open(self) -> np.ndarray:
        """The refreshes still open at the last tick: samples not watched now, since their
        last visit (or the start, never visited)."""
        if self.last is None:
            return np.zeros(0)
        assert self._t0 is not None
        t = self.last.t
        since = np.where(np.isnan(self._visit), self._t0, self._visit)
        return (t - since)[self.last.age > 0]

    def refreshes(self, t_from: float = -math.inf, t_to: float = math.inf) -> np.ndarray:
        """The refresh times of the visits in ``[t_from, t_to]`` (and, when ``t_to`` is past
        the last tick, the open ones: a sample unvisited since is a refresh not over yet)."""
        if not self.refresh:
            done = np.zeros(0)
        else:
            ts, xs = np.concatenate(self.refresh_t), np.concatenate(self.refresh)
            done = xs[(ts >= t_from) & (ts <= t_to)]
        if self.last is not None and t_to >= self.last.t:
            return np.concatenate([done, self._open()])
        return done

    def window(self, t0: float, span: float) -> dict[str, Any]:
        """The refreshes that end in ``[t0, t0 + span]``, against the ideal there."""
        xs = self.refreshes(t0, t0 + span)
        ideal = [s[3] for s in self.series if t0 <= s[0] <= t0 + span]
        worst = float(xs.max()) if len(xs) else None
        ideal_s = float(np.mean(ideal)) if ideal else None
        return {"t": t0, "span_s": span, "refresh_worst_s": worst, "ideal_s": ideal_s,
                "worst_over_ideal": (worst / ideal_s if worst is not None and ideal_s
                                     and math.isfinite(ideal_s) else None)}

    def summary(self, marks: dict[str, list[float]] | None = None) -> dict[str, Any]:
        """The mission's figures; ``marks``: event times by kind (``estop``, ``failure``),
        each with its window (:meth:`window`, three ideal refresh times long)."""
        xs = self.refreshes()  # (with the open ones: the worst counts a sample still waiting)
        done = np.concatenate(self.refresh) if self.refresh else np.zeros(0)
        ser = np.asarray(self.series, float).reshape(-1, 5)
        ideal = ser[:, 3][np.isfinite(ser[:, 3])]
        ideal_s = float(ideal.mean()) if len(ideal) else None
        worst = float(xs.max()) if len(xs) else None
        mean = float(done.mean()) if len(done) else None
        out: dict[str, Any] = {
            "radius_m": self.radius, "samples": self.samples,
            "refresh_worst_s": worst, "refresh_mean_s": mean, "ideal_s": ideal_s,
            "worst_over_ideal": worst / ideal_s if worst is not None and ideal_s else None,
            "mean_over_ideal": mean / ideal_s if mean is not None and ideal_s else None,
            "age_max_s": float(ser[:, 1].max()) if len(ser) else None,
            "unwatched_arc_max_m": float(ser[:, 2].max()) if len(ser) else None,
            "unwatched_arc_mean_m": float(ser[:, 2].mean()) if len(ser) else None,
            "perimeter_m": [float(ser[:, 4].min()), float(ser[:, 4].max())] if len(ser)
            else None,
            "never_visited": int(np.isnan(self._visit).sum()),
        }
        turn = 2.0 * math.pi / abs(self.omega) if self.omega else math.inf
        if len(ser) and ser[-1, 0] - ser[0, 0] > 2 * turn:  # the ring spread, turned, turns on
            steady = self.refreshes(ser[0, 0] + turn)
            out["steady"] = {"from_s": float(ser[0, 0] + turn),
                             "refresh_worst_s": float(steady.max()) if len(steady) else None,
                             "worst_over_ideal": (float(steady.max()) / ideal_s
                                                  if len(steady) and ideal_s else None)}
        span = 3.0 * ideal_s if ideal_s else 0.0
        for kind, times in (marks or {}).items():
            out[f"after_{kind}"] = [self.window(t, span) for t in times]
        return out


def watch_of(scen: Scenario) -> BoundaryWatch:
    """The scenario's watch: its radius (:attr:`core.model.config.Scenario.watch_radius`), the
    team's size, angular speed and speed limit."""
    team = scen.team
    return BoundaryWatch(scen.shape.shape, scen.watch_radius, team.robots, team.omega,
                         team.v_max)
