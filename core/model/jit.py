"""The compiled kernels' one switch: numba's ``njit`` with the project's settings.

The planner's inner loops (DIMT of one state pair, the exact ellipse-vs-obstacles test of one
configuration) run millions of times on arrays of a few elements, where numpy's per-call
overhead dominates (docs/measured.md, "Planner"); numba compiles them to loops. Settings:

* ``cache=True``: compiled code is kept on disk, so a robot process loads it instead of
  compiling (the launcher imports the kernel modules before it starts the robots, the image
  build does too, so processes started together never compile in parallel). The cache lives
  in ``$NUMBA_CACHE_DIR`` (default ``${XDG_CACHE_HOME:-~/.cache}/ringfence/numba``) under a
  key of the kernels' sources (:func:`_cache_dir`): numba checks only the
  defining file of a kernel, not the files of the helpers it inlines, so an edit of
  ``geometry.py`` would otherwise leave the compiled ``ellipse_hits`` stale. Where nothing
  is writable the kernels compile in memory at every start (slower, still correct);
* ``error_model="numpy"``: division by zero gives inf/NaN like numpy (no exception check);
* no ``fastmath``: IEEE arithmetic, so results are reproducible and match the numpy reference
  formulas (and ruckig, to 1e-9) bit for bit where the operations are the same.

Explicit signatures (layout ``A``: any strides, so broadcast views go in without copies)
compile at import, once per machine thanks to the cache.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

#: The modules whose compiled code the cache holds: this one, the modules defining kernels and
#: the helpers they inline. A kernel module not listed here fails ``tests/unit/test_jit.py``.
KERNEL_MODULES = ("core/model/jit.py", "core/model/geometry.py", "core/model/ellipse_hits.py",
                  "core/model/star_hits.py", "core/model/trajectory.py",
                  "core/planner/dimt_1d.py", "core/planner/dimt.py", "core/planner/nearest.py",
                  "core/planner/rrt_kernels.py")


def _cache_dir() -> str:
    """``base/<key>``: ``base`` from ``$NUMBA_CACHE_DIR`` (kept, as given, for child
    processes in ``$RINGFENCE_NUMBA_BASE``), ``key`` a digest of :data:`KERNEL_MODULES`."""
    base = (os.environ.get("RINGFENCE_NUMBA_BASE") or os.environ.get("NUMBA_CACHE_DIR")
            or os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"),
                            "ringfence", "numba"))
    root = Path(__file__).resolve().parents[2]
    digest = hashlib.blake2b(digest_size=8)
    for rel in KERNEL_MODULES:
        digest.update(rel.encode())
        digest.update(root.joinpath(rel).read_bytes())
    os.environ["RINGFENCE_NUMBA_BASE"] = base
    return os.path.join(base, digest.hexdigest())


os.environ["NUMBA_CACHE_DIR"] = _cache_dir()  # for numba's config and for child processes

import numba  # noqa: E402

numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]  # (numba may have been imported first)

_SETTINGS = {"error_model": "numpy", "nogil": True}


def njit(signature: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit`` with the project's settings and an explicit signature (compiled now)."""

    def compile_(fn: Callable[..., Any]) -> Any:
        try:
            return numba.njit(signature, cache=True, **_SETTINGS)(fn)
        except RuntimeError as err:  # "cannot cache function ...: no locator available"
            if "cannot cache" not in str(err):
                raise
            return numba.njit(signature, cache=False, **_SETTINGS)(fn)

    return compile_


#: ``numba.njit`` for helpers called only from other kernels (inlined into their caller,
#: whose cache entry holds them).
helper = numba.njit(inline="always", **_SETTINGS)

#: Input array types of the kernels' signatures: float64, any strides (views, broadcasts).
R1 = numba.types.Array(numba.float64, 1, "A", readonly=True)
R2 = numba.types.Array(numba.float64, 2, "A", readonly=True)


COMPILE_NOTICE = "ringfence: compiling the planner's kernels (numba; once per machine, ~10 s) ..."


@contextlib.contextmanager
def compile_notice(after_s: float = 1.5) -> Iterator[None]:
    """Say on stderr that the kernels are being compiled when the enclosed imports take longer
    than ``after_s`` (the first run on a machine: ~8 s; later runs load the cache)."""
    timer = threading.Timer(after_s, lambda: print(COMPILE_NOTICE, file=sys.stderr, flush=True))
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
