"""``--viewer {auto,spawn,connect,web,none}``: where a run's recording goes (launcher side).

Every mode but ``none`` saves the recording: each process writes its own part
(``<run dir>/rerun/<name>.rrd``) and the launcher merges them at the end into ``--rrd`` (default
``<run dir>/recording.rrd``) with ``rerun rrd merge``. A SIGKILLed robot thus loses only its
own last ~200 ms; a viewer that dies or never comes up loses nothing. Live modes add a gRPC
sink in every process:

- ``spawn``: a native viewer (``rerun --bind 127.0.0.1 --port <free>``), only with a display
  (``DISPLAY`` / ``WAYLAND_DISPLAY``); without one the run falls back to saving, and says so.
  The viewer is the user's window: it is started detached and outlives the run.
- ``connect``: stream to a running viewer or proxy at ``--viewer-url`` (default
  ``rerun+http://127.0.0.1:9876/proxy``); unreachable -> saving only, and says so.
- ``web``: ``rerun --serve-web --bind 127.0.0.1`` on two free ports (loopback only), a child
  of the run; the URL to open is printed.
- ``auto`` (default): ``spawn`` with a display, else saving.
- ``none``: no Rerun at all, unless ``--rrd`` is given (then saving only).

Imports neither ``rerun`` (the CLI binary is used) nor ``agent`` / ``ringfence``.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlparse

import viz.webserve

MODES = ("auto", "spawn", "connect", "web", "none")
DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"
PARTS_DIR = "rerun"
RECORDING = "recording.rrd"


def has_display(env: Mapping[str, str] | None = None) -> bool:
    """Whether a native window can open: ``DISPLAY`` or ``WAYLAND_DISPLAY`` is set."""
    env = os.environ if env is None else env
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


@dataclass
class ViewerChoice:
    """What a run does with Rerun, decided before any process starts."""

    mode: str  # "spawn" | "connect" | "web" | "save" | "none"
    record: bool  # processes save their parts; the launcher merges them
    url: str | None = None  # connect: the proxy to stream to
    notes: list[str] = field(default_factory=list)  # what to tell the user


def choose(mode: str, *, url: str | None = None, rrd: str | None = None,
           env: Mapping[str, str] | None = None) -> ViewerChoice:
    """Resolve ``--viewer`` (and the display) into a :class:`ViewerChoice`."""
    if mode not in MODES:
        raise ValueError(f"--viewer must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "none":
        return ViewerChoice("save" if rrd else "none", record=rrd is not None)
    if mode == "auto":
        if has_display(env):
            return ViewerChoice("spawn", record=True)
        return ViewerChoice("save", record=True, notes=[
            "no display (DISPLAY/WAYLAND_DISPLAY unset): saving the Rerun recording instead "
            "of opening a viewer"])
    if mode == "spawn" and not has_display(env):
        return ViewerChoice("save", record=True, notes=[
            "--viewer spawn needs a display (DISPLAY/WAYLAND_DISPLAY unset): saving the Rerun "
            "recording instead (or use --viewer web)"])
    if mode == "connect":
        return ViewerChoice("connect", record=True, url=url or DEFAULT_CONNECT_URL)
    return ViewerChoice(mode, record=True)


def rerun_exe() -> str | None:
    """The ``rerun`` binary of this environment (``rerun_cli``'s, not its Python wrapper, which
    runs it as a child: ending the wrapper would leave the binary), else on ``PATH``."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override and Path(override).exists():
        return override
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        binary = Path(spec.origin).parent / "rerun"
        if binary.exists():
            return str(binary)
    here = Path(sys.executable).parent / "rerun"
    if here.exists():
        return str(here)
    return shutil.which("rerun")


def url_address(url: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``rerun+http://host:port/proxy`` URL (None if it has neither)."""
    try:
        u = urlparse(url)
        host, port = u.hostname, u.port
    except ValueError:
        return None
    return (host, port) if host and port else None


def grpc_url(port: int, host: str = "127.0.0.1") -> str:
    """The proxy URL SDKs connect to."""
    return f"rerun+http://{host}:{port}/proxy"


def web_url(grpc_port: int, web_port: int) -> str:
    """The page of the web viewer showing the proxy's stream."""
    return viz.webserve.viewer_url(grpc_port, web_port)


def spawn_command(exe: str, port: int) -> list[str]:
    """A native viewer whose gRPC server listens on 127.0.0.1:``port``."""
    return [exe, "--bind", "127.0.0.1", "--port", str(port), "--expect-data-soon"]


def web_command(exe: str, port: int, web_port: int) -> list[str]:
    """A loopback-only web viewer (HTTP on ``web_port``) and gRPC proxy (on ``port``)."""
    return [exe, "--serve-web", "--bind", "127.0.0.1", "--port", str(port),
            "--web-viewer-port", str(web_port)]


def wait_listening(port: int, timeout: float, alive: Callable[[], bool] = lambda: True,
                   host: str = "127.0.0.1") -> bool:
    """Wait until something accepts connections on ``host:port`` (False on timeout/death)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and alive():
        try:
            with socket.create_connection((host, port), timeout=0.5):
                return True
        except OSError:
            time.sleep(0.1)
    return False


def part_path(run_dir: Path, name: str) -> Path:
    """The file of one process's part: ``<run dir>/rerun/<name>.rrd``."""
    return run_dir / PARTS_DIR / f"{name}.rrd"


def merge(exe: str, parts: list[Path], out: Path, timeout: float = 120.0) -> str | None:
    """``rerun rrd merge parts -o out``; None on success, else the error (parts are kept).

    Parts of processes killed with SIGKILL have no footer and a cut last message; merging
    continues past such errors.
    """
    parts = [p for p in parts if p.exists() and p.stat().st_size > 0]
    if not parts:
        return "no recording parts were written"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.rrd")
    cmd = [exe, "rrd", "merge", "--continue-on-error", *map(str, parts), "-o", str(tmp)]
    try:
        res = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                             timeout=timeout, env={**os.environ, "RUST_LOG": "warn"})
    except (OSError, subprocess.TimeoutExpired) as err:
        tmp.unlink(missing_ok=True)
        return f"rerun rrd merge: {err}"
    if res.returncode != 0 or not tmp.exists():
        tmp.unlink(missing_ok=True)
        return f"rerun rrd merge failed ({res.returncode}): {res.stderr.strip()[-500:]}"
    tmp.replace(out)
    for p in parts:
        p.unlink(missing_ok=True)
    try:
        parts[0].parent.rmdir()
    except OSError:
        pass
    return None
