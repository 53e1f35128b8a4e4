"""Round trip of a plan relay and a neighbour state through the wire: build, encode, decode, read.

    PYTHONPATH=. python bench/bench_wire.py

``ring``: what the processes do, the ring's relay envelope (unsigned; signing costs:
``bench/bench_tls.py --only sign``) and state envelope built and read by
:mod:`core.wire.relay` (the reader's memory of relays off: every copy read); ``typed``: the
bare message structs read straight from the bytes, no ring envelope. (A revision before the
typed seam of 2026-12-25: run its own copy.)
Times are this process's CPU time (the best of 7), so other programs on the machine matter less.
"""

from __future__ import annotations

import time
import timeit
from pathlib import Path

import numpy as np

from core.model.config import load
from core.model.trajectory import Plan
from core.wire import messages as msg
from core.wire import relay

ROOT = Path(__file__).resolve().parents[1]
ROSTER = list(range(8))
SEGMENTS = 40


def a_plan() -> Plan:
    sc = load(ROOT / "configs" / "small.toml").shape
    acc = np.zeros((SEGMENTS, 4))
    acc[::2, 1], acc[1::2, 1] = 0.2, -0.2
    return Plan.from_controls(0.0, sc.start, np.zeros(4), np.full(SEGMENTS, 0.5), acc)


def main() -> None:
    plan = a_plan()
    limits = msg.PlanLimits.of(load(ROOT / "configs" / "small.toml").shape)
    pid = msg.PlanId(0, 3, 2)

    ctx = msg.Ctx(ROSTER, limits)
    pm = msg.PlanMsg(pid, plan.digest(), None, 0.0, plan.cost(), "first", plan)

    reader = relay.RelayReader(ROSTER, 1, ctx, max_bytes=msg.PLAN_MAX_BYTES, memory=0)

    def plan_ring() -> object:
        signed = relay.signed_part(2, "abc", 5, msg.PLAN, pm)
        r = reader.read(2, relay.relay_payload(2, 9, 2, 0, signed))
        assert r is not None
        return r.msg

    def state_ring() -> object:
        payload = relay.state_payload(2, 9, "abc", (1, 3), msg.State(17, 1.25, pid))
        return relay.parse_state(2, payload, 0.0, ctx).state

    states = {"state": msg.State}

    def plan_typed() -> object:
        return msg.decode(msg.encode(pm, sender=2, seq=9), msg.RELAYS, ctx,
                          max_bytes=msg.PLAN_MAX_BYTES).body

    def state_typed() -> object:
        return msg.decode(msg.encode(msg.State(17, 1.25, pid), sender=2, seq=9), states,
                          ctx).body

    cases = [("ring plan", plan_ring, 2000), ("ring state", state_ring, 20000),
             ("typed plan", plan_typed, 2000), ("typed state", state_typed, 20000)]
    for name, f, n in cases:
        best = min(timeit.Timer(f, timer=time.process_time).repeat(number=n, repeat=7)) / n
        print(f"{name:12s} round trip: {best * 1e6:7.1f} us (CPU)")


if __name__ == "__main__":
    main()
