"""Where the cases run: a local pool (``--jobs`` cases at once, each a process of its own) or
an existing Dask distributed cluster (``--scheduler ADDRESS``); both hand each finished row to
``on_row`` as it comes, in the caller's thread.

The local pool's threads each wait on one case's process (:func:`ringfence.batch.runner.
execute`); a Dask worker runs the same function on its machine. Ctrl-C or SIGTERM of the
batch: locally every running case is ended (:func:`runner.stop_all`) and nothing more
starts; on a cluster the pending cases are cancelled, and a case already running there ends
by its own time limit at the latest.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from typing import Any

import msgspec

from ringfence.batch import runner
from ringfence.batch.cases import Case
from ringfence.batch.results import error_row

OnRow = Callable[[dict[str, Any]], None]


class PoolError(ValueError):
    """The cases cannot be sent where asked (no Dask, no scheduler there)."""


def run_local(cases: list[Case], jobs: int, on_row: OnRow) -> None:
    """Every case on this machine, ``jobs`` at once."""
    runner.reset()
    ex = ThreadPoolExecutor(max_workers=max(1, jobs), thread_name_prefix="case")
    futures: dict[Future[dict[str, Any]], Case] = {}
    try:
        futures = {ex.submit(runner.execute, c): c for c in cases}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for f in done:
                on_row(_row(f, futures[f]))
    except BaseException:
        runner.stop_all()
        raise
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _row(f: Future[dict[str, Any]], case: Case) -> dict[str, Any]:
    try:
        return f.result()
    except runner.Interrupted:
        raise
    except Exception as e:  # (the batch's own failure to run it, not the case's)
        return error_row(case, "error", f"{type(e).__name__}: {e}", 0.0)


def run_dask(cases: list[Case], address: str, on_row: OnRow, *,
             connect_timeout: float = 30.0) -> None:
    """Every case on the Dask cluster whose scheduler is at ``address``."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise PoolError("--scheduler needs Dask: pip install -e '.[dask]'") from None
    try:
        client = Client(address, timeout=connect_timeout)
    except (OSError, TimeoutError, ValueError) as e:
        raise PoolError(f"--scheduler: no Dask scheduler at {address}: {e}") from None
    with client:
        by_key = {}
        futures = []
        batch = uuid.uuid4().hex[:8]
        for i, c in enumerate(cases):
            fut = client.submit(runner.execute, msgspec.to_builtins(c), os.getcwd(),
                                pure=False, key=f"ringfence-case-{batch}-{i}")
            by_key[fut.key] = c
            futures.append(fut)
        try:
            for fut in as_completed(futures):
                case = by_key[fut.key]
                try:
                    row = fut.result()
                except Exception as e:  # a worker lost, the function failed there
                    row = error_row(case, "error", f"{type(e).__name__}: {e}", 0.0)
                on_row(row)
        except BaseException:
            client.cancel(futures)
            raise
