"""The Rerun web viewer in a real (headless) browser draws the recording of a real run.

``ringfence run configs/small.toml`` (real processes, 8 s of mission) saves its recording; it
is served with ``rerun --serve-web`` on loopback; headless Chromium opens the viewer over the
DevTools protocol (:mod:`viz.screenshot`) and the screenshot must show drawn content: many
distinct colours, many non-background pixels, and the map's true shape (blue) and committed
plan (purple) in the colours of :mod:`viz.style`. Every child (the run, the rerun server,
Chromium and its helpers) must be gone afterwards.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import psutil
import pytest

from viz import style
from viz.screenshot import find_chromium, screenshot
from viz.webserve import rerun_cli, serve_rrd

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

ROOT = Path(__file__).resolve().parents[2]
MARKS = (style.BLUE, style.PURPLE)  # the true shape and the committed plan


def make_recording(path: Path) -> None:
    """A real short run of configs/small.toml that saves its Rerun recording at ``path``."""
    cmd = [sys.executable, "-m", "ringfence.cli", "run", "configs/small.toml", "--headless",
           "--time-limit", "8", "--run-dir", str(path.parent / "run"), "--rrd", str(path)]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert path.exists() and path.stat().st_size > 10_000, p.stderr[-3000:]


def centre(png: bytes) -> np.ndarray:
    """RGB uint8 pixels of the viewer's panels (below its top bar, x 2–98%, y 8–95%)."""
    import matplotlib.image as mpimg

    img = mpimg.imread(io.BytesIO(png), format="png")[..., :3]
    h, w = img.shape[:2]
    return (img[int(0.08 * h):int(0.95 * h), int(0.02 * w):int(0.98 * w)] * 255).round(
        ).astype(np.uint8)


def content(px: np.ndarray) -> tuple[int, float, int]:
    """Distinct colours, fraction of pixels off the dominant (background) colour, and the
    number of pixels close to the shape's or the plan's colour."""
    flat = px.reshape(-1, 3)
    packed = flat.astype(np.int64) @ np.array([1 << 16, 1 << 8, 1])
    colours, counts = np.unique(packed, return_counts=True)
    off = 1.0 - counts.max() / len(flat)
    marked = sum(int(np.sum(np.all(np.abs(flat.astype(int) - np.array(c[:3])) <= 40, axis=1)))
                 for c in MARKS)
    return len(colours), off, marked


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
    before = {p.pid for p in psutil.Process(os.getpid()).children(recursive=True)}
    make_recording(rrd)
    shot = tmp_path / "viewer.png"
    profiles = set(Path(tempfile.gettempdir()).glob("ringfence-chromium-*"))
    try:
        with serve_rrd(rrd, log=tmp_path / "rerun.log") as viewer:
            screenshot(viewer.url, shot, wait_s=8.0, ready=drawn, max_wait_s=90.0)
        if os.environ.get("RINGFENCE_SCREENSHOT"):  # keep it (the README's picture)
            Path(os.environ["RINGFENCE_SCREENSHOT"]).write_bytes(shot.read_bytes())
        assert viewer.proc.returncode is not None  # reaped
    finally:
        left = [p for p in psutil.Process(os.getpid()).children(recursive=True)
                if p.pid not in before]
        for p in left:  # never leave anything behind, even when the assertions below fail
            with contextlib.suppress(psutil.NoSuchProcess):
                p.kill()
        psutil.wait_procs(left, timeout=5)
    assert not left, f"children left running: {[p.pid for p in left]}"
    strays = [p.pid for p in psutil.process_iter() if _ours(p.pid, (str(tmp_path),
                                                                   "ringfence-chromium-"))]
    assert not strays, f"a rerun server or chromium outlived the test: {strays}"
    assert set(Path(tempfile.gettempdir()).glob("ringfence-chromium-*")) <= profiles
    png = shot.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    n, off, red = content(centre(png))
    assert n >= 30, f"central region has only {n} distinct colours: a blank page?"
    assert off >= 0.005, f"only {off:.2%} of the central region differs from the background"
    assert red >= 150, f"the shape and the plan are missing from the map ({red} pixels)"
