"""The compiled kernels' one switch: numba's ``njit`` with the project's settings.

The planner's inner loops (DIMT of one state pair, the exact ellipse-vs-obstacles test of one
configuration) run millions of times on arrays of a few elements, where numpy's per-call
overhead (1–5 µs per ufunc) dominates; numba compiles them to loops. Settings:

* ``cache=True``: compiled code is kept beside the source (``__pycache__``), so a robot process
  loads it instead of compiling (the launcher imports the kernel modules before it starts the
  robots, the image build does too, so processes started together never compile in parallel);
* ``error_model="numpy"``: division by zero gives inf/NaN like numpy (no exception check);
* no ``fastmath``: IEEE arithmetic, so results are reproducible and match the numpy reference
  formulas (and ruckig, to 1e-9) bit for bit where the operations are the same.

Explicit signatures (layout ``A``: any strides, so broadcast views go in without copies)
compile at import, once per machine thanks to the cache.
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

import numba


def njit(signature: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit`` with the project's settings and an explicit signature."""
    return numba.njit(signature, cache=True, error_model="numpy", nogil=True)



#: ``numba.njit`` for helpers called only from other kernels (compiled with their caller).
helper = numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")

#: Input array types of the kernels' signatures: float64, any strides (views, broadcasts).
R1 = numba.types.Array(numba.float64, 1, "A", readonly=True)
R2 = numba.types.Array(numba.float64, 2, "A", readonly=True)


@contextlib.contextmanager
def compile_notice(after_s: float = 1.5) -> Iterator[None]:
    """Say on stderr that the kernels are being compiled when the enclosed imports take longer
    than ``after_s`` (the first run on a machine: ~8 s; later runs load the cache)."""
    timer = threading.Timer(after_s, lambda: print(
        "ringfence: compiling the planner's kernels (numba; once per machine, ~10 s) ...",
        file=sys.stderr, flush=True))
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
