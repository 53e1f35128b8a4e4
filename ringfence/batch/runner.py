"""One case, run as its replay command in a process of its own, with a time limit.

:func:`execute` is what a local pool's thread and a Dask worker both call: it starts
``python -m ringfence.cli <the case's arguments> --summary-json ...`` in a session of its own
(a temporary directory for its outputs), waits up to the case's ``timeout`` and returns the
case's row: its summary's figures, or its error (the exit code and the end of its stderr, or
the time-out). A hung case is ended politely (SIGTERM: a ``run`` ends its world and robots),
then its process group is SIGKILLed. :func:`stop_all` ends every case still running in this
process (Ctrl-C, SIGTERM of the batch).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import msgspec

from ringfence.batch.cases import Case
from ringfence.batch.results import error_row, row_of
from ringfence.procs import child_env

GRACE = 10.0  # s a case has after SIGTERM before its group is SIGKILLed
TAIL = 600  # characters of a failed case's stderr kept in its row

_live: set[subprocess.Popen[bytes]] = set()
_lock = threading.Lock()
_stopping = threading.Event()


class Interrupted(Exception):
    """The batch is being stopped: the case has no row (a re-run runs it again)."""


def _end(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM the case's group, then SIGKILL it after :data:`GRACE` s."""
    for sig, wait in ((signal.SIGTERM, GRACE), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            continue
        if sig == signal.SIGTERM:  # (what it left in its group)
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        return


def reset() -> None:
    """A new batch in this process may start cases again (after :func:`stop_all`)."""
    _stopping.clear()


def stop_all() -> None:
    """End every case running in this process; no new one starts."""
    _stopping.set()
    with _lock:
        live = list(_live)
    threads = [threading.Thread(target=_end, args=(p,)) for p in live]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def command(case: Case, summary: Path, run_dir: Path) -> list[str]:
    out = [sys.executable, "-m", "ringfence.cli", *case.args(), "--summary-json", str(summary)]
    out += ["--quiet"] if case.engine == "sim" else ["--run-dir", str(run_dir)]
    return out


def execute(case_data: dict[str, Any] | Case, cwd: str | None = None) -> dict[str, Any]:
    """Run one case (a :class:`Case` or its dict, as a Dask worker gets it) and return its
    row; raises :class:`Interrupted` when the batch is being stopped. ``cwd``: the batch's
    directory, where the case's relative paths point (on a worker where it does not exist:
    the worker's own)."""
    case = case_data if isinstance(case_data, Case) else msgspec.convert(case_data, Case)
    if _stopping.is_set():
        raise Interrupted(case.id)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="ringfence-batch-") as tmp:
        d = Path(tmp)
        summary, err = d / "summary.json", d / "stderr.log"
        with err.open("wb") as ef:
            proc = subprocess.Popen(command(case, summary, d / "run"), stdin=subprocess.DEVNULL,
                                    stdout=subprocess.DEVNULL, stderr=ef,
                                    start_new_session=True, env=child_env(),
                                    cwd=cwd if cwd and os.path.isdir(cwd) else None)
            with _lock:
                _live.add(proc)
            try:
                code = proc.wait(case.timeout)
            except subprocess.TimeoutExpired:
                code = None
                _end(proc)
            finally:
                with _lock:
                    _live.discard(proc)
        wall = time.monotonic() - t0
        if _stopping.is_set():
            raise Interrupted(case.id)
        if code is None:
            return error_row(case, "timeout", f"no end within the time limit of "
                             f"{case.timeout:g} s (killed)", wall)
        try:
            data = json.loads(summary.read_text())
        except (OSError, ValueError):
            tail = err.read_text(errors="replace")[-TAIL:].strip()
            return error_row(case, "error", f"exit {code}, no summary: {tail}", wall)
        return row_of(case, data, wall)
