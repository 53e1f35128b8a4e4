"""``ringfence batch``: the spec read, its cases expanded, the done ones skipped, the rest run
on a local pool or a Dask cluster with a progress bar, each row appended as it comes, then the
report (:mod:`ringfence.batch.report`).

Exit codes: 0 when every case has a row (whatever the cases' outcomes, which the report
tells), 2 for a bad spec (the file, the field and why) before anything runs, 130 when
interrupted (Ctrl-C, SIGTERM: the cases in flight are ended and have no row, a re-run runs
them; the report of the rows so far is written, marked partial).
"""

from __future__ import annotations

import datetime as dt
import glob
import logging
import os
import shlex
import sys
from pathlib import Path
from typing import Any

from ringfence.batch import pool, report, results
from ringfence.batch.cases import Case, expand
from ringfence.batch.spec import Spec, SpecError, load
from ringfence.batch.stats import success

log = logging.getLogger("ringfence batch")
RESULTS = "results.csv"


def cases_of(spec: Spec, spec_path: str) -> list[Case]:
    """The spec's cases: patterns relative to the spec's directory (shown relative to the
    working directory when under it), team sizes from the configs."""
    from core.model.config import ConfigError
    from core.model.config import load as load_config

    base = Path(spec_path).resolve().parent

    def matches(pat: str) -> list[str]:
        full = pat if os.path.isabs(pat) else str(base / pat)
        return [_shown(p) for p in sorted(glob.glob(full, recursive=True))]

    def robots_of(config: str) -> int:
        try:
            return load_config(config).team.robots
        except (ConfigError, OSError) as e:
            raise SpecError(spec_path, "cases", f"config {config}: {e}") from None

    try:
        return expand(spec, matches, robots_of)
    except SpecError:
        raise
    except ValueError as e:
        raise SpecError(spec_path, "", str(e)) from None


def _shown(p: str) -> str:
    rel = os.path.relpath(p)
    return p if rel.startswith("..") else rel


def _progress(quiet: bool) -> Any:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(TextColumn("[bold]cases"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                    TextColumn("ETA"), TimeRemainingColumn(),
                    console=Console(stderr=True), disable=quiet)


def main(spec_path: str, *, jobs: int | None, out: str | None, scheduler: str | None,
         quiet: bool = False) -> int:
    try:
        spec = load(spec_path)
        cases = cases_of(spec, spec_path)
    except SpecError as e:
        log.error("%s", e)
        return 2
    out_dir = Path(out or f"runs/batch-{spec.name}")
    path = out_dir / RESULTS
    try:
        done = results.done_ids(path)
        app = results.Appender(path)
    except (ValueError, OSError) as e:
        log.error("%s", e)
        return 2
    todo = [c for c in cases if c.id not in done]
    jobs = jobs or os.cpu_count() or 1
    where = f"the Dask cluster at {scheduler}" if scheduler else f"{jobs} local jobs"
    log.info("%d cases, %d done already, %d to run on %s; results: %s", len(cases),
             len(cases) - len(todo), len(todo), where, path)
    from ringfence.viewing import Interrupted, signals_raise_interrupted

    counts = {"ok": 0, "failed": 0, "error": 0}
    stopped = False
    try:
        with _progress(quiet) as prog, \
                signals_raise_interrupted():
            task = prog.add_task("cases", total=len(todo), info="")

            def on_row(row: dict[str, Any]) -> None:
                app.add(row)
                key = ("error" if row["status"] != "ok" else
                       "ok" if success(row) else "failed")
                counts[key] += 1
                prog.update(task, advance=1, info=f"success {counts['ok']}, failed "
                            f"{counts['failed']}, crashed/hung {counts['error']}")

            if scheduler:
                pool.run_dask(todo, scheduler, on_row)
            else:
                pool.run_local(todo, jobs, on_row)
    except (KeyboardInterrupt, Interrupted):
        log.error("interrupted: the finished cases are in %s; run again to go on", path)
        stopped = True
    except pool.PoolError as e:
        log.error("%s", e)
        return 2
    finally:
        app.close()
    write_report(cases, path, out_dir, spec.name, partial=stopped, spec_path=spec_path)
    return 130 if stopped else 0


def write_report(cases: list[Case], path: Path, out_dir: Path, name: str, *, partial: bool,
                 spec_path: str) -> None:
    """The report of the spec's rows in the results file, in the cases' order."""
    rank = {c.id: i for i, c in enumerate(cases)}
    rows = sorted((r for r in results.read_rows(path) if r["case"] in rank),
                  key=lambda r: rank[r["case"]])
    command = shlex.join(["ringfence", "batch", *sys.argv[2:]]) if sys.argv[1:2] == [
        "batch"] else f"ringfence batch {spec_path}"
    title = f"Batch {name}" + (f" (partial: {len(rows)} of {len(cases)} cases)"
                               if partial else "")
    for f in report.write(rows, out_dir, title=title, command=command,
                          date=dt.date.today().isoformat()):
        print(f)
