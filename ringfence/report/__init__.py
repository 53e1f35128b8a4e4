"""``ringfence report RUN_DIR [--out DIR]``: figures and a table of a finished run.

Writes ``map.png`` (Fig. 3 analogue), ``replanning.png`` (Fig. 4), ``errors.png`` (Fig. 5)
and ``report.md`` into ``--out`` (default the run directory). Matplotlib runs headless (the
Agg canvas, no pyplot, no display). A run directory that lacks a file the report needs raises
:class:`ReportError` naming the file and why. Progress goes to stderr once the report has
taken more than a second.
"""

from __future__ import annotations

import io
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from ringfence.report.data import ReportError, RunData, load_run
from runtime.files import write_atomic

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["ReportError", "make_report", "load_run", "RunData"]

QUIET_FOR = 1.0  # s before progress lines appear


class Progress:
    """Step messages on ``stream``, shown only once ``QUIET_FOR`` seconds have passed."""

    def __init__(self, stream: TextIO | None = None, quiet_for: float = QUIET_FOR) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.monotonic()
        self.quiet_for = quiet_for
        self.current: str | None = None
        self.shown = False
        self._lock = threading.Lock()
        self._timer = threading.Timer(quiet_for, self._wake)
        self._timer.daemon = True
        self._timer.start()

    def _print(self, text: str) -> None:
        print(f"ringfence report: {text} ({time.monotonic() - self.t0:.1f} s)",
              file=self.stream, flush=True)

    def _wake(self) -> None:
        with self._lock:
            self.shown = True
            if self.current is not None:
                self._print(self.current)

    def step(self, text: str) -> None:
        """Announce a step (printed now if a second has passed, else kept)."""
        with self._lock:
            self.current = text
            if self.shown or time.monotonic() - self.t0 >= self.quiet_for:
                self.shown = True
                self._print(text)

    def close(self, text: str) -> None:
        self._timer.cancel()
        with self._lock:
            if self.shown:
                self._print(text)


def _save(fig_fn: Callable[[RunData], Figure], run: RunData, path: Path) -> None:
    buf = io.BytesIO()
    fig_fn(run).savefig(buf, format="png")  # a bare Figure renders with Agg: no pyplot
    write_atomic(path, buf.getvalue())


def make_report(run_dir: str | Path, out: str | Path | None = None,
                progress: Progress | None = None) -> list[Path]:
    """Write the figures and ``report.md``; returns their paths (report.md last)."""
    prog = progress or Progress()
    try:
        prog.step(f"reading {run_dir}")
        run = load_run(run_dir)
        out_dir = Path(out) if out is not None else Path(run_dir)
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ReportError(f"{out_dir}: cannot create the output directory ({e})") from None
        prog.step("loading matplotlib")
        import matplotlib

        matplotlib.use("Agg")
        from ringfence.report.mapfig import draw_map
        from ringfence.report.table import render
        from ringfence.report.timefigs import draw_errors, draw_replanning
        from ringfence.report.watchfig import draw_watch

        written = []
        for name, fn in (("map.png", draw_map), ("replanning.png", draw_replanning),
                         ("errors.png", draw_errors), ("watch.png", draw_watch)):
            prog.step(f"drawing {name}")
            try:
                _save(fn, run, out_dir / name)
            except OSError as e:
                raise ReportError(f"{out_dir / name}: cannot write it ({e})") from None
            written.append(out_dir / name)
        md = out_dir / "report.md"
        try:
            write_atomic(md, render(run, [p.name for p in written]))
        except OSError as e:
            raise ReportError(f"{md}: cannot write it ({e})") from None
        written.append(md)
        prog.close(f"wrote {len(written)} files to {out_dir}")
        return written
    finally:
        prog._timer.cancel()
