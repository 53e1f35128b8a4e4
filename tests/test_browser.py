"""The Rerun web viewer in a real (headless) browser draws a finished recording.

A recording made with rerun-sdk (the map's bounds and an obstacle, a moving shape outline, robot
points, on the ``sim_time`` timeline, application id ``ringfence``) is served with ``rerun
--serve-web`` on loopback; headless Chromium opens the viewer over the DevTools protocol
(:mod:`viz.screenshot`) and the screenshot's central region must show drawn content: many
distinct colours, many non-background pixels and the shape's red. Every child (the rerun
server, Chromium and its helpers) must be gone afterwards.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from pathlib import Path

import numpy as np
import psutil
import pytest

from viz.screenshot import find_chromium, screenshot
from viz.webserve import rerun_cli, serve_rrd

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]

SHAPE_RGB = (230, 30, 30)
ROBOTS_RGB = [(40, 170, 40), (40, 40, 230), (240, 180, 0), (0, 170, 170), (170, 0, 170)]


def make_recording(path: Path) -> None:
    """A small ringfence-like recording: static map, 40 frames of a moving fenced circle."""
    import rerun as rr

    rec = rr.RecordingStream("ringfence", recording_id="browser-test")
    rec.save(str(path))
    box = [[0, 0], [100, 0], [100, 80], [0, 80], [0, 0]]
    rec.log("map/bounds", rr.LineStrips2D([box], colors=[60, 60, 60], radii=0.3), static=True)
    wall = [[30, 50], [40, 50], [40, 60], [30, 60], [30, 50]]
    rec.log("map/obstacles", rr.LineStrips2D([wall], colors=[0, 0, 0], radii=0.8), static=True)
    ang = np.linspace(0.0, 2 * np.pi, 65)
    ring = np.stack([np.cos(ang), np.sin(ang)], 1)
    for k in range(40):
        t = 0.5 * k
        rec.set_time("sim_time", duration=t)
        c = np.array([18 + 1.2 * t, 20 + 0.6 * t])
        rec.log("map/shape", rr.LineStrips2D([c + 8 * ring], colors=[SHAPE_RGB], radii=0.5))
        phi = 0.2 * t + 2 * np.pi * np.arange(5) / 5
        rec.log("map/robots", rr.Points2D(c + 8 * np.stack([np.cos(phi), np.sin(phi)], 1),
                                          radii=1.5, colors=ROBOTS_RGB))
    rec.flush()


def centre(png: bytes) -> np.ndarray:
    """RGB uint8 pixels of the central region (x 25–75%, y 15–70%) of a PNG."""
    import matplotlib.image as mpimg

    img = mpimg.imread(io.BytesIO(png), format="png")[..., :3]
    h, w = img.shape[:2]
    return (img[int(0.15 * h):int(0.70 * h), int(0.25 * w):int(0.75 * w)] * 255).round(
        ).astype(np.uint8)


def content(px: np.ndarray) -> tuple[int, float, int]:
    """Distinct colours, fraction of pixels off the dominant (background) colour, and the
    number of pixels close to the shape's red."""
    flat = px.reshape(-1, 3)
    packed = flat.astype(np.int64) @ np.array([1 << 16, 1 << 8, 1])
    colours, counts = np.unique(packed, return_counts=True)
    off = 1.0 - counts.max() / len(flat)
    red = int(np.sum(np.all(np.abs(flat.astype(int) - SHAPE_RGB) <= 40, axis=1)))
    return len(colours), off, red


def drawn(png: bytes) -> bool:
    n, off, red = content(centre(png))
    return n >= 30 and off >= 0.005 and red >= 150


def _ours(pid: int, marks: tuple[str, ...]) -> bool:
    try:
        cmd = " ".join(psutil.Process(pid).cmdline())
    except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
        return False
    return any(m in cmd for m in marks)


@pytest.mark.skipif(find_chromium() is None,
                    reason="no chromium on PATH (Debian: apt-get install -y chromium)")
@pytest.mark.skipif(rerun_cli() is None, reason="no rerun binary (rerun-sdk)")
def test_web_viewer_draws_the_recording(tmp_path):
    rrd = tmp_path / "rec.rrd"
    make_recording(rrd)
    shot = tmp_path / "viewer.png"
    before = {p.pid for p in psutil.Process(os.getpid()).children(recursive=True)}
    profiles = set(Path(tempfile.gettempdir()).glob("ringfence-chromium-*"))
    try:
        with serve_rrd(rrd, log=tmp_path / "rerun.log") as viewer:
            screenshot(viewer.url, shot, wait_s=8.0, ready=drawn, max_wait_s=60.0)
        assert viewer.proc.returncode is not None  # reaped
    finally:
        left = [p for p in psutil.Process(os.getpid()).children(recursive=True)
                if p.pid not in before]
        for p in left:  # never leave anything behind, even when the assertions below fail
            with contextlib.suppress(psutil.NoSuchProcess):
                p.kill()
        psutil.wait_procs(left, timeout=5)
    assert not left, f"children left running: {[p.pid for p in left]}"
    strays = [p.pid for p in psutil.process_iter() if _ours(p.pid, (str(rrd),
                                                                   "ringfence-chromium-"))]
    assert not strays, f"a rerun server or chromium outlived the test: {strays}"
    assert set(Path(tempfile.gettempdir()).glob("ringfence-chromium-*")) <= profiles
    png = shot.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    n, off, red = content(centre(png))
    assert n >= 30, f"central region has only {n} distinct colours: a blank page?"
    assert off >= 0.005, f"only {off:.2%} of the central region differs from the background"
    assert red >= 150, f"the shape's red is missing from the map ({red} pixels)"
