"""``ringfence run``: the world and N robots as separate OS processes over Zenoh.

The launcher picks a run id (a uuid) and a run directory, starts ``python -m world``, then one
``python -m agent`` per robot, wired in one of two topologies (``runtime.session``): ``ring`` (the
default: Zenoh routers, each robot linked to the world and its next ``CHORDS`` robots over Unix
sockets in a fresh directory of its own, removed at the end) or ``mesh`` (peers: the world
listens on ``tcp/127.0.0.1:<free port>`` or ``--listen``, robots connect to it and listen on
``tcp/127.0.0.1:0``, gossip meshes them; chosen by ``--connect``, ``--listen``,
``--multicast`` or ``--zenoh-config``, which span hosts and containers), writes their pids
for the world (which applies the faults at exact mission times), shows the world's progress,
and at the end merges the world's summary with the robots' reports. Whatever happens (goal,
failure, time-out, Ctrl-C, SIGTERM) every child is ended and reaped before it returns.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from queue import Empty, SimpleQueue
from typing import Any

from core.model.config import load
from core.model.mission import with_robots

# (importing the planner compiles its numba kernels, or loads them from the cache, here in the
# launcher, before any robot starts: processes started together never compile in parallel)
from core.planner.planning import lower_bound
from ringfence.procs import Child, ProcessGroup, free_port
from ringfence.progress import RunView
from runtime.session import TOPOLOGIES, Endpoints, ring_endpoints
from viz import viewer
from world.faults import FaultSpec
from world.output import write_summary

NICE_STEP = 1.25  # Linux: each nice level weighs 1.25 times less (1024 at 0, 335 at 5, 15 at 19)


def agent_nice(robots: int) -> int:
    """The robots' nice below the world's: the least ``n`` at which ``N`` robots together weigh
    no more than the world, ``1.25^n >= N`` (at most 19).

    The world simulates physics and keeps the clock. On a machine it shares with ``N`` busy
    robots at equal priority it gets ``1/(N+1)`` of the CPU, less than its own tick needs at
    N = 30 on 2 cores (~6 ms of each 50 ms): every robot then waits for it at once. With the
    team's weight no more than its own, it gets at least half of the machine whenever it
    wants it, and it wants ~6% of it. (Each process is its own autogroup: see
    :func:`agent.cli.lower_priority`.)
    """
    return min(19, math.ceil(math.log(max(1, robots)) / math.log(NICE_STEP) - 1e-9))


class Interrupted(Exception):
    """SIGINT / SIGTERM / SIGHUP reached the launcher."""


@dataclass
class RunOptions:
    config: str
    robots: int | None = None
    seed: int | None = None
    clock: str = "lockstep"
    headless: bool = False
    quiet: bool = False  # no live view and no final line (benchmarks)
    kills: list[FaultSpec] = field(default_factory=list)
    freezes: list[FaultSpec] = field(default_factory=list)
    summary_json: str | None = None
    metrics: str | None = None
    time_limit: float | None = None
    settle: float = 0.0
    zenoh_config: str | None = None
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    multicast: bool = False
    topology: str | None = None  # "ring" | "mesh"; None: ring unless the options above ask mesh
    lease_ms: int = 1000
    agent_nice: int | None = None  # None: agent_nice(robots)
    tick_deadline: float = 1.0
    nb_wait: float = 0.5
    drop_rate: float = 0.0
    kill_on_win: list[int] = field(default_factory=list)
    run_dir: str | None = None
    run_id: str | None = None
    wall_limit: float | None = None
    viewer: str = "none"  # the CLI's default is "auto" (see viz.viewer)
    viewer_url: str | None = None
    rrd: str | None = None  # the merged recording (default <run dir>/recording.rrd)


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


def _connectable(ep: str) -> str:
    """An endpoint the robots can connect to for one the world listens on."""
    return ep.replace("/0.0.0.0:", "/127.0.0.1:").replace("/[::]:", "/[::1]:")


def _endpoint_args(eps: Endpoints) -> list[str]:
    return ([a for ep in eps.listen for a in ("--listen", ep)]
            + [a for ep in eps.connect for a in ("--connect", ep)])


class Launcher:
    """One ``ringfence run``."""

    def __init__(self, opts: RunOptions) -> None:
        self.opts = opts
        self.scen = with_robots(load(opts.config), opts.robots)  # ConfigError early
        self.seed = self.scen.seed if opts.seed is None else opts.seed
        self.run_id = opts.run_id or "r" + uuid.uuid4().hex[:16]
        self.run_dir = Path(opts.run_dir or Path("runs") / self.run_id)
        self.topology = choose_topology(opts)  # ValueError early
        self.agent_nice = (agent_nice(self.scen.team.robots) if opts.agent_nice is None
                           else opts.agent_nice)
        self.sock_dir: str | None = None  # (ring) made by _start, removed by _stop
        self.procs = ProcessGroup()
        self.viewer_procs = ProcessGroup()  # a web viewer outlives the mission's processes
        self.world: Child | None = None
        self.agents: dict[int, Child] = {}
        self.lines: SimpleQueue[dict[str, Any] | None] = SimpleQueue()
        self.timed_out = False
        self.error: str | None = None
        self.viewer = viewer.choose(opts.viewer, url=opts.viewer_url, rrd=opts.rrd)
        self.rerun_url: str | None = None  # live sink of every process
        self.web_url: str | None = None
        self.recording: Path | None = None

    # ------------------------------------------------------------------------------- main

    def run(self) -> int:
        """Play the mission; returns the exit code (0 = goal reached with zero collisions)."""
        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}

        def interrupted(*_: object) -> None:
            raise Interrupted

        for s in old:
            signal.signal(s, interrupted)
        interrupted_run = False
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
                self.viewer_procs.kill_all()
            for s, h in old.items():
                signal.signal(s, h)
        self._merge_recording()
        summary = self._summary()
        with contextlib.suppress(OSError):  # what `ringfence report` reads
            write_summary(self.run_dir / "summary.json", summary)
        if self.opts.summary_json:
            write_summary(self.opts.summary_json, summary)
        if self.opts.metrics and (self.run_dir / "metrics.csv").exists():
            Path(self.opts.metrics).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(self.run_dir / "metrics.csv", self.opts.metrics)
        if not self.opts.quiet:
            self._print_result(summary)
        if not interrupted_run:
            self._linger()
        if interrupted_run:
            return 130
        return 0 if summary["reached_goal"] and summary["collisions"] == 0 else 1

    def _start(self) -> None:
        o = self.opts
        self.run_dir.mkdir(parents=True, exist_ok=True)
        py = [sys.executable, "-m"]
        common = ["--config", o.config, "--run-id", self.run_id, "--robots",
                  str(self.scen.team.robots), "--seed", str(self.seed), "--clock", o.clock,
                  "--out", str(self.run_dir), "--lease-ms", str(o.lease_ms),
                  "--parent-pid", str(os.getpid())]
        zen = (["--zenoh-config", o.zenoh_config] if o.zenoh_config else []) + (
            ["--multicast"] if o.multicast else [])
        world_eps, robot_eps = self._endpoints()
        if self.topology == "ring":
            zen += ["--zenoh-mode", "router"]
        cmd = py + ["world", *common, *zen, "--pids-file", str(self.run_dir / "pids.json"),
                    "--settle", str(o.settle), "--tick-deadline", str(o.tick_deadline)]
        cmd += _endpoint_args(world_eps)
        cmd += [a for f in o.kills for a in ("--kill", f.arg())]
        cmd += [a for f in o.freezes for a in ("--freeze", f.arg())]
        if o.time_limit is not None:
            cmd += ["--time-limit", str(o.time_limit)]
        self._start_viewer()
        cmd += self._viz_args("world")
        self.world = self.procs.start("world", cmd, self.run_dir / "world.log",
                                      stdout=subprocess.PIPE)
        threading.Thread(target=_reader, args=(self.world.proc.stdout, self.lines),
                         daemon=True).start()
        self._await_listening()
        for rid in range(self.scen.team.robots):
            acmd = py + ["agent", *common, *zen, "--id", str(rid), "--nb-wait", str(o.nb_wait),
                         "--drop-rate", str(o.drop_rate), "--nice", str(self.agent_nice)]
            if rid in o.kill_on_win:
                acmd.append("--die-on-win")
            acmd += _endpoint_args(robot_eps[rid])
            acmd += self._viz_args(f"robot-{rid}")
            self.agents[rid] = self.procs.start(f"robot{rid}", acmd,
                                                self.run_dir / f"agent-{rid}.log")
        pids = {"world": self.world.pid, "robots": {str(r): c.pid for r, c in self.agents.items()}}
        tmp = self.run_dir / "pids.json.tmp"
        tmp.write_text(json.dumps(pids))
        tmp.replace(self.run_dir / "pids.json")

    def _endpoints(self) -> tuple[Endpoints, dict[int, Endpoints]]:
        """Zenoh endpoints of the world and of each robot, for the run's topology."""
        roster = list(range(self.scen.team.robots))
        if self.topology == "ring":
            # a short fresh directory: AF_UNIX paths are short, and no two runs share one
            self.sock_dir = tempfile.mkdtemp(prefix="rf-")
            return ring_endpoints(self.sock_dir, roster)
        listen = self.opts.listen or [f"tcp/127.0.0.1:{free_port()}"]
        connect = [_connectable(ep) for ep in listen] + list(self.opts.connect)
        world = Endpoints(listen=list(listen), connect=list(self.opts.connect))
        return world, {r: Endpoints(listen=[], connect=connect) for r in roster}

    # ------------------------------------------------------------------------------- rerun

    def _note(self, text: str) -> None:
        if not self.opts.quiet:
            print(f"ringfence: {text}", file=sys.stderr, flush=True)

    def _start_viewer(self) -> None:
        """Start what ``--viewer`` asks for (a failure falls back to saving, with a note)."""
        v = self.viewer
        for note in v.notes:
            self._note(note)
        if not v.record:
            return
        exe = viewer.rerun_exe()
        if exe is None:
            self._note("the rerun CLI is not installed: no recording")
            v.mode, v.record = "none", False
            return
        self.recording = Path(self.opts.rrd) if self.opts.rrd else self.run_dir / viewer.RECORDING
        if v.mode == "connect":
            assert v.url is not None
            addr = viewer.url_address(v.url)
            if addr is None or not viewer.wait_listening(addr[1], 2.0, host=addr[0]):
                self._note(f"no Rerun viewer at {v.url}: saving the recording only")
                v.mode = "save"
            else:
                self.rerun_url = v.url
        elif v.mode in ("web", "spawn"):
            port = free_port()
            if v.mode == "web":
                web_port = free_port()
                child = self.viewer_procs.start("rerun-web",
                                                viewer.web_command(exe, port, web_port),
                                                self.run_dir / "rerun-web.log")
                alive = child.alive
            else:  # the user's window: detached, it outlives the run (like rr.spawn)
                log = (self.run_dir / "rerun-viewer.log").open("ab")
                proc = subprocess.Popen(viewer.spawn_command(exe, port), stdin=subprocess.DEVNULL,
                                        stdout=log, stderr=log, start_new_session=True)
                log.close()

                def alive() -> bool:
                    return proc.poll() is None
            up = viewer.wait_listening(port, 15.0, alive)
            if up and v.mode == "spawn":  # it listens before it opens its window (or fails to)
                deadline = time.monotonic() + 2.0
                while alive() and time.monotonic() < deadline:
                    time.sleep(0.1)
                up = alive()
            if not up and alive():  # a viewer that cannot open its window: do not leave it
                if v.mode == "web":
                    self.viewer_procs.kill_all()
                else:
                    os.killpg(proc.pid, signal.SIGKILL)  # its own session
                    proc.wait(timeout=5)
            if up:
                self.rerun_url = viewer.grpc_url(port)
                if v.mode == "web":
                    self.web_url = viewer.web_url(port, web_port)
                    self._note(f"web viewer (loopback only): {self.web_url}")
                else:
                    self._note(f"Rerun viewer listening on {self.rerun_url}")
            else:
                log_name = "rerun-web.log" if v.mode == "web" else "rerun-viewer.log"
                self._note(f"the Rerun {v.mode} viewer did not come up (see "
                           f"{self.run_dir / log_name}): saving the recording only")
                v.mode = "save"
        if v.mode == "save":
            self._note(f"recording to {self.recording}")

    def _viz_args(self, name: str) -> list[str]:
        """``--rrd <part>`` (+ ``--rerun-url``) of one process."""
        if not self.viewer.record:
            return []
        args = ["--rrd", str(viewer.part_path(self.run_dir, name))]
        return args + (["--rerun-url", self.rerun_url] if self.rerun_url else [])

    def _merge_recording(self) -> None:
        """Merge the processes' parts into the recording (every process has exited)."""
        if self.recording is None:
            return
        exe = viewer.rerun_exe()
        names = ["world", *(f"robot-{r}" for r in self.agents)]
        parts = [viewer.part_path(self.run_dir, n) for n in names]
        err = None if exe is None else viewer.merge(exe, parts, self.recording)
        if err is not None:
            self._note(f"recording not merged: {err}; parts in {self.run_dir / viewer.PARTS_DIR}")
            self.recording = None
        else:
            self._note(f"recording saved; open it with: rerun {self.recording}")

    def _linger(self) -> None:
        """Web mode, interactive: keep serving the viewer after the mission, until Ctrl-C."""
        web = next((c for c in self.viewer_procs.children if c.alive()), None)
        if web is None or not sys.stdin.isatty() or self.opts.quiet:
            self.viewer_procs.stop_all(grace=2.0)
            return
        self._note(f"web viewer still at {self.web_url}; Ctrl-C to stop it")
        sigs = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
        old = {s: signal.getsignal(s) for s in sigs}

        def stop(*_: object) -> None:
            raise Interrupted

        for s in sigs:
            signal.signal(s, stop)
        try:
            while web.alive():
                time.sleep(0.5)
        except Interrupted:
            pass
        finally:
            self.viewer_procs.stop_all(grace=2.0)
            for s, h in old.items():
                signal.signal(s, h)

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

    def _watch(self) -> None:
        """Show progress until the world exits (or the wall-clock limit passes)."""
        assert self.world is not None
        o = self.opts
        limit = o.time_limit or self.scen.time_limit
        wall_limit = o.wall_limit or 120.0 + 3.0 * limit
        deadline = time.monotonic() + wall_limit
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
                if time.monotonic() > deadline:
                    self.timed_out = True
                    break
        if self.timed_out:
            self.world.signal_group(signal.SIGTERM)  # it writes its summary, stops the robots
            try:
                self.world.proc.wait(timeout=10)
            except Exception:
                pass

    def _stop(self) -> None:
        """Let the processes finish on their own briefly, then end them all.

        The world (if still running) is asked to stop: it writes its summary and tells the
        robots to stop. A robot the world froze is resumed so it can take that stop too.
        """
        if self.world is not None and self.world.alive():
            self.world.signal_group(signal.SIGTERM)
            try:
                self.world.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        for c in self.agents.values():
            if c.alive():
                c.signal_group(signal.SIGCONT)
        self.procs.wait_all(3.0)
        self.procs.stop_all(grace=2.0)
        self.procs.kill_all()
        if self.sock_dir is not None:  # (every process that listened there is gone)
            shutil.rmtree(self.sock_dir, ignore_errors=True)

    # ------------------------------------------------------------------------------- output

    def _summary(self) -> dict[str, Any]:
        """The world's summary + lower bound, robot reports, drops, processes."""
        path = self.run_dir / "world-summary.json"
        try:
            summary: dict[str, Any] = json.loads(path.read_text())
        except (OSError, ValueError):
            summary = {"scenario": self.scen.name, "mode": "run", "clock": self.opts.clock,
                       "run_id": self.run_id, "seed": self.seed, "reached_goal": False,
                       "end_reason": "no_world_summary", "mission_time": None,
                       "min_clearance": None, "collisions": 0, "collision_ticks": 0,
                       "plan_cost": None, "robots": {}, "events": []}
        summary["lower_bound"] = lower_bound(self.scen)
        if self.timed_out:
            summary["end_reason"] = "wall_limit"
            summary["reached_goal"] = False
        if self.error is not None:
            summary["end_reason"] = "launch_failed"
            summary["error"] = self.error
            summary["reached_goal"] = False
        reports: dict[str, Any] = {}
        drops: dict[str, Any] = {}
        for rid in self.agents:
            try:
                rep = json.loads((self.run_dir / f"agent-{rid}.json").read_text())
            except (OSError, ValueError):
                reports[str(rid)] = None
                continue
            drops[str(rid)] = rep.get("drops", {})
            reports[str(rid)] = {k: v for k, v in rep.items()
                                 if k not in ("declared_keys", "queried_keys", "tree")}
        summary["drops"] = drops
        summary["drops_total"] = sum(sum(d.values()) for d in drops.values())
        summary["agents"] = reports
        summary["processes"] = {
            "world": None if self.world is None else self.world.pid,
            "robots": {str(r): c.pid for r, c in self.agents.items()},
            "exit_codes": self.procs.exit_codes(),
            "viewer": [c.pid for c in self.viewer_procs.children],
            "agent_nice": self.agent_nice,
        }
        summary["run_dir"] = str(self.run_dir)
        summary["topology"] = {"kind": self.topology, "socket_dir": self.sock_dir}
        summary["viewer"] = self.viewer.mode
        summary["recording"] = None if self.recording is None else str(self.recording)
        return summary

    def _print_result(self, s: dict[str, Any]) -> None:
        from rich.console import Console

        status = "reached the goal" if s["reached_goal"] else "did NOT reach the goal"
        mt = s.get("mission_time")
        cost = s.get("plan_cost")
        mc = s.get("min_clearance")
        Console(stderr=True).print(
            f"[bold]{s['scenario']}[/] ({s.get('clock')}, run {self.run_id}): {status}"
            f" at t={mt if mt is None else round(mt, 2)} s ({s.get('end_reason')}), plan cost "
            f"{cost if cost is None else round(cost, 2)} s, min clearance "
            f"{mc if mc is None else round(mc, 2)} m, collisions {s['collisions']}, robots "
            f"alive {s.get('robots_alive')}, dropped messages {s.get('drops_total', 0)}; "
            f"run dir {self.run_dir}")
