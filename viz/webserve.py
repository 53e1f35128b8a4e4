"""Serve a finished Rerun recording to the web viewer on loopback (``rerun --serve-web``).

``rerun --serve-web --bind 127.0.0.1 --port P --web-viewer-port W rec.rrd`` serves the viewer's
page on ``W`` and the recording over gRPC on ``P``; :func:`viewer_url` is the page that opens
that recording. :func:`serve_rrd` picks free ports, waits until both answer, and ends and reaps
the server (its whole process group) on exit.
"""

from __future__ import annotations

import contextlib
import shutil
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from viz.screenshot import end_group


@dataclass(frozen=True)
class WebViewer:
    grpc_port: int
    web_port: int
    proc: subprocess.Popen[bytes]

    @property
    def url(self) -> str:
        return viewer_url(self.grpc_port, self.web_port)


def viewer_url(grpc_port: int, web_port: int) -> str:
    """The web viewer's page with the recording proxy of ``grpc_port`` opened."""
    src = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
    return f"http://127.0.0.1:{web_port}/?url={src}"


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def rerun_cli() -> str | None:
    """The ``rerun`` binary next to this interpreter (rerun-sdk installs it), else on PATH."""
    here = Path(sys.executable).parent / "rerun"
    return str(here) if here.exists() else shutil.which("rerun")


def _wait_up(proc: subprocess.Popen[bytes], web_port: int, grpc_port: int,
             timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"rerun --serve-web exited with code {proc.returncode}")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=2) as r:
                ok = r.status == 200
            with socket.create_connection(("127.0.0.1", grpc_port), timeout=2):
                pass
            if ok:
                return
        except OSError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"rerun --serve-web did not answer within {timeout:.0f} s")


@contextlib.contextmanager
def serve_rrd(rrd: str | Path, timeout: float = 30.0,
              log: str | Path | None = None) -> Iterator[WebViewer]:
    """Serve ``rrd`` to the web viewer; yields the ports and the server process."""
    exe = rerun_cli()
    if exe is None:
        raise RuntimeError("no rerun binary (pip install rerun-sdk)")
    grpc_port, web_port = free_port(), free_port()
    while web_port == grpc_port:
        web_port = free_port()
    out = open(log, "wb") if log is not None else subprocess.DEVNULL  # noqa: SIM115
    cmd = [exe, "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port),
           "--web-viewer-port", str(web_port), str(rrd)]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=out,
                            start_new_session=True)
    try:
        _wait_up(proc, web_port, grpc_port, timeout)
        yield WebViewer(grpc_port, web_port, proc)
    finally:
        end_group(proc)
        if log is not None:
            out.close()  # type: ignore[union-attr]
