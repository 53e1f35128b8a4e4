"""Child processes of a run: started in their own sessions, never left behind.

Every child is started with ``start_new_session=True``, so it leads its own process group and
a terminal's Ctrl-C does not reach it directly; the launcher decides. :class:`ProcessGroup`
ends them all, whatever happened: politely (SIGTERM, after SIGCONT for a frozen one), then
with SIGKILL of the whole group; and it does so from ``atexit`` too, as a last resort.
"""

from __future__ import annotations

import atexit
import os
import signal
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Child:
    """One started process."""

    name: str
    proc: subprocess.Popen[bytes]
    log: Path

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def signal_group(self, sig: int) -> None:
        """Send ``sig`` to the child's process group (it leads it)."""
        try:
            os.killpg(self.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass


# Each process of a run is one robot (or the world) among many on few cores, and its arrays
# are small: a BLAS thread pool per process (numpy's and scipy's) is only more threads.
SINGLE_THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def child_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with one-thread BLAS, unless set there."""
    env = dict(os.environ if base is None else base)
    for k, v in SINGLE_THREAD_ENV.items():
        env.setdefault(k, v)
    return env


class ProcessGroup:
    """The children of one run."""

    def __init__(self) -> None:
        self.children: list[Child] = []
        atexit.register(self.kill_all)

    def start(self, name: str, cmd: list[str], log: Path, *, stdout: int | IO[bytes] | None = None,
              env: dict[str, str] | None = None) -> Child:
        """Start ``cmd`` in a new session; stderr (and stdout unless given) go to ``log``;
        ``env`` defaults to :func:`child_env`."""
        log.parent.mkdir(parents=True, exist_ok=True)
        with log.open("ab") as f:
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL,
                                    stdout=f if stdout is None else stdout, stderr=f,
                                    start_new_session=True,
                                    env=child_env() if env is None else env)
        child = Child(name, proc, log)
        self.children.append(child)
        return child

    def wait_all(self, timeout: float) -> bool:
        """Wait until every child has exited (True) or ``timeout`` s passed."""
        deadline = time.monotonic() + timeout
        for c in self.children:
            left = deadline - time.monotonic()
            try:
                c.proc.wait(timeout=max(0.0, left))
            except subprocess.TimeoutExpired:
                return False
        return True

    def stop_all(self, grace: float = 3.0) -> None:
        """SIGCONT + SIGTERM everyone alive, wait ``grace`` s, then SIGKILL the stragglers."""
        for c in self.children:
            if c.alive():
                c.signal_group(signal.SIGCONT)
                c.signal_group(signal.SIGTERM)
        if not self.wait_all(grace):
            self.kill_all()

    def kill_all(self) -> None:
        """SIGKILL every child's group (a stopped process dies too) and reap them."""
        for c in self.children:
            if c.alive():
                c.signal_group(signal.SIGKILL)
        for c in self.children:
            try:
                c.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
            for f in (c.proc.stdout, c.proc.stderr):
                if f is not None:
                    f.close()

    def exit_codes(self) -> dict[str, int | None]:
        return {c.name: c.proc.returncode for c in self.children}
