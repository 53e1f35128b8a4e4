"""Benchmark: vectorized ``core.planner.dimt.sync_time`` against per-call ruckig (infinite jerk).

Run by hand: ``python bench/bench_dimt.py``.  Prints pairs/s for one query state against
``N`` tree nodes (n = 4 dimensions), beside ruckig solving the same kind of pairs one call
at a time in the same run, and their ratio.  No asserts.
"""

from __future__ import annotations

import time

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from core.planner.dimt import sync_time

N_DIM = 4
NODE_COUNTS = (1_000, 10_000, 100_000)
RUCKIG_PAIRS = 2_000
REPEATS = 7
WARMUP_S = 0.3


def _states(rng: np.random.Generator, m: int, vmax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = rng.uniform(-5.0, 5.0, (m, N_DIM))
    v = vmax * rng.uniform(-1.0, 1.0, (m, N_DIM))
    return q, v


def bench_vectorized(rng: np.random.Generator, m: int, vmax: np.ndarray, amax: np.ndarray) -> float:
    """Best-of-``REPEATS`` pairs/s of one ``sync_time`` call on 1 state against ``m`` nodes."""
    q_nodes, v_nodes = _states(rng, m, vmax)
    q0, v0 = _states(rng, 1, vmax)
    t_end = time.perf_counter() + WARMUP_S
    while time.perf_counter() < t_end:  # warm-up (allocator, caches, clock)
        sync_time(q0, v0, q_nodes, v_nodes, vmax, amax)
    best = np.inf
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        sync_time(q0, v0, q_nodes, v_nodes, vmax, amax)
        best = min(best, time.perf_counter() - t0)
    return m / best


def bench_ruckig(rng: np.random.Generator, m: int, vmax: np.ndarray, amax: np.ndarray) -> float:
    """Best-of-``REPEATS`` pairs/s of ruckig, one ``calculate`` call per pair (objects reused)."""
    q_nodes, v_nodes = _states(rng, m, vmax)
    q0, v0 = _states(rng, 1, vmax)
    inp = InputParameter(N_DIM)
    inp.current_position = q0[0].tolist()
    inp.current_velocity = v0[0].tolist()
    inp.current_acceleration = [0.0] * N_DIM
    inp.target_acceleration = [0.0] * N_DIM
    inp.max_velocity = vmax.tolist()
    inp.max_acceleration = amax.tolist()
    inp.max_jerk = [float("inf")] * N_DIM
    otg = Ruckig(N_DIM)
    traj = Trajectory(N_DIM)
    targets_q = q_nodes.tolist()
    targets_v = v_nodes.tolist()
    failures = 0
    best = np.inf
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for tq, tv in zip(targets_q, targets_v, strict=True):
            inp.target_position = tq
            inp.target_velocity = tv
            if otg.calculate(inp, traj) != Result.Working:
                failures += 1
            _ = traj.duration
        best = min(best, time.perf_counter() - t0)
    if failures:
        print(f"  (ruckig reported {failures} failures)")
    return m / best


def main() -> None:
    rng = np.random.default_rng(12345)
    vmax = np.array([1.0, 1.5, 2.0, 0.8])
    amax = np.array([2.0, 1.0, 3.0, 0.5])
    rk = bench_ruckig(rng, RUCKIG_PAIRS, vmax, amax)
    print(f"DIMT sync_time benchmark, n = {N_DIM}, 1 state against N nodes (best of {REPEATS})")
    print(f"ruckig per-call (inf jerk, {RUCKIG_PAIRS} calls): {rk:,.0f} pairs/s")
    print()
    print(f"{'nodes':>10} | {'dimt pairs/s':>14} | {'ruckig pairs/s':>14} | {'ratio':>7}")
    print("-" * 55)
    for m in NODE_COUNTS:
        vec = bench_vectorized(rng, m, vmax, amax)
        print(f"{m:>10,} | {vec:>14,.0f} | {rk:>14,.0f} | {vec / rk:>6.1f}x")


if __name__ == "__main__":
    main()
