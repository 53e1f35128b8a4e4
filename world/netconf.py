"""Zenoh session configuration shared by the world and the robot processes.

Peer mode; by default multicast scouting is off and peers find each other through explicit
``connect`` endpoints plus gossip (a full mesh), which works everywhere (tests, CI, containers).
"""

from __future__ import annotations

import gc
import json
from collections.abc import Sequence

import zenoh


def zenoh_config(
    *,
    listen: Sequence[str],
    connect: Sequence[str],
    multicast: bool = False,
    lease_ms: int = 1000,
    keep_alive: int = 4,
    gossip: bool = True,
    config_file: str | None = None,
) -> zenoh.Config:
    """A peer-mode config. Explicit arguments override what ``config_file`` says.

    ``lease_ms`` is the lease *this* process announces: a frozen process is noticed by the
    others after its own lease, so 1000 ms gives a SIGSTOP detection within ~1 s.
    ``keep_alive`` is the number of keep-alives sent per lease. With ``multicast=False``,
    peers find each other through ``connect`` endpoints plus gossip (full mesh).
    """
    if lease_ms <= 0 or keep_alive <= 0:
        raise ValueError("lease_ms and keep_alive must be positive")
    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast)))
    conf.insert_json5("scouting/gossip/enabled", json.dumps(bool(gossip)))
    conf.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
    conf.insert_json5("transport/link/tx/keep_alive", str(int(keep_alive)))
    return conf


def quiet_gc() -> None:
    """Make Python's cyclic GC rare in a long-running process: the start-up objects are frozen
    out of it and collections of the young generation happen 100x less often (a tick allocates
    many short-lived, acyclic objects; measured ~3% of a robot's CPU went to the collector)."""
    gc.collect()
    gc.freeze()
    gc.set_threshold(70_000, 20, 100)
