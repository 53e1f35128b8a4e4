"""Intruders: the scenario's ``[[intruders]]`` moved and judged by the world from its truth
(docs/watch.md). Pure; the robots never know of them.

An intruder appears at its ``start`` at mission time ``at`` and walks a straight line at its
``speed``: toward its ``target`` (none: the shape's centre then), or, ``widest_gap``, toward the
middle of the widest unwatched arc the fence shows at that moment (:class:`world.watch.WatchNow`),
and on past it. It is *detected* the first tick a live robot's true position is within the watch
radius of it; it *breached* the fence when it crosses the true boundary (its side of it changes)
before it was detected. Either ends it; one still out at the mission's end is ``undecided``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from core.model.config import Intruder
from core.model.shapes import Shape
from core.wire.events import EventKind
from world.watch import WatchNow


@dataclass
class _Walker:
    """One intruder under way: where it is, where it goes, which side of the boundary."""

    spec: Intruder
    pos: np.ndarray
    step: np.ndarray  # per tick
    inside: bool
    state: str = "moving"  # moving | detected | breached


class Intruders:
    """Every intruder of a scenario (see the module docstring)."""

    def __init__(self, specs: tuple[Intruder, ...], shape: Shape, radius: float,
                 dt: float) -> None:
        self.specs, self.shape, self.radius, self.dt = specs, shape, float(radius), dt
        self.walkers: dict[int, _Walker] = {}
        self.outcome: dict[int, dict[str, Any]] = {}

    def tick(self, t: float, q: np.ndarray, p: np.ndarray, ring: list[int],
             watch: WatchNow) -> list[dict[str, Any]]:
        """At mission time ``t`` (true shape ``q``, true positions ``p`` by robot id, the live
        ``ring``, this tick's watch): start the intruders due, move the others one tick, judge;
        the events."""
        out: list[dict[str, Any]] = []
        for i, spec in enumerate(self.specs):
            if i not in self.walkers and i not in self.outcome and t >= spec.at - 1e-9:
                self.walkers[i] = self._start(spec, q, watch)
        robots = p[ring] if ring else np.zeros((0, 2))
        for i, w in list(self.walkers.items()):
            if t > w.spec.at + 1e-9:
                w.pos = w.pos + w.step
            near = (np.linalg.norm(robots - w.pos, axis=1) <= self.radius) if len(robots) \
                else np.zeros(0, bool)
            inside = bool(self.shape.contains(w.pos, q))
            kind = None
            if near.any():
                kind, w.state = EventKind.INTRUDER_DETECTED, "detected"
            elif inside != w.inside:
                kind, w.state = EventKind.INTRUDER_BREACHED, "breached"
            if kind is None:
                continue
            del self.walkers[i]
            ev: dict[str, Any] = {"t": t, "kind": kind, "intruder": i,
                                  "after_s": round(t - w.spec.at, 9),
                                  "x": float(w.pos[0]), "y": float(w.pos[1])}
            if near.any():
                ev["by"] = [ring[j] for j in np.flatnonzero(near)]
            self.outcome[i] = ev
            out.append(ev)
        return out

    def _start(self, spec: Intruder, q: np.ndarray, watch: WatchNow) -> _Walker:
        pos = np.asarray(spec.start, float)
        nc = self.shape.n_c
        if spec.strategy == "widest_gap" and watch.arc_mid >= 0:
            target = watch.points[watch.arc_mid]
        elif spec.target is not None:
            target = np.asarray(spec.target, float)
        else:
            target = np.asarray(q[nc:nc + 2], float)
        d = target - pos
        norm = float(np.hypot(*d))
        step = np.zeros(2) if norm < 1e-12 else d / norm * spec.speed * self.dt
        return _Walker(spec, pos, step, bool(self.shape.contains(pos, q)))

    def positions(self) -> dict[str, np.ndarray]:
        """Where each intruder is now: under way (``moving``) and where each was judged
        (``detected``, ``breached``), as ``(k, 2)`` arrays."""
        out = {"moving": [w.pos for w in self.walkers.values()],
               "detected": [], "breached": []}
        for e in self.outcome.values():
            out["detected" if e["kind"] == EventKind.INTRUDER_DETECTED else "breached"].append(
                (e["x"], e["y"]))
        return {k: np.asarray(v, float).reshape(-1, 2) for k, v in out.items()}

    def summary(self) -> dict[str, Any]:
        """Declared, detected, breached, undecided, and the times to detection."""
        det = [e for e in self.outcome.values() if e["kind"] == EventKind.INTRUDER_DETECTED]
        n = len(self.specs)
        return {"declared": n, "detected": len(det),
                "breached": sum(1 for e in self.outcome.values()
                                if e["kind"] == EventKind.INTRUDER_BREACHED),
                "undecided": n - len(self.outcome),
                "time_to_detection_s": sorted(e["after_s"] for e in det)}
