"""Run outputs shared by ``ringfence sim``, the world process and ``ringfence run``.

The summary JSON (non-finite floats become null) and the per robot per tick metrics CSV. They
live in ``world`` because the world process, which must not import ``ringfence``, writes them.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable
from typing import IO

from runtime.files import write_atomic, write_json

# x, y: the robot's true position (the referee's truth, not the noisy estimate it was sent);
# the tick's boundary watch (the same on every robot's row, world.watch): the longest a
# boundary sample has gone unwatched, the widest unwatched arc (m), the ideal refresh time
METRICS_HEADER = ("t", "robot", "e_rho", "e_drho", "e_phi", "clearance", "x", "y",
                  "watch_age_max", "unwatched_arc", "watch_ideal")


def clean(x):
    """``x`` as JSON-able data: non-finite floats None, numpy values plain."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    if hasattr(x, "item"):
        return clean(x.item())
    return x


def write_summary(path: str | os.PathLike, summary: dict) -> None:
    """Write atomically so a reader never sees half a summary."""
    write_json(path, clean(summary), indent=2)


def write_metrics(path: str | os.PathLike, rows: Iterable[tuple]) -> None:
    """The per robot per tick CSV, atomically."""
    def write(f: IO[str]) -> None:
        w = csv.writer(f)
        w.writerow(METRICS_HEADER)
        for r in rows:
            w.writerow([f"{r[0]:.3f}", r[1], *(f"{x:.6g}" for x in r[2:])])

    write_atomic(path, write)


def read_metrics(path: str | os.PathLike) -> list[dict]:
    """Rows as dicts keyed by the file's own header (``robot`` int, the rest float)."""
    with open(path, newline="") as f:
        return [{k: (int(v) if k == "robot" else float(v)) for k, v in row.items()}
                for row in csv.DictReader(f)]
