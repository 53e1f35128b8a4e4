"""Screenshots of a web page in headless Chromium, driven over the DevTools protocol.

Chromium's own ``--screenshot`` flag captures too early (a blank page for the Rerun web
viewer, which renders with WebGL after loading its wasm), so :func:`screenshot` starts
``chromium --headless --remote-debugging-port=0`` with a fresh profile, reads the port it chose
from ``DevToolsActivePort``, and over the page target's websocket sends ``Page.navigate``,
waits ``wait_s`` seconds for rendering, then ``Page.captureScreenshot``. The browser runs in its
own session and its whole process group is ended and reaped whatever happens.

Needs the ``websocket-client`` package (the ``test`` extra) and a ``chromium`` binary (Debian:
``apt-get install chromium``).
"""

from __future__ import annotations

import base64
import contextlib
import itertools
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--no-first-run", "--disable-gpu", "--disable-quic",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-default-apps", "--mute-audio", "--disable-dev-shm-usage",
)


class BrowserError(RuntimeError):
    """Chromium did not start, or a DevTools command failed or timed out."""


def find_chromium() -> str | None:
    """Path of a Chromium binary (``chromium``, then ``chromium-browser``), or None."""
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


def end_group(proc: subprocess.Popen[Any], grace: float = 3.0) -> None:
    """SIGTERM the process group of ``proc`` (started with ``start_new_session=True``),
    SIGKILL it after ``grace`` s, and reap ``proc``. Safe to call twice."""
    for sig, wait in ((signal.SIGTERM, grace), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue
        if sig == signal.SIGTERM:  # the leader is gone; make sure its children are too
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)
        return


@contextlib.contextmanager
def chromium(size: tuple[int, int] = (1600, 900), binary: str | None = None,
             timeout: float = 30.0) -> Iterator[int]:
    """Run headless Chromium; yields its DevTools port. Ends and reaps it on exit."""
    exe = binary or find_chromium()
    if exe is None:
        raise BrowserError("no chromium binary on PATH (Debian: apt-get install chromium)")
    profile = Path(tempfile.mkdtemp(prefix="ringfence-chromium-"))
    log = (profile.parent / (profile.name + ".log")).open("wb")
    cmd = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
           f"--window-size={size[0]},{size[1]}", "about:blank"]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                            start_new_session=True)
    try:
        yield _devtools_port(proc, profile / "DevToolsActivePort", timeout)
    finally:
        end_group(proc)
        log.close()
        shutil.rmtree(profile, ignore_errors=True)
        Path(log.name).unlink(missing_ok=True)


def _devtools_port(proc: subprocess.Popen[Any], port_file: Path, timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise BrowserError(f"chromium exited with code {proc.returncode} at start")
        try:
            first = port_file.read_text().splitlines()[0]
            return int(first)
        except (OSError, IndexError, ValueError):
            time.sleep(0.05)
    raise BrowserError(f"chromium wrote no DevTools port within {timeout:.0f} s")


def _page_ws(port: int, timeout: float) -> str:
    """The websocket URL of the browser's first page target."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as r:
                targets = json.load(r)
            for t in targets:
                if t.get("type") == "page" and t.get("webSocketDebuggerUrl"):
                    return str(t["webSocketDebuggerUrl"])
        except (OSError, ValueError):
            pass
        if time.monotonic() > deadline:
            raise BrowserError("chromium shows no page target over DevTools")
        time.sleep(0.1)


class DevTools:
    """A minimal DevTools protocol client over one websocket (commands in order)."""

    def __init__(self, ws_url: str, timeout: float = 30.0) -> None:
        import websocket  # websocket-client

        self._ws = websocket.create_connection(ws_url, timeout=timeout, suppress_origin=True)
        self._ids = itertools.count(1)
        self.events: list[dict[str, Any]] = []

    def call(self, method: str, timeout: float = 30.0, **params: Any) -> dict[str, Any]:
        """Send a command and return its ``result`` (events meanwhile go to ``events``)."""
        import websocket

        mid = next(self._ids)
        self._ws.send(json.dumps({"id": mid, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self._ws.settimeout(max(0.1, deadline - time.monotonic()))
            try:
                msg = json.loads(self._ws.recv())
            except websocket.WebSocketTimeoutException:
                break
            if msg.get("id") == mid:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error']}")
                return dict(msg.get("result") or {})
            self.events.append(msg)
        raise BrowserError(f"{method}: no answer within {timeout:.0f} s")

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._ws.close()


def screenshot(url: str, out_png: str | os.PathLike[str], wait_s: float = 8.0, *,
               size: tuple[int, int] = (1600, 900), binary: str | None = None,
               ready: Callable[[bytes], bool] | None = None, max_wait_s: float = 30.0,
               poll_s: float = 2.0) -> Path:
    """Open ``url`` in headless Chromium, wait ``wait_s`` s, save a PNG of the viewport.

    With ``ready`` (a test of the PNG bytes), capture again every ``poll_s`` s until it holds
    or ``max_wait_s`` s have passed since the navigation (a loaded machine renders slowly);
    the last capture is saved either way.
    """
    out = Path(out_png)
    with chromium(size, binary) as port:
        dt = DevTools(_page_ws(port, 30.0))
        try:
            dt.call("Page.enable")
            dt.call("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1],
                    deviceScaleFactor=1, mobile=False)
            nav = dt.call("Page.navigate", url=url)
            if nav.get("errorText"):
                raise BrowserError(f"navigating to {url}: {nav['errorText']}")
            t_nav = time.monotonic()
            time.sleep(wait_s)
            while True:
                png = base64.b64decode(
                    dt.call("Page.captureScreenshot", timeout=60.0, format="png")["data"])
                if ready is None or ready(png) or time.monotonic() - t_nav >= max_wait_s:
                    break
                time.sleep(poll_s)
        finally:
            dt.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(png)
    return out
