"""The manifest of one ``ringfence run``: each process's settings, from the run's options.

The run options a process takes are handed down by name (:data:`runtime.options.AGENT_TAKES`,
``WORLD_TAKES``); the launcher adds what it decides per process: the run id, the resolved team
size and seed, the endpoints of the topology, the output directory, the Rerun part.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from runtime.credentials import Identity, process_name
from runtime.flags import fields_of
from runtime.manifest import VERSION, Manifest
from runtime.options import AgentSettings, RunOptions, WorldSettings
from runtime.session import Endpoints


def build_manifest(opts: RunOptions, *, run_id: str, run_dir: Path, robots: int, seed: int,
                   topology: str, world_eps: Endpoints, robot_eps: dict[int, Endpoints],
                   agent_nice: int, viz: Callable[[str], dict[str, Any]],
                   identities: dict[str, Identity] | None = None) -> Manifest:
    """The settings of the world and of every robot of this run (``identities``: each
    process's TLS files by :func:`~runtime.credentials.process_name`; none: a plain run)."""
    ids = identities or {}

    def tls(name: str) -> dict[str, Any]:
        i = ids.get(name)
        if i is None:
            return {}
        signing = {k: v for k, v in (("sign_key", i.sign_key), ("signers", i.signers))
                   if v is not None}  # (the world: its key only)
        return {"tls_ca": i.ca, "tls_cert": i.cert, "tls_key": i.key, **signing}

    mode = "router" if topology == "ring" else "peer"
    common = {"run_id": run_id, "robots": robots, "seed": seed, "out": str(run_dir),
              "zenoh_mode": mode, "parent_pid": os.getpid()}
    world = WorldSettings(**{**fields_of(WorldSettings, opts), **common,
                             "listen": world_eps.listen, "connect": world_eps.connect,
                             "pids_file": str(run_dir / "pids.json"), **viz("world"),
                             **tls(process_name(None))})
    agents = [AgentSettings(**{**fields_of(AgentSettings, opts), **common,
                               "listen": robot_eps[rid].listen,
                               "connect": robot_eps[rid].connect, "id": rid,
                               "nice": agent_nice, "die_on_win": rid in opts.kill_on_win,
                               **viz(f"robot-{rid}"), **tls(process_name(rid))})
              for rid in range(robots)]
    return Manifest(version=VERSION, run_id=run_id, world=world, agents=agents)
