"""A robot's wire work per tick at N = 30 in realtime, through a real ``RingNode`` (its Zenoh
publishers are recorders: no network), signed as the runs are:

    PYTHONPATH=. python bench/bench_seam.py            # this code
    PYTHONPATH=<a checkout of 51cdd57> python bench/bench_seam.py   # the code before the seam

Per round of 20 ticks (the traffic ``bench_run.py --only realtime30`` counts per robot): 20
world ticks and 40 neighbour states in, 4 bids bundles told to me and 4 to my other neighbour,
one winner by both ways round; per tick my state and my command out, and 4 bundles of mine a
round. It counts what the robot's loop thread spends on it: the inbox, the envelopes, the
signatures (checking and signing) and reading every body, including, for the code before the
typed seam (dict bodies; detected), the core's second reading of each body (``msg.read``). The
process's CPU time per tick, the best of 5 runs of 60 rounds.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from agent.net import RingNode
from core.model.config import load
from core.model.geometry import circle
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire import relay as ring
from runtime.credentials import make_credentials
from runtime.signing import RelaySeal, load_signers, load_signing_key

ROOT = Path(__file__).resolve().parents[1]
TYPED = hasattr(ring, "RelayReader")  # (the seam of 2026-12-25)
N, ME, RUN = 30, 7, "bench-seam"
ROSTER = list(range(N))
PID = msg.PlanId(0, 3, 2)
WIN = msg.Winner(1, 4, 3)
BUNDLE = msg.BidBundle(0, tuple((r, msg.Bid(1, 4, PID, 2.5, 40.0, WIN)) for r in range(10, 25)))
OBS = (circle(3, 1.0, 2.0, 3.0), circle(4, 10.0, 2.0, 3.0))


class _Recorder:
    def put(self, payload: bytes) -> None:
        pass


def _seals(tmp: Path) -> dict[int, RelaySeal]:
    ids = make_credentials(tmp, [f"robot{r}" for r in ROSTER])
    signers = load_signers(tmp / "signers.json")
    return {r: RelaySeal(RUN, signers, load_signing_key(ids[f"robot{r}"].sign_key or ""))
            for r in (0, 6, 7, 8)}


def _rounds(seals: dict[int, RelaySeal], n: int) -> list[list[tuple[str, int, bytes]]]:
    """``n`` rounds of what robot 7 hears, every relay a new one."""
    seq = [100]

    def relay(origin: int, via: int, body: msg.Body, target: int | None = None,
              hops: int = 0) -> bytes:
        seq[0] += 1
        part = ring.signed_part(origin, f"inc{origin}", seq[0], body.KIND, body.to_body(), target)
        head = ring.relay_body(origin, hops, part, seals[origin].sign(part))
        return wire.encode(ring.RELAY_KIND, head, sender=via, seq=seq[0])

    out = []
    for rnd in range(n):
        items: list[tuple[str, int, bytes]] = []
        for i in range(20):
            k = 20 * rnd + i
            tick = msg.Tick(k, k * 0.05, np.array([1.0, 2.0]), OBS if i == 0 else None, 0)
            items.append(("world", -1, msg.encode(tick, sender=-1, seq=k)))
            for nb in (6, 8):
                head = ring.state_body(f"inc{nb}", (ME, nb + (1 if nb == 8 else -1)),
                                       msg.State(k, 0.1, PID).to_body())
                items.append(("state", nb, wire.encode(ring.STATE_KIND, head, sender=nb,
                                                       seq=k)))
            if i in (2, 7, 12, 17):
                items.append(("relay", 8, relay(8, 8, BUNDLE, target=ME)))
                items.append(("relay", 8, relay(8, 8, BUNDLE, target=9)))
            if i == 5:
                first = relay(0, 6, WIN, hops=5)
                items.append(("relay", 6, first))
                head = {**wire.decode(first).body, "h": 6}
                items.append(("relay", 8, wire.encode(ring.RELAY_KIND, head, sender=8, seq=1)))
        out.append(items)
    return out


def _run(seals: dict[int, RelaySeal], rounds: list[list[tuple[str, int, bytes]]],
         ctx: msg.Ctx) -> float:
    node = RingNode(None, run_id=RUN, roster=ROSTER, me=ME, maintenance_s=None,  # type: ignore[arg-type]
                    seal=seals[ME], ctx=ctx, max_bytes=msg.PLAN_MAX_BYTES)
    node._pubs = {name: _Recorder() for name in ("state", "relay", "world")}  # type: ignore[misc]
    state, cmd = msg.State(0, 0.2, PID), msg.Cmd(0, np.array([0.1, 0.2]), PID)
    told = 0
    t0 = time.process_time()
    for items in rounds:
        for tag, rid, data in items:
            node._inbox._put(tag, rid, data)
            if tag != "world":
                continue
            res = node.poll()
            told += 1
            if TYPED:
                node.publish_state(state)
                node.send_world(cmd)
                if told % 5 == 0:
                    node.relay(BUNDLE)
                continue
            _core_reads(res, ctx)  # (what the core read again, before the seam)
            node.publish_state(state.to_body())
            node.send_world(msg.CMD, cmd.to_body())
            if told % 5 == 0:
                node.relay(msg.BIDS, BUNDLE.to_body())
    return (time.process_time() - t0) / (20 * len(rounds))


def _core_reads(res: Any, ctx: msg.Ctx) -> None:
    for m in res.world:
        msg.read(msg.Tick, m.body, ctx)
    for ns in res.states.values():
        msg.read(msg.State, ns.body, ctx)
    for r in res.relays:
        msg.read_kind(msg.RELAYS, r.kind, r.body, ctx)


def main() -> None:
    ctx = msg.Ctx(ROSTER, msg.PlanLimits.of(load(ROOT / "configs" / "small.toml").shape))
    with tempfile.TemporaryDirectory() as tmp:
        seals = _seals(Path(tmp))
    rounds = _rounds(seals, 60)
    _run(seals, rounds[:5], ctx)
    best = min(_run(seals, rounds, ctx) for _ in range(5))
    print(f"{'typed seam' if TYPED else 'before the typed seam'}: a robot's wire work per tick "
          f"at N = 30 realtime (signed): {best * 1e6:.0f} us of CPU")


if __name__ == "__main__":
    main()
