"""What identity at the transport costs per message: two Zenoh sessions (the world's and robot
1's identities) bounce a small message back and forth over loopback, plain TCP, mutual TLS, and
mutual TLS with the run's access control in both sessions. By hand:

    python bench/bench_tls.py [--n 3000] [--bytes 200] [--rounds 3]

Prints per mode the median round trip and the CPU of both sessions per message (process CPU,
every Zenoh thread included, over the messages sent and received: each round trip is two).
The modes run alternately, ``--rounds`` times each, the median of the rounds reported: the host
is noisy. ``bench/bench_run.py --only tls`` gives the same comparison on a whole lockstep run.
"""

from __future__ import annotations

import argparse
import socket
import statistics
import tempfile
import threading
import time
from pathlib import Path

import zenoh

from core.wire.keys import RunKeys
from runtime.acl import access_control
from runtime.credentials import make_credentials
from runtime.session import zenoh_config

RUN = "benchtls"


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def bounce(mode: str, creds: dict, n: int, size: int) -> tuple[float, float]:
    """``(median round trip s, CPU s per message)`` of ``n`` round trips in ``mode``."""
    keys = RunKeys(RUN)
    port = _port()
    scheme = "tcp" if mode == "plain" else "tls"
    acl = access_control(RUN, 2) if mode == "mtls+acl" else None
    ident = (lambda name: None) if mode == "plain" else creds.get
    world = zenoh.open(zenoh_config(listen=[f"{scheme}/127.0.0.1:{port}"], connect=[],
                                    identity=ident("world"), acl=acl))
    robot = zenoh.open(zenoh_config(listen=[], connect=[f"{scheme}/127.0.0.1:{port}"],
                                    identity=ident("robot1"), acl=acl))
    try:
        got = threading.Event()
        to_robot = world.declare_publisher(keys.world_to(1))
        world.declare_subscriber(keys.world_from(1), lambda s: to_robot.put(s.payload))
        robot.declare_subscriber(keys.world_to(1), lambda s: got.set())
        to_world = robot.declare_publisher(keys.world_from(1))
        deadline = time.monotonic() + 10
        while not to_world.matching_status.matching:
            assert time.monotonic() < deadline, f"{mode}: never linked"
            time.sleep(0.01)
        time.sleep(0.2)
        payload = bytes(size)
        rtts = []
        cpu0 = time.process_time()
        for _ in range(n):
            got.clear()
            t0 = time.perf_counter()
            to_world.put(payload)
            if not got.wait(2.0):
                raise RuntimeError(f"{mode}: a message was lost")
            rtts.append(time.perf_counter() - t0)
        cpu = time.process_time() - cpu0
        return statistics.median(rtts), cpu / (2 * n)
    finally:
        robot.close()
        world.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=3000, help="round trips per mode and round")
    ap.add_argument("--bytes", type=int, default=200, help="payload size")
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    modes = ("plain", "mtls", "mtls+acl")
    with tempfile.TemporaryDirectory() as tmp:
        creds = make_credentials(Path(tmp), ["world", "robot1"])
        out: dict[str, list[tuple[float, float]]] = {m: [] for m in modes}
        for _ in range(a.rounds):
            for m in modes:
                out[m].append(bounce(m, creds, a.n, a.bytes))
    for m in modes:
        rtt = statistics.median(r for r, _ in out[m])
        cpu = statistics.median(c for _, c in out[m])
        print(f"{m:9s} {a.bytes} B: round trip median {rtt * 1e6:.0f} us, CPU {cpu * 1e6:.1f} us "
              f"per message (both ends; {a.rounds} rounds of {a.n})")


if __name__ == "__main__":
    main()
