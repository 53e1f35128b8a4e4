"""Test harness: one robot's ring transport in its own OS process.

    python tests/helpers/ring_peer.py --run-id R --id I --roster 0,1,2,3,4 --connect tcp/127.0.0.1:P

Opens its own Zenoh session (listening on ``tcp/127.0.0.1:0``, connecting to ``--connect``),
runs a :class:`agent.net.RingNode`, publishes a state at ``--state-hz`` and prints one JSON
object per line on stdout (``{"ev": ...}``). Besides the team's relayed kinds, the node reads
one of its own, ``test`` (:class:`Tagged`). Commands arrive as JSON lines on stdin:

- ``{"cmd": "relay", "kind": K, "body": {...}[, "to": ID]}`` -> originate a relay of kind K
  (default ``test``; with ``to``: tell neighbour ``ID`` only, ``RingNode.tell``), prints
  ``sent``;
- ``{"cmd": "world", "body": {...}}`` -> publish a ``test`` message on ``world/from/<me>``;
- ``{"cmd": "report"}`` -> prints ``report`` (drops, declared keys, neighbours, rewires, relay
  hops, traffic);
- ``{"cmd": "quit"}`` or end of stdin -> clean shutdown, prints ``bye``.
"""

from __future__ import annotations

import argparse
import json
import queue
import signal
import sys
import threading
import time
from typing import Any

import msgspec
import zenoh

from agent.net import RewireEvent, RingNode, zenoh_config
from core.wire import messages as msg
from core.wire.fields import Body, Ctx


class Tagged(Body, frozen=True):
    """The test's own relayed message: a tag to find it by."""

    KIND = "test"
    tag: str = ""


RELAYS = {**msg.RELAYS, Tagged.KIND: Tagged}


def emit(ev: str, **fields: Any) -> None:
    """Print one event line."""
    fields["ev"] = ev
    fields["t"] = time.monotonic()
    sys.stdout.write(json.dumps(fields) + "\n")
    sys.stdout.flush()


def rewire_dict(e: RewireEvent) -> dict[str, Any]:
    """A rewire event as JSON-able fields."""
    return {
        "cause": e.cause, "robot": e.robot, "old": list(e.old), "new": list(e.new),
        "seen_at": e.seen_at, "done_at": e.done_at, "latency": e.latency,
        "added": list(e.added),
    }


def read_stdin(cmds: queue.SimpleQueue[dict[str, Any] | None]) -> None:
    """Feed stdin JSON lines into ``cmds``; None on EOF."""
    for line in sys.stdin:
        line = line.strip()
        if line:
            try:
                cmds.put(json.loads(line))
            except json.JSONDecodeError:
                emit("bad_command", line=line)
    cmds.put(None)


def main(argv: list[str] | None = None) -> int:
    """Run one peer until told to stop."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--id", type=int, required=True)
    ap.add_argument("--roster", required=True, help="comma-separated ids in ring order")
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--lease-ms", type=int, default=1000)
    ap.add_argument("--state-hz", type=float, default=20.0)
    ap.add_argument("--ready-timeout", type=float, default=10.0)
    args = ap.parse_args(argv)
    roster = [int(x) for x in args.roster.split(",")]

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    cmds: queue.SimpleQueue[dict[str, Any] | None] = queue.SimpleQueue()
    threading.Thread(target=read_stdin, args=(cmds,), daemon=True).start()

    conf = zenoh_config(listen=["tcp/127.0.0.1:0"], connect=args.connect,
                        lease_ms=args.lease_ms)
    with zenoh.open(conf) as session:
        appeared: list[int] = []
        node = RingNode(session, run_id=args.run_id, roster=roster, me=args.id,
                        on_new_neighbour=appeared.append, relays=RELAYS)
        with node:
            emit("started", id=args.id, inc=node.incarnation, nb=list(node.neighbours))
            ok = node.wait_ready(args.ready_timeout)
            emit("ready", ok=ok, nb=list(node.neighbours))
            loop(node, cmds, stop, 1.0 / args.state_hz, appeared)
    emit("bye")
    return 0


def loop(
    node: RingNode,
    cmds: queue.SimpleQueue[dict[str, Any] | None],
    stop: threading.Event,
    period: float,
    appeared: list[int],
) -> None:
    """Poll the node, publish state, print events and run commands until stopped."""
    next_state = 0.0
    linked = False
    tick = 0
    while not stop.is_set():
        now = time.monotonic()
        if now >= next_state:
            node.publish_state(msg.State(tick, 0.1 * (tick % 20), None))
            tick += 1
            next_state = now + period
        res = node.poll(timeout=min(0.005, max(0.0, next_state - time.monotonic())))
        for r in res.relays:
            emit("relay", origin=r.origin, seq=r.seq, hops=r.hops, kind=r.kind,
                 body=msgspec.to_builtins(r.msg), via=r.via, inc=r.incarnation)
        for e in res.rewires:
            emit("rewire", **rewire_dict(e))
            linked = False
        for m in res.world:
            emit("world", kind=m.kind, sender=m.sender, body=msgspec.to_builtins(m.body))
        while appeared:
            emit("new_neighbour", robot=appeared.pop(0))
        if not linked and node.ready() and node.confirmed():
            linked = True
            emit("linked", nb=list(node.neighbours))
        while True:
            try:
                cmd = cmds.get_nowait()
            except queue.Empty:
                break
            if cmd is None or cmd.get("cmd") == "quit":
                return
            run_command(node, cmd)


def run_command(node: RingNode, cmd: dict[str, Any]) -> None:
    """Execute one stdin command."""
    what = cmd.get("cmd")
    if what == "relay":
        body = msg.read_kind(RELAYS, cmd.get("kind", "test"), cmd.get("body", {}),
                             Ctx(node.roster))
        seq = node.relay(body) if cmd.get("to") is None else node.tell(cmd["to"], body)
        emit("sent", seq=seq)
    elif what == "world":
        node.send_world(Tagged(**cmd.get("body", {})))
        emit("world_sent")
    elif what == "report":
        emit(
            "report",
            inc=node.incarnation,
            nb=list(node.neighbours),
            drops=node.drops.as_dict(),
            declared=[[d.t, d.op, d.role, d.key] for d in node.declared_keys],
            queried=[k for _, k in node.queried_keys],
            rewires=[rewire_dict(e) for e in node.rewires],
            hops=node.flood.hops(),
            traffic=dict(node.traffic),
        )
    else:
        emit("bad_command", cmd=cmd)


if __name__ == "__main__":
    sys.exit(main())
