"""What the world records, appended as it happens: a world that dies (SIGKILL, a launcher gone)
leaves what it knew until then, not nothing.

``events.jsonl`` (one event a line, as recorded), ``metrics.csv`` (the referee's rows, a few
ticks at a time; rewritten whole at the end) and ``plans.jsonl`` (each plan the ledger defines,
once). At the end the world writes its summary, metrics and plans whole (atomically); what the
journal wrote stays as the record of the run's course. Every write is flushed at once; an
error writing (a full disk) stops the journal, never the run.
"""

from __future__ import annotations

import csv
import json
import logging
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any

from world.ledger import Ledger
from world.output import METRICS_HEADER, clean
from world.runfiles import PlanEntry, plan_json

log = logging.getLogger("world.journal")

EVENTS = "events.jsonl"
PLANS = "plans.jsonl"
METRICS = "metrics.csv"


class Journal:
    """The append-only record of one run in directory ``out`` (None: no journal)."""

    def __init__(self, out: Path | None) -> None:
        self._files: dict[str, IO[str]] = {}
        self._rows = 0  # metrics rows written so far
        self._plans: set[Any] = set()
        self.out = out
        if out is not None:
            try:
                out.mkdir(parents=True, exist_ok=True)
                for name in (EVENTS, PLANS, METRICS):
                    self._files[name] = open(out / name, "w", buffering=1)  # noqa: SIM115
                csv.writer(self._files[METRICS]).writerow(METRICS_HEADER)
            except OSError as err:
                self._stop(err)

    def event(self, ev: dict[str, Any]) -> None:
        self._write(EVENTS, json.dumps(clean(ev), default=str) + "\n")

    def rows(self, rows: list[tuple]) -> None:
        """The referee's rows so far: those not written yet are appended."""
        f = self._files.get(METRICS)
        new, self._rows = rows[self._rows:], len(rows)
        if f is None or not new:
            return
        try:
            w = csv.writer(f)
            for r in new:
                w.writerow([f"{r[0]:.3f}", r[1], *(f"{x:.6g}" for x in r[2:])])
            f.flush()
        except OSError as err:
            self._stop(err)

    def plans(self, keys: Iterable[Any], to_json: Callable[[Any], dict[str, Any]]) -> None:
        """Plans defined so far (their keys): those not written yet are appended, as
        ``to_json`` of the key makes them."""
        if PLANS not in self._files:
            return
        for key in keys:
            if key not in self._plans:
                self._plans.add(key)
                self._write(PLANS, json.dumps(clean(to_json(key)), default=str) + "\n")

    def flush(self, rows: list[tuple], ledger: Ledger) -> None:
        """The referee's rows and the plans the ledger believes, those new since the last
        call appended."""
        self.rows(rows)
        plans = ledger.plans
        self.plans((p for p in list(plans) if p not in ledger.doubted),
                   lambda p: plan_json(PlanEntry(p.to_wire(), plans[p].t_switch,
                                                 plans[p].plan)))

    def close(self) -> None:
        for f in self._files.values():
            try:
                f.close()
            except OSError:
                pass
        self._files = {}

    def _write(self, name: str, line: str) -> None:
        f = self._files.get(name)
        if f is None:
            return
        try:
            f.write(line)
        except OSError as err:
            self._stop(err)

    def _stop(self, err: OSError) -> None:
        log.warning("the journal stops: %s", err)
        self.close()


def read_events(out: Path) -> list[dict[str, Any]] | None:
    """The events a journal wrote in ``out`` (None: none; a torn last line is left out)."""
    try:
        text = (out / EVENTS).read_text()
    except OSError:
        return None
    events = []
    for line in text.splitlines():
        try:
            ev = json.loads(line)
        except ValueError:
            continue
        if isinstance(ev, dict):
            events.append(ev)
    return events
