"""The world's part of the recording: the truth.

Static: the bounds, the known obstacles, the goal shape ``Φ(φ, q_f)``. On change: the unknown
obstacles not yet sensed and those sensed by some robot (distinct colours), the committed plan
``τ`` (its centre's path and a few outlines of the shape along it). Every tick: the true
boundary ``Φ(φ, τ(t))``, the true robot positions (one ``Points2D``), the referee's
``e_ρ, e_δρ, e_φ`` per robot id (NaN once it left the ring) and the clearance; trails every
few ticks. Events as ``TextLog``. Per-tick rows are buffered and sent as columns
(:mod:`viz.columns`): a few ``send_columns`` calls per second of mission time. Every few
ticks: the boundary's samples coloured by the time since each was watched (green: now, red: an
ideal refresh time or more, :mod:`world.watch`) and the intruders (orange under way, green
detected, dark red breached).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
import rerun as rr

from core.model.config import Scenario
from core.model.geometry import Obstacle
from core.model.referee import TickMeasure
from core.model.trajectory import Plan
from core.ports import WorldViz, safe
from viz import style
from viz.columns import Batch
from viz.recording import TIMELINE, close_recording

BOUNDARY_SAMPLES = 96  # points of a shape outline
TRAIL_EVERY = 10  # ticks between two trail updates
TRAIL_SECONDS = 15.0  # length of a trail in mission time
PLAN_OUTLINES = 6  # outlines of the shape drawn along a plan
PLAN_SAMPLES = 200  # points of the centre's path
CIRCLE_SAMPLES = 48
_WARN = {"collision", "tick_deadline", "plan_barrier_timeout", "robot_behind", "no_plan",
         "plan_late", "fault_skipped"}
_ERROR = {"robot_killed", "robot_frozen", "robot_lost", "robot_missing"}


def obstacle_strip(o: Obstacle) -> np.ndarray:
    """A closed strip ``(k, 2)`` of an obstacle's outline."""
    if o.kind == "circle":
        a = np.linspace(0.0, 2 * np.pi, CIRCLE_SAMPLES + 1)
        return o.center + o.radius * np.stack([np.cos(a), np.sin(a)], -1)
    return style.closed(np.asarray(o.vertices, float))


def event_text(ev: dict[str, Any]) -> tuple[str, str]:
    """``(text, level)`` of an event dict ``{"kind": ..., "t": ..., ...}``."""
    kind = str(ev.get("kind", "?"))
    rest = {k: v for k, v in ev.items() if k not in ("kind", "t")}
    text = kind + ("" if not rest else " " + " ".join(f"{k}={v}" for k, v in rest.items()))
    level = "ERROR" if kind in _ERROR else "WARN" if kind in _WARN else "INFO"
    return text[:500], level


class WorldLog(WorldViz):
    """Logs the truth of one run to ``rec`` (see the module docstring for what and when)."""

    def __init__(self, rec: rr.RecordingStream, scen: Scenario) -> None:
        self.rec = rec
        self.scen = scen
        self.shape = scen.shape.shape
        self.n = scen.team.robots
        self._phi = np.linspace(0.0, 2 * np.pi, BOUNDARY_SAMPLES, endpoint=False)
        self._colours = style.robot_colours(self.n)
        self._plan: Plan | None = None
        self._sensed: set[int] = set()
        self._obstacles_logged = False
        self._ticks = 0
        maxlen = max(2, int(TRAIL_SECONDS / (scen.world.dt * TRAIL_EVERY)))
        self._trail: deque[np.ndarray] = deque(maxlen=maxlen)
        self._batch = Batch(rec)
        self._static()

    def _outline(self, q: np.ndarray) -> np.ndarray:
        return style.closed(self.shape.boundary(q, phi=self._phi))

    def _static(self) -> None:
        rec, scen = self.rec, self.scen
        x0, y0, x1, y1 = scen.world.bounds
        rec.log(style.BOUNDS, rr.LineStrips2D(
            [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]], colors=[style.GREY]),
            static=True)
        known = [obstacle_strip(o) for o in scen.world.obstacles if o.known]
        rec.log(style.OBSTACLES_KNOWN, rr.LineStrips2D(known, colors=[style.GREY], radii=0.3),
                static=True)
        rec.log(style.GOAL, rr.LineStrips2D([self._outline(scen.shape.goal)],
                                            colors=[style.GOLD], radii=0.2), static=True)
        names = [f"robot {r}" for r in range(self.n)]
        for kind in style.ERR_KINDS:
            rec.log(style.truth_path(kind), rr.SeriesLines(names=names,
                                                           colors=self._colours), static=True)
        rec.log(style.truth_path("clearance"), rr.SeriesLines(names=["clearance"]), static=True)
        rec.log(style.SHAPE, rr.LineStrips2D.from_fields(colors=[style.BLUE], radii=0.25),
                static=True)
        rec.log(style.ROBOTS, rr.Points2D.from_fields(radii=0.8), static=True)

    def _obstacles(self, seen: list[list[Obstacle]]) -> None:
        """The unknown obstacles: not yet sensed vs sensed by some robot, logged on change."""
        fresh = {o.id for row in seen for o in row if not o.known} - self._sensed
        if self._obstacles_logged and not fresh:
            return
        self._sensed |= fresh
        self._obstacles_logged = True
        unknown = [o for o in self.scen.world.obstacles if not o.known]
        hidden = [obstacle_strip(o) for o in unknown if o.id not in self._sensed]
        sensed = [obstacle_strip(o) for o in unknown if o.id in self._sensed]
        self.rec.log(style.OBSTACLES_UNKNOWN, rr.LineStrips2D(hidden, colors=[style.RED],
                                                              radii=0.3))
        self.rec.log(style.OBSTACLES_SENSED, rr.LineStrips2D(sensed, colors=[style.ORANGE],
                                                             radii=0.4))

    def _plan_changed(self, plan: Plan) -> None:
        """The committed τ: the centre's path and ``PLAN_OUTLINES`` shapes along it."""
        self._plan = plan
        nc = self.shape.n_c
        ts = np.linspace(plan.t0, plan.tf, PLAN_SAMPLES)
        q = plan.state(ts)[0]
        self.rec.log(style.PLAN_CENTRE, rr.LineStrips2D([q[:, nc:nc + 2]],
                                                        colors=[style.PURPLE], radii=0.25))
        qk = plan.state(np.linspace(plan.t0, plan.tf, PLAN_OUTLINES))[0]
        outlines = style.closed(self.shape.boundary(qk, phi=self._phi))
        self.rec.log(style.PLAN_OUTLINES, rr.LineStrips2D(outlines, colors=[(*style.PURPLE, 90)],
                                                          radii=0.1))

    @safe
    def watch(self, t: float, now: Any, intruders: dict[str, np.ndarray]) -> None:
        if self._ticks % TRAIL_EVERY:
            return
        rec = self.rec
        rec.set_time(TIMELINE, duration=t)
        scale = now.ideal if np.isfinite(now.ideal) and now.ideal > 0 else max(now.age_max, 1.0)
        f = np.clip(now.age / scale, 0.0, 1.0)[:, None]
        colours = (1 - f) * np.array(style.GREEN) + f * np.array(style.RED[:3])
        rec.log(style.WATCH, rr.Points2D(now.points, colors=colours.astype(np.uint8),
                                         radii=0.3))
        pts, cols = [], []
        for state, colour in (("moving", style.ORANGE), ("detected", style.GREEN),
                              ("breached", style.DARK_RED)):
            pts.append(intruders[state])
            cols += [colour] * len(intruders[state])
        if cols:
            rec.log(style.INTRUDERS, rr.Points2D(np.concatenate(pts), colors=cols, radii=0.7))

    @safe
    def tick(self, t: float, q: np.ndarray, p: np.ndarray, ring: list[int],
             measure: TickMeasure, plan: Plan, seen: list[list[Obstacle]]) -> None:
        rec = self.rec
        rec.set_time(TIMELINE, duration=t)
        self._obstacles(seen)
        if plan is not self._plan:
            self._plan_changed(plan)
        b = self._batch
        b(style.SHAPE, rr.LineStrips2D).add(t, 1, strips=[self._outline(q)])
        b(style.ROBOTS, rr.Points2D).add(t, len(ring), positions=p[ring],
                                          colors=self._colours[ring],
                                          labels=[str(r) for r in ring])
        for kind in style.ERR_KINDS:
            full = np.full(self.n, np.nan)
            full[measure.robots] = getattr(measure, kind)
            b(style.truth_path(kind), rr.Scalars).add(t, self.n, scalars=full)
        b(style.truth_path("clearance"), rr.Scalars).add(t, 1, scalars=[measure.clearance])
        b.due(t)
        if self._ticks % TRAIL_EVERY == 0:
            self._trail.append(p.copy())
            if len(self._trail) > 1:
                trail = np.stack(self._trail, 1)  # (N, T, 2)
                rec.log(style.TRAILS, rr.LineStrips2D(trail[ring], colors=self._colours[ring],
                                                      radii=0.1))
        self._ticks += 1

    @safe
    def event(self, ev: dict[str, Any]) -> None:
        """One of the world's own events (robots log theirs themselves)."""
        t = ev.get("t")
        if isinstance(t, int | float) and t >= 0:
            self.rec.set_time(TIMELINE, duration=float(t))
        text, level = event_text(ev)
        self.rec.log(f"{style.EVENTS}/world", rr.TextLog(text, level=level))

    def close(self) -> None:
        try:
            self._batch.flush()
        finally:
            close_recording(self.rec)
