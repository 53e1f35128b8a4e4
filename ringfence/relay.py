"""The delaying TCP relay of ``--hosts netns`` (``python -m ringfence.relay``), in the run's hub.

Every TCP connection between two hosts of the run is redirected here by the hub's ``nat``
table (:mod:`runtime.netns`). The relay reads where it was going (``SO_ORIGINAL_DST``),
connects there, and passes each chunk it reads on after the link's one-way delay, drawn per
chunk uniformly in ``delay ± jitter``, never before the chunk ahead of it (a TCP stream keeps its
order: a chunk waits for the one ahead, so the jitter never reorders bytes). Both legs have
``TCP_NODELAY``, as Zenoh's own sockets do. It exits when the launcher (``--parent-pid``) is
gone, and on SIGTERM writes its figures (``--stats``: connections, bytes and the delays it
applied per link).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import random
import signal
import socket
import struct
import sys
import time
from typing import Any

from runtime.pids import pid_alive

SO_ORIGINAL_DST = 80
CHUNK = 65536


def deliver_at(now: float, last: float, delay_ms: float, jitter_ms: float, u: float) -> float:
    """When a chunk read at ``now`` is written on: ``now + delay ± jitter`` (``u`` in [0, 1)
    picks where in the band), not before the chunk ahead (``last``)."""
    return max(last, now + (delay_ms + (2.0 * u - 1.0) * jitter_ms) / 1000.0)


def original_dst(sock: socket.socket) -> tuple[str, int]:
    raw = sock.getsockopt(socket.SOL_IP, SO_ORIGINAL_DST, 16)
    port = struct.unpack("!H", raw[2:4])[0]
    return socket.inet_ntoa(raw[4:8]), port


class Relay:
    def __init__(self, links: dict[str, dict[str, float]], seed: int = 0) -> None:
        self.links = links
        self.rng = random.Random(seed)
        self.stats: dict[str, dict[str, Any]] = {}

    def _stat(self, key: str) -> dict[str, Any]:
        return self.stats.setdefault(key, {"connections": 0, "bytes": 0, "chunks": 0,
                                           "delay_sum_ms": 0.0, "delay_max_ms": 0.0})

    async def handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        sock = writer.get_extra_info("socket")
        src = writer.get_extra_info("peername")[0]
        try:
            dst, port = original_dst(sock)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            r2, w2 = await asyncio.open_connection(dst, port)
            w2.get_extra_info("socket").setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            writer.close()
            return
        self._stat(f"{src}-{dst}")["connections"] += 1
        await asyncio.gather(self.pipe(reader, w2, f"{src}-{dst}"),
                             self.pipe(r2, writer, f"{dst}-{src}"), return_exceptions=True)

    async def pipe(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                   key: str) -> None:
        link = self.links.get(key, {})
        delay, jitter = link.get("delay_ms", 0.0), link.get("jitter_ms", 0.0)
        st = self._stat(key)
        queue: asyncio.Queue[tuple[float, bytes] | None] = asyncio.Queue()
        loop = asyncio.get_running_loop()

        async def send() -> None:
            while (item := await queue.get()) is not None:
                at, data = item
                if (wait := at - loop.time()) > 0:
                    await asyncio.sleep(wait)
                writer.write(data)
                await writer.drain()

        sender = asyncio.create_task(send())
        last = 0.0
        try:
            while data := await reader.read(CHUNK):
                now = loop.time()
                last = deliver_at(now, last, delay, jitter, self.rng.random())
                applied = (last - now) * 1000.0
                st["bytes"] += len(data)
                st["chunks"] += 1
                st["delay_sum_ms"] += applied
                st["delay_max_ms"] = max(st["delay_max_ms"], applied)
                queue.put_nowait((last, data))
        except OSError:
            pass
        finally:
            queue.put_nowait(None)
            with contextlib.suppress(Exception):
                await sender
            with contextlib.suppress(Exception):
                writer.close()


async def serve(args: argparse.Namespace) -> None:
    links = json.loads(open(args.links).read()) if args.links else {}
    relay = Relay(links, seed=args.seed)
    server = await asyncio.start_server(relay.handle, "0.0.0.0", args.port, reuse_address=True)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    print(json.dumps({"ready": args.port}), flush=True)
    while not stop.is_set():
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(stop.wait(), 0.5)
        if args.parent_pid and not pid_alive(args.parent_pid):
            break
    server.close()
    if args.stats:
        with open(args.stats, "w") as f:
            json.dump({"links": relay.stats, "t": time.time()}, f, indent=1)
    return True


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ringfence.relay", description=__doc__)
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--links", help="JSON: {\"<src>-<dst>\": {delay_ms, jitter_ms}}")
    p.add_argument("--stats", help="write the figures here at the end")
    p.add_argument("--parent-pid", type=int)
    p.add_argument("--seed", type=int, default=0)
    asyncio.run(serve(p.parse_args(argv)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
