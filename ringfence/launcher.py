"""``ringfence run``: the world and N robots as separate OS processes over Zenoh.

The launcher checks the options (:mod:`runtime.options`) and the scenario, picks a run id (a
uuid) and a run directory, writes the run manifest there (each process's settings,
:mod:`ringfence.manifest`), starts ``python -m world``, then one ``python -m agent`` per robot
(each reads its part of the manifest), wired in one of two topologies (``runtime.session``):
``ring`` (the default: Zenoh routers, each robot linked to the world and its next ``CHORDS``
robots over TLS on loopback) or ``mesh`` (peers: the world listens on
``tls/127.0.0.1:<free port>`` or ``--listen``, robots connect to it and listen on
``tls/127.0.0.1:0``, gossip meshes them; chosen by ``--connect``, ``--listen``,
``--multicast`` or ``--zenoh-config``, which span hosts and containers). Before anyone starts
it makes the run's credentials (:mod:`runtime.credentials`: a certificate per process from the
run's CA, in ``<run dir>/credentials``, private keys 0600 and deleted at the end): every link
is mutual TLS and every process enforces the run's access control (:mod:`runtime.acl`). It
writes their pids for the world (which applies the faults at exact mission times), shows the world's
progress, and at the end merges the world's summary with the robots' reports. Whatever happens
(goal, failure, time-out, Ctrl-C, SIGTERM) every child is ended and reaped before it returns.
The viewer is :mod:`ringfence.viewing`, the merged outputs :mod:`ringfence.results`.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import logging
import math
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from queue import Empty, SimpleQueue
from typing import Any

from core.model.config import ConfigError, load
from core.model.mission import with_robots

# (importing the planner compiles its numba kernels, or loads them from the cache, here in the
# launcher, before any robot starts: processes started together never compile in parallel)
from core.planner.planning import lower_bound
from ringfence import results
from ringfence.hosts import hosts_for
from ringfence.limits import max_robots, this_machine
from ringfence.manifest import build_manifest
from ringfence.procs import Child, ProcessGroup, free_port
from ringfence.progress import RunView
from ringfence.viewing import Interrupted, Viewing, signals_raise_interrupted
from runtime.credentials import (
    CAError,
    Identity,
    load_ca,
    make_credentials,
    process_name,
    remove_dead_keys,
    remove_private_keys,
)
from runtime.files import unwritable, write_json
from runtime.flags import OptionError
from runtime.manifest import MANIFEST, write_manifest
from runtime.netns import netns_endpoints
from runtime.options import RunOptions, check_team, validated
from runtime.session import TOPOLOGIES, Endpoints, check_tls_endpoints, ring_endpoints
from world.output import write_summary
from world.summary import failsafes

__all__ = ["Launcher", "RunOptions", "agent_nice", "choose_topology"]
log = logging.getLogger("ringfence")

WORLD_STALL = 30.0  # wall s without a line from the world: it is SIGCONTed (and counted)
CREDENTIALS_SLACK = 600.0  # s a run's certificates outlive its wall limit (clocks, shutdown)
NICE_STEP = 1.25  # Linux: each nice level weighs 1.25 times less (1024 at 0, 335 at 5, 15 at 19)


def agent_nice(robots: int) -> int:
    """The robots' nice below the world's: the least ``n`` at which ``N`` robots together weigh
    no more than the world, ``1.25^n >= N`` (at most 19).

    The world simulates physics and keeps the clock. On a machine it shares with ``N`` busy
    robots at equal priority it gets ``1/(N+1)`` of the CPU, which can be less than its own
    tick needs, and then every robot waits for it at once; with the team's weight no more than
    its own it gets at least half of the machine whenever it wants it (docs/measured.md,
    "CPU per tick"). (Each process is its own autogroup: see :func:`agent.cli.lower_priority`.)
    """
    return min(19, math.ceil(math.log(max(1, robots)) / math.log(NICE_STEP) - 1e-9))


def _reader(stream: Any, out: SimpleQueue[dict[str, Any] | None]) -> None:
    """Parse the world's JSON lines into ``out``; None at the end."""
    try:
        for line in stream:
            try:
                item = json.loads(line)
            except ValueError:
                continue
            if isinstance(item, dict):
                out.put(item)
    except (OSError, ValueError):
        pass
    out.put(None)


def choose_topology(opts: RunOptions) -> str:
    """``opts.topology``, or ``ring`` unless an option that needs the peer mesh is given."""
    asks = (("--zenoh-config", opts.zenoh_config), ("--connect", opts.connect),
            ("--listen", opts.listen), ("--multicast", opts.multicast))
    meshy = [name for name, on in asks if on]
    if opts.topology is None:
        return "mesh" if meshy else "ring"
    if opts.topology not in TOPOLOGIES:
        raise ValueError(f"topology must be one of {TOPOLOGIES}, got {opts.topology!r}")
    if opts.topology == "ring" and meshy:
        raise ValueError(f"--topology ring is one host's Unix sockets; {', '.join(meshy)} "
                         "ask for --topology mesh")
    return opts.topology


def _unique_ports() -> Callable[[str], str]:
    """``name -> tls/127.0.0.1:<a free port>``, never the same port twice."""
    seen: set[int] = set()

    def ep(_name: str) -> str:
        while (port := free_port()) in seen:
            pass
        seen.add(port)
        return f"tls/127.0.0.1:{port}"
    return ep


def _connectable(ep: str) -> str:
    """An endpoint the robots can connect to for one the world listens on."""
    return ep.replace("/0.0.0.0:", "/127.0.0.1:").replace("/[::]:", "/[::1]:")




class Launcher:
    """One ``ringfence run``."""

    def __init__(self, opts: RunOptions) -> None:
        self.opts = opts = validated(opts)  # OptionError early
        self.scen = with_robots(load(opts.config), opts.robots)  # ConfigError early
        check_team(opts, self.scen.team.robots)
        self.seed = self.scen.seed if opts.seed is None else opts.seed
        self.run_id = opts.run_id or "r" + uuid.uuid4().hex[:16]
        self.run_dir = Path(opts.run_dir or Path("runs") / self.run_id)
        self.topology = choose_topology(opts)  # ValueError early
        self.hosts = hosts_for(opts, self.run_id, self.scen.team.robots)  # netns: own hosts
        if not opts.plain:
            check_tls_endpoints(opts.listen, opts.connect)
        self._check_team_size()
        for flag, out in (("--summary-json", opts.summary_json), ("--metrics", opts.metrics)):
            if out and (why := unwritable(out)):
                raise OptionError(flag, f"{out}: {why}")
        self.ca = None
        if opts.tls_ca_cert and opts.tls_ca_key:
            try:
                self.ca = load_ca(opts.tls_ca_cert, opts.tls_ca_key)
            except CAError as e:
                raise OptionError(f"--tls-ca-{e.part}", str(e)) from None
        self.identities: dict[str, Identity] = {}  # made by _start (none in a plain run)
        self.agent_nice = (agent_nice(self.scen.team.robots) if opts.agent_nice is None
                           else opts.agent_nice)
        self.sock_dir: str | None = None  # (ring) made by _start, removed by _stop
        self.procs = ProcessGroup()
        self.world: Child | None = None
        self.agents: dict[int, Child] = {}
        self.lines: SimpleQueue[dict[str, Any] | None] = SimpleQueue()
        self.timed_out = False
        self.world_stalls = 0  # times the world said nothing for WORLD_STALL s (SIGCONTed)
        self.error: str | None = None
        self.viewing = Viewing(opts.viewer, url=opts.viewer_url, rrd=opts.rrd,
                               run_dir=self.run_dir, note=self._note)

    def _check_team_size(self) -> None:
        """No more robots than this machine runs (:mod:`ringfence.limits`)."""
        n = self.scen.team.robots
        cap, why = max_robots(this_machine(), topology=self.topology, clock=self.opts.clock,
                              dt=self.scen.world.dt)
        if n > cap:
            reason = f"{n} robots are more than this machine runs: at most {cap} ({why})"
            if self.opts.robots is not None:
                raise OptionError("--robots", reason)
            raise ConfigError(self.opts.config, "team.robots", reason)

    # ------------------------------------------------------------------------------- main

    def run(self) -> int:
        """Play the mission; returns the exit code (0 = goal reached with zero collisions)."""
        interrupted_run = False
        with signals_raise_interrupted():
            try:
                self._start()
                self._watch()
            except Interrupted:
                interrupted_run = True
            except (RuntimeError, OSError) as err:  # could not start the processes
                self.error = str(err)
            finally:
                try:
                    self._stop()
                except Interrupted:
                    self.procs.kill_all()
                if interrupted_run or self.error is not None:
                    self.viewing.procs.kill_all()
        self.viewing.merge(["world", *(f"robot-{r}" for r in self.agents)])
        summary = self._summary()
        with contextlib.suppress(OSError):  # what `ringfence report` reads
            write_summary(self.run_dir / "summary.json", summary)
        if self.opts.summary_json:
            write_summary(self.opts.summary_json, summary)
        results.copy_metrics(self.run_dir, self.opts.metrics)
        if not self.opts.quiet:
            from rich.console import Console

            Console(stderr=True).print(results.result_line(summary, self.run_id, self.run_dir))
        if interrupted_run:
            return 130
        self.viewing.linger(self.opts.quiet)
        return 0 if summary["reached_goal"] and summary["collisions"] == 0 else 1

    def _start(self) -> None:
        """Write the manifest, start the world, wait until it listens, start the robots."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if self.hosts is not None:
            self.hosts.up(self.run_dir)
        if not self.opts.plain:
            names = [process_name(None), *(process_name(r) for r in range(self.scen.team.robots))]
            gone = remove_dead_keys(self.run_dir.parent, keep=self.run_dir)
            if gone:
                self._note(f"removed {len(gone)} private keys of runs that are over")
            self.identities = make_credentials(
                self.credentials_dir, names, ca=self.ca, sign=not self.opts.unsigned,
                run_id=self.run_id, validity=datetime.timedelta(
                    seconds=self._wall_limit() + CREDENTIALS_SLACK))
        self.viewing.start()
        world_eps, robot_eps = self._endpoints()
        manifest = build_manifest(self.opts, run_id=self.run_id, run_dir=self.run_dir,
                                  robots=self.scen.team.robots, seed=self.seed,
                                  topology=self.topology, world_eps=world_eps,
                                  robot_eps=robot_eps, agent_nice=self.agent_nice,
                                  viz=self.viewing.process_settings,
                                  identities=self.identities)
        path = write_manifest(self.run_dir / MANIFEST, manifest)
        # (the run id on the command line too: `ps` shows whose process it is)
        py = [sys.executable, "-m"]
        told = ["--manifest", str(path), "--run-id", self.run_id]
        self.world = self.procs.start("world", self._on_host("world", [*py, "world", *told]),
                                      self.world_log,
                                      stdout=subprocess.PIPE)
        threading.Thread(target=_reader, args=(self.world.proc.stdout, self.lines),
                         daemon=True).start()
        self._await_listening()
        for rid in range(self.scen.team.robots):
            self.agents[rid] = self.procs.start(f"robot{rid}",
                                                self._on_host(f"r{rid}", [*py, "agent", *told,
                                                                          "--id", str(rid)]),
                                                self.run_dir / f"agent-{rid}.log")
        write_json(self.run_dir / "pids.json", {
            "world": self.world.pid, "robots": {str(r): c.pid for r, c in self.agents.items()}})

    def _endpoints(self) -> tuple[Endpoints, dict[int, Endpoints]]:
        """Zenoh endpoints of the world and of each robot, for the run's topology."""
        roster = list(range(self.scen.team.robots))
        if self.hosts is not None:
            return netns_endpoints(self.hosts.plan, self.topology, roster)
        scheme = "tcp" if self.opts.plain else "tls"
        if self.topology == "ring" and not self.opts.plain:
            return ring_endpoints(_unique_ports(), roster)
        if self.topology == "ring":
            # a short fresh directory: AF_UNIX paths are short, and no two runs share one
            self.sock_dir = tempfile.mkdtemp(prefix="rf-")
            return ring_endpoints(self.sock_dir, roster)
        listen = self.opts.listen or [f"{scheme}/127.0.0.1:{free_port()}"]
        connect = [_connectable(ep) for ep in listen] + list(self.opts.connect)
        world = Endpoints(listen=list(listen), connect=list(self.opts.connect))
        return world, {r: Endpoints(listen=[f"{scheme}/127.0.0.1:0"], connect=connect)
                       for r in roster}

    def _on_host(self, host: str, cmd: list[str]) -> list[str]:
        return cmd if self.hosts is None else self.hosts.wrap(host, cmd)

    @property
    def credentials_dir(self) -> Path:
        return self.run_dir / "credentials"

    def _note(self, text: str) -> None:
        if not self.opts.quiet:
            log.info(text)

    def _await_listening(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                item = self.lines.get(timeout=0.1)
            except Empty:
                continue
            if item is None:
                raise RuntimeError(f"the world exited at start; see {self.world_log}")
            if "listening" in item:
                return
        raise RuntimeError(f"the world did not come up in {timeout:.0f} s; see {self.world_log}")

    @property
    def world_log(self) -> Path:
        return self.run_dir / "world.log"

    def _wall_limit(self) -> float:
        """Wall s the run may last (``--wall-limit``, else from the mission's time limit)."""
        o = self.opts
        limit = o.time_limit or self.scen.time_limit
        wall_limit = o.wall_limit or 120.0 + 3.0 * limit
        if self.scen.planner.budget == "cpu" and o.clock == "lockstep":  # mission time dilates:
            wall_limit += limit * self.scen.team.robots  # a CPU s per mission s per robot
        return float(wall_limit)

    def _watch(self) -> None:
        """Show progress until the world exits (or the wall-clock limit passes)."""
        assert self.world is not None
        o = self.opts
        deadline = heard = time.monotonic()
        deadline += self._wall_limit()
        title = f"ringfence run {self.scen.name} ({o.clock}, {self.scen.team.robots} robots)"
        with RunView(title, headless=o.headless, quiet=o.quiet) as view:
            while True:
                try:
                    item = self.lines.get(timeout=0.1)
                except Empty:
                    item = {}
                if item is None:
                    break
                if item:
                    view.update(item)
                    heard = time.monotonic()
                    if self.hosts is not None:
                        self.hosts.progress(item)
                elif time.monotonic() - heard > WORLD_STALL:  # (a frozen world says nothing)
                    self.world_stalls += 1
                    self.world.signal_group(signal.SIGCONT)
                    heard = time.monotonic()
                if time.monotonic() > deadline:
                    self.timed_out = True
                    break
        if self.timed_out:
            self.world.signal_group(signal.SIGCONT)  # (a frozen world takes no SIGTERM)
            self.world.signal_group(signal.SIGTERM)  # it writes its summary, stops the robots
            with contextlib.suppress(Exception):
                self.world.proc.wait(timeout=10)

    def _stop(self) -> None:
        """Let the processes finish on their own briefly, then end them all.

        The world (if still running) is asked to stop: it writes its summary and tells the
        robots to stop. A robot the world froze is resumed so it can take that stop too.
        """
        if self.world is not None and self.world.alive():
            self.world.signal_group(signal.SIGCONT)  # (a frozen world takes no SIGTERM)
            self.world.signal_group(signal.SIGTERM)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.world.proc.wait(timeout=10)
        for c in self.agents.values():
            if c.alive():
                c.signal_group(signal.SIGCONT)
        self.procs.wait_all(3.0)
        self.procs.stop_all(grace=2.0)
        self.procs.kill_all()
        if self.sock_dir is not None:  # (every process that listened there is gone)
            shutil.rmtree(self.sock_dir, ignore_errors=True)
        if self.identities:  # the certificates stay (public), the private keys go
            remove_private_keys(self.credentials_dir)
        if self.hosts is not None:  # (every process of the run is gone)
            self.hosts.down()

    def _summary(self) -> dict[str, Any]:
        """The world's summary, robot reports, drops, processes."""
        summary = results.read_world_summary(self.run_dir, {
            "scenario": self.scen.name, "clock": self.opts.clock, "run_id": self.run_id,
            "seed": self.seed, "lower_bound": lower_bound(self.scen)})  # (no world summary)
        if summary.get("end_reason") == "terminated":  # (stopped before its end: a part)
            summary["partial"], summary["partial_reason"] = True, "terminated"
        if self.timed_out:
            summary["end_reason"] = "wall_limit"
            summary["reached_goal"] = False
            summary["partial"], summary["partial_reason"] = True, "wall_limit"
        if self.error is not None:
            summary["end_reason"] = "launch_failed"
            summary["error"] = self.error
            summary["reached_goal"] = False
            summary["partial"], summary["partial_reason"] = True, "launch_failed"
        summary.update(results.agent_reports(self.run_dir, list(self.agents)))
        summary["failsafes"] = failsafes(summary.get("events") or [], [
            (a or {}).get("stats", {}).get("failsafes") for a in summary["agents"].values()])
        summary["processes"] = {
            "world": None if self.world is None else self.world.pid,
            "robots": {str(r): c.pid for r, c in self.agents.items()},
            "exit_codes": self.procs.exit_codes(),
            "viewer": [c.pid for c in self.viewing.procs.children],
            "agent_nice": self.agent_nice,
        }
        summary["run_dir"] = str(self.run_dir)
        summary["world_stalls"] = self.world_stalls
        summary["topology"] = {"kind": self.topology, "socket_dir": self.sock_dir,
                               "transport": "plain" if self.opts.plain else "mtls+acl",
                               "signed": bool(self.identities) and not self.opts.unsigned}
        summary["hosts"] = {"kind": "local"} if self.hosts is None else self.hosts.report()
        summary["viewer"] = self.viewing.choice.mode
        summary["recording"] = (None if self.viewing.recording is None
                                else str(self.viewing.recording))
        return summary
