"""A robot's part of the recording: what robot ``i`` believes.

Every ``ROW_PERIOD`` s of mission time (after its command is sent, so the answer to the world
is not delayed; the world logs the truth every tick): its noisy position ``p̂_i``, its ring
links (segments from ``p̂_i`` to the points ``Φ(φ_{i∓1}, τ(t))`` of the boundary where its
neighbours are; their ids under ``ring/<i>``, on change) and its controller errors
``e_ρ, e_δρ, e_φ`` (Eq. 11). At most every ``tree_period`` s of mission time: its DIMT-RRT tree
as one batch of segments node → child in ``(x, y)``. Its events as ``TextLog``. Rows are
buffered and sent as columns (:mod:`viz.columns`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr

from core.model.shapes import Shape
from core.ports import AgentViz, safe
from viz import style
from viz.columns import Batch
from viz.recording import TIMELINE, close_recording
from viz.world_log import event_text

TREE_PERIOD = 1.0  # s of mission time between two tree logs
ROW_PERIOD = 0.1  # s of mission time between two rows of pose, links and errors (10 Hz)
MAX_TREE_SEGMENTS = 20000


class AgentLog(AgentViz):
    """Logs robot ``rid``'s own view to ``rec``."""

    def __init__(self, rec: rr.RecordingStream, rid: int, shape: Shape, robots: int, *,
                 tree_period: float = TREE_PERIOD, row_period: float = ROW_PERIOD) -> None:
        self.rec = rec
        self.rid = rid
        self.shape = shape
        self.tree_period = tree_period
        self.row_period = row_period
        self._next_row = -np.inf
        self._next_tree = -np.inf
        self._tree_key: tuple[int, int] = (-1, -1)
        colour = style.robot_colours(max(robots, rid + 1))[rid]
        self._colour = colour
        self._pose = style.agent_path(rid, "pose")
        self._links = style.agent_path(rid, "links")
        self._tree = style.agent_path(rid, "tree")
        self._ring = f"ring/{rid}"
        self._neighbours: tuple[int | None, ...] = ()
        self._errors = [style.error_path(k, rid) for k in style.ERR_KINDS]
        for path in self._errors:
            rec.log(path, rr.SeriesLines(names=[f"robot {rid}"], colors=[colour]), static=True)
        rec.log(self._pose, rr.Points2D.from_fields(colors=[colour], radii=0.5,
                                                    labels=[f"p̂{rid}"]), static=True)
        rec.log(self._links, rr.LineStrips2D.from_fields(colors=[(*colour, 160)], radii=0.08),
                static=True)
        self._batch = Batch(rec)
        self._t = 0.0

    @safe
    def tick(self, t: float, p_hat: np.ndarray, q: np.ndarray, e_rho: float, e_drho: float,
             e_phi: float, phi_nb: tuple[float, float], neighbours: tuple[int | None, ...],
             planner: Any) -> None:
        if t + 1e-9 < self._next_row:
            return
        self._next_row = t + self.row_period
        b = self._batch
        p_hat = np.asarray(p_hat, float).reshape(2)
        b(self._pose, rr.Points2D).add(t, 1, positions=[p_hat])
        ends = self.shape.boundary(np.asarray(q, float), phi=np.asarray(phi_nb, float))
        b(self._links, rr.LineStrips2D).add(t, 2, strips=[np.stack([p_hat, e]) for e in ends])
        if neighbours[:2] != self._neighbours:  # the ring links' ids, on change
            self._neighbours = tuple(neighbours[:2])
            self.rec.set_time(TIMELINE, duration=t)
            self.rec.log(self._ring, rr.TextDocument(
                f"robot {self.rid}: prev {neighbours[0]}, next {neighbours[1]}"))
        for path, v in zip(self._errors, (e_rho, e_drho, e_phi), strict=True):
            b(path, rr.Scalars).add(t, 1, scalars=[float(v)])
        if t >= self._next_tree:
            self._next_tree, self._t = t + self.tree_period, t
            self.tree(planner)
        b.due(t)  # (after the tree: it is written with the rows)

    def tree(self, planner: Any) -> None:
        """The tree as segments ``(M, 2, 2)`` (skipped when it did not change)."""
        stats = getattr(planner, "stats", None)
        key = (int(getattr(planner, "size", -1)), int(getattr(stats, "resets", -1)))
        if key == self._tree_key:
            return
        self._tree_key = key
        self.rec.set_time(TIMELINE, duration=self._t)
        segs = np.asarray(planner.segments(), float)[-MAX_TREE_SEGMENTS:]
        self.rec.log(self._tree, rr.LineStrips2D(segs, colors=[style.TREE], radii=0.05))

    @safe
    def event(self, kind: str, t: float, fields: dict[str, Any]) -> None:
        if t >= 0:
            self.rec.set_time(TIMELINE, duration=t)
        text, level = event_text({"kind": kind, **fields})
        self.rec.log(f"{style.EVENTS}/robot_{self.rid}", rr.TextLog(text, level=level))

    def close(self) -> None:
        try:
            self._batch.flush()
        finally:
            close_recording(self.rec)
