"""Per-tick rows buffered and sent as columns: one ``send_columns`` per entity per flush.

A ``log`` call is costly (docs/measured.md) and a tick logs a handful of entities per process,
every tick. Buffering the rows of ``FLUSH_PERIOD`` s of mission time and sending
each entity's as one column batch costs about one ``log`` call per entity per flush. Each
flush also waits (at most ``FLUSH_WAIT`` s of wall time) until the recording's pipeline has
written what was logged so far, so a process that is SIGKILLed loses at most the last
``FLUSH_PERIOD`` s of mission time (in lockstep, mission time runs many times faster than the
SDK's own batching would write it).
"""

from __future__ import annotations

import logging
from collections import defaultdict
from typing import Any

import numpy as np
import rerun as rr

from viz.recording import TIMELINE

log = logging.getLogger(__name__)

FLUSH_PERIOD = 1.0  # s of mission time between two flushes (the live view's extra latency)
FLUSH_WAIT = 0.25  # s of wall time a flush waits at most for the pipeline to write
_LISTS = {"strips", "labels"}  # fields passed on as lists (ragged or strings)


class Columns:
    """Rows of one entity of archetype ``kind`` (``rr.Points2D``, ``rr.Scalars``, ...)."""

    def __init__(self, rec: rr.RecordingStream, path: str, kind: Any) -> None:
        self.rec = rec
        self.path = path
        self.kind = kind
        self.times: list[float] = []
        self.lengths: list[int] = []
        self.fields: dict[str, list[Any]] = defaultdict(list)

    def add(self, t: float, n: int = 1, **fields: Any) -> None:
        """One row at ``sim_time = t`` holding ``n`` instances; each field gives ``n`` values."""
        self.times.append(t)
        self.lengths.append(n)
        for k, v in fields.items():
            self.fields[k].extend(v)

    def flush(self) -> None:
        if not self.times:
            return
        data = {k: (v if k in _LISTS else np.asarray(v)) for k, v in self.fields.items()}
        cols = self.kind.columns(**data).partition(self.lengths)
        self.rec.send_columns(self.path, [rr.TimeColumn(TIMELINE, duration=self.times)], cols)
        self.times, self.lengths = [], []
        self.fields = defaultdict(list)


class Batch:
    """The buffered entities of one process, flushed together every ``period`` s of sim_time."""

    def __init__(self, rec: rr.RecordingStream, period: float = FLUSH_PERIOD) -> None:
        self.rec = rec
        self.period = period
        self.entities: dict[str, Columns] = {}
        self._next = -np.inf
        self._slow = False  # a flush's wait timed out (said once; no waits after it)

    def __call__(self, path: str, kind: Any) -> Columns:
        """The buffer of ``path`` (created on first use)."""
        col = self.entities.get(path)
        if col is None:
            col = self.entities[path] = Columns(self.rec, path, kind)
        return col

    def due(self, t: float) -> None:
        """Flush if ``period`` passed since the last flush (call after adding tick ``t``), and
        wait (bounded) until the pipeline wrote it."""
        if t >= self._next:
            self._next = t + self.period
            self.flush()
            try:  # (once a wait timed out, e.g. a slow live viewer: started, not waited for)
                self.rec.flush(timeout_sec=0.0 if self._slow else FLUSH_WAIT)
            except Exception as err:
                if not self._slow:
                    self._slow = True
                    log.warning("the recording is slow to write (%s); no longer waiting for "
                                "it", err)

    def flush(self) -> None:
        for col in self.entities.values():
            col.flush()
