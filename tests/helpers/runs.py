"""Harness of the real-process tests: start ``ringfence run`` with a fresh run id, read its
outputs, and make sure no process of it is left behind (psutil, by run id in the command line).
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import uuid
from pathlib import Path
from typing import Any

import psutil

from core.wire.events import EventKind

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "small.toml"


@dataclasses.dataclass
class Run:
    """One finished ``ringfence run``."""

    rc: int
    summary: dict[str, Any]
    run_dir: Path
    metrics: Path
    stderr: str

    def report(self, rid: int) -> dict[str, Any]:
        return json.loads((self.run_dir / f"agent-{rid}.json").read_text())

    def ok(self) -> None:
        s = self.summary
        assert self.rc == 0, self.stderr[-3000:]
        assert s["reached_goal"] and s["collisions"] == 0 and s["min_clearance"] > 0
        assert s["end_reason"] == "goal"

    def no_timeouts(self) -> None:
        kinds = {e["kind"] for e in self.summary["events"]}
        assert not kinds & {EventKind.TICK_DEADLINE, EventKind.PLAN_BARRIER_TIMEOUT,
                            EventKind.OBSTACLE_GATE_TIMEOUT}, kinds
        slow = [e for e in self.summary["events"] if e["kind"] == EventKind.NB_TIMEOUT]
        assert all(a is None or a["stats"]["nb_timeouts"] == 0
                   for a in self.summary["agents"].values()), slow[:10]


class Runner:
    """Starts runs with fresh run ids; afterwards none of their processes may be alive."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.run_ids: list[str] = []

    def new_id(self) -> str:
        rid = "t" + uuid.uuid4().hex[:12]
        self.run_ids.append(rid)
        return rid

    def command(self, run_id: str, *args: str, config: Path = CONFIG,
                viewer: str | None = "none") -> tuple[list[str], Path]:
        """The command of a run; Rerun off (``viewer``) unless asked, or a ``--viewer`` given:
        only tests/system/test_viz.py checks the recording, and it costs every process."""
        d = self.tmp / run_id
        rerun = [] if viewer is None or "--viewer" in args else ["--viewer", viewer]
        return [sys.executable, "-m", "ringfence.cli", "run", str(config), "--headless",
                "--run-id", run_id, "--run-dir", str(d), "--summary-json",
                str(d / "summary.json"), "--metrics", str(d / "out.csv"), *rerun, *args], d

    def run(self, *args: str, config: Path = CONFIG, timeout: float = 100,
            viewer: str | None = "none") -> Run:
        run_id = self.new_id()
        cmd, d = self.command(run_id, *args, config=config, viewer=viewer)
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
        summary = json.loads((d / "summary.json").read_text())
        return Run(proc.returncode, summary, d, d / "out.csv", proc.stderr)

    def leftovers(self) -> list[psutil.Process]:
        left = []
        for p in psutil.process_iter(["cmdline"]):
            cmd = " ".join(p.info["cmdline"] or [])
            if any(r in cmd for r in self.run_ids) and p.pid != os.getpid():
                left.append(p)
        return left
