"""The world's read of a robot's ``cmd`` (its per-tick answer), the way the world reads it now
(the envelope opened with the body raw, the body read once as its struct) against the way it
did (decoded to plain objects and checked, then converted), alternated.

    PYTHONPATH=. python bench/bench_intake.py [--n 20000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.wire import codec as wire  # noqa: E402
from core.wire import messages as msg  # noqa: E402
from core.wire.messages import PlanId  # noqa: E402

PAYLOAD = msg.encode(msg.Cmd(k=5, w=np.array([0.1, 0.2]), plan=PlanId(0, 3, 1)), sender=1, seq=9)
CTX = msg.Ctx(list(range(30)))


def twice() -> msg.Cmd:
    m = wire.decode(PAYLOAD, max_bytes=msg.PLAN_MAX_BYTES)
    return msg.read(msg.Cmd, m.body, CTX)


def once() -> msg.Cmd:
    _, _, _, raw = wire.open_envelope(PAYLOAD, max_bytes=msg.PLAN_MAX_BYTES)
    return msg.read(msg.Cmd, raw, CTX)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=20000)
    n = ap.parse_args().n
    a, b = once(), twice()
    assert a.k == b.k and a.plan == b.plan and np.array_equal(a.w, b.w)
    best: dict[str, float] = {}
    for f in (twice, once, twice, once):
        t0 = time.perf_counter()
        for _ in range(n):
            f()
        us = (time.perf_counter() - t0) / n * 1e6
        best[f.__name__] = min(us, best.get(f.__name__, us))
    print(f"world reads a cmd: decoded twice {best['twice']:.1f} us, once {best['once']:.1f} us "
          f"(ratio {best['twice'] / best['once']:.2f}; best of 2 x {n})")


if __name__ == "__main__":
    main()
