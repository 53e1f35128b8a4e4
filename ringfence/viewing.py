"""The Rerun side of one ``ringfence run``: the viewer ``--viewer`` asks for, where each process
logs, the merged recording, and a web viewer kept up after the mission.

A viewer that cannot come up falls back to saving the recording, with a note; whatever it
starts ends with the run (a native viewer window, the user's, is left open on purpose).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ringfence.procs import ProcessGroup, free_port
from viz import viewer


class Interrupted(Exception):
    """SIGINT / SIGTERM / SIGHUP reached the launcher."""


class Viewing:
    """The viewer of one run and the recording its processes write."""

    def __init__(self, mode: str, *, url: str | None, rrd: str | None, run_dir: Path,
                 note: Callable[[str], None]) -> None:
        self.choice = viewer.choose(mode, url=url, rrd=rrd)
        self.rrd = rrd
        self.run_dir = run_dir
        self.note = note
        self.procs = ProcessGroup()  # a web viewer outlives the mission's processes
        self.rerun_url: str | None = None  # live sink of every process
        self.web_url: str | None = None
        self.recording: Path | None = None

    def start(self) -> None:
        """Start what ``--viewer`` asks for (a failure falls back to saving, with a note)."""
        v = self.choice
        for note in v.notes:
            self.note(note)
        if not v.record:
            return
        exe = viewer.rerun_exe()
        if exe is None:
            self.note("the rerun CLI is not installed: no recording")
            v.mode, v.record = "none", False
            return
        self.recording = Path(self.rrd) if self.rrd else self.run_dir / viewer.RECORDING
        if v.mode == "connect":
            assert v.url is not None
            addr = viewer.url_address(v.url)
            if addr is None or not viewer.wait_listening(addr[1], 2.0, host=addr[0]):
                self.note(f"no Rerun viewer at {v.url}: saving the recording only")
                v.mode = "save"
            else:
                self.rerun_url = v.url
        elif v.mode in ("web", "spawn"):
            self._start_local(exe)
        if v.mode == "save":
            self.note(f"recording to {self.recording}")

    def _start_local(self, exe: str) -> None:
        """A web viewer (ours) or a native window (the user's, detached)."""
        v = self.choice
        port = free_port()
        web_port = free_port() if v.mode == "web" else 0
        proc: subprocess.Popen[bytes] | None = None
        if v.mode == "web":
            child = self.procs.start("rerun-web", viewer.web_command(exe, port, web_port),
                                     self.run_dir / "rerun-web.log")
            alive = child.alive
        else:  # the user's window: detached, it outlives the run (like rr.spawn)
            out = (self.run_dir / "rerun-viewer.log").open("ab")
            proc = subprocess.Popen(viewer.spawn_command(exe, port), stdin=subprocess.DEVNULL,
                                    stdout=out, stderr=out, start_new_session=True)
            out.close()
            popen = proc

            def alive() -> bool:
                return popen.poll() is None
        up = viewer.wait_listening(port, 15.0, alive)
        if up and v.mode == "spawn":  # it listens before it opens its window (or fails to)
            deadline = time.monotonic() + 2.0
            while alive() and time.monotonic() < deadline:
                time.sleep(0.1)
            up = alive()
        if not up and alive():  # a viewer that cannot open its window: do not leave it
            if proc is None:
                self.procs.kill_all()
            else:
                os.killpg(proc.pid, signal.SIGKILL)  # its own session
                proc.wait(timeout=5)
        if not up:
            log_name = "rerun-web.log" if v.mode == "web" else "rerun-viewer.log"
            self.note(f"the Rerun {v.mode} viewer did not come up (see "
                      f"{self.run_dir / log_name}): saving the recording only")
            v.mode = "save"
            return
        self.rerun_url = viewer.grpc_url(port)
        if v.mode == "web":
            self.web_url = viewer.web_url(port, web_port)
            self.note(f"web viewer (loopback only): {self.web_url}")
        else:
            self.note(f"Rerun viewer listening on {self.rerun_url}")

    def process_settings(self, name: str) -> dict[str, Any]:
        """``rrd`` (its part of the recording) and ``rerun_url`` of one process."""
        if not self.choice.record:
            return {"rrd": None, "rerun_url": None}
        return {"rrd": str(viewer.part_path(self.run_dir, name)), "rerun_url": self.rerun_url}

    def merge(self, names: list[str]) -> None:
        """Merge the processes' parts into the recording (every process has exited)."""
        if self.recording is None:
            return
        exe = viewer.rerun_exe()
        parts = [viewer.part_path(self.run_dir, n) for n in names]
        err = None if exe is None else viewer.merge(exe, parts, self.recording)
        if err is not None:
            self.note(f"recording not merged: {err}; parts in {self.run_dir / viewer.PARTS_DIR}")
            self.recording = None
        else:
            self.note(f"recording saved; open it with: rerun {self.recording}")

    def linger(self, quiet: bool) -> None:
        """Web mode, interactive: keep serving the viewer after the mission, until Ctrl-C."""
        web = next((c for c in self.procs.children if c.alive()), None)
        if web is None or not sys.stdin.isatty() or quiet:
            self.procs.stop_all(grace=2.0)
            return
        self.note(f"web viewer still at {self.web_url}; Ctrl-C to stop it")
        try:
            with signals_raise_interrupted():
                while web.alive():
                    time.sleep(0.5)
        except Interrupted:
            pass
        finally:
            self.procs.stop_all(grace=2.0)


class signals_raise_interrupted:  # noqa: N801 (a context manager, used like a function)
    """Within the block, SIGINT / SIGTERM / SIGHUP raise :class:`Interrupted`."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __enter__(self) -> None:
        def interrupted(*_: object) -> None:
            raise Interrupted

        self.old = {s: signal.getsignal(s) for s in self.SIGNALS}
        for s in self.SIGNALS:
            signal.signal(s, interrupted)

    def __exit__(self, *exc: object) -> None:
        for s, h in self.old.items():
            signal.signal(s, h)
