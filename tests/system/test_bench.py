"""``bench/bench_run.py --against REV``: the side-by-side runs that every speed figure of the
README's *Measured* table is judged by. Real processes: a git worktree of ``REV`` and this
checkout, each side a process of the bench script running a real mission."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "bench" / "bench_run.py"
SHORT = ROOT / "tests" / "data" / "short.toml"

pytestmark = pytest.mark.skipif(not (ROOT / ".git").exists() or shutil.which("git") is None,
                                reason="not a git checkout (or no git)")


def worktrees() -> set[str]:
    out = subprocess.run(["git", "-C", str(ROOT), "worktree", "list", "--porcelain"],
                         capture_output=True, text=True, check=True).stdout
    return {line.split(" ", 1)[1] for line in out.splitlines() if line.startswith("worktree ")}


def test_an_unknown_revision_is_refused_by_name_and_leaves_no_worktree() -> None:
    before = worktrees()
    p = subprocess.run([sys.executable, str(BENCH), "--only", "lockstep",
                        "--against", "no-such-rev-7f3a"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode != 0
    assert "no worktree of 'no-such-rev-7f3a'" in p.stderr
    assert worktrees() == before


@pytest.mark.slow
def test_against_head_runs_both_sides_and_prints_their_medians() -> None:
    before = worktrees()
    p = subprocess.run([sys.executable, str(BENCH), "--only", "lockstep", "--against", "HEAD",
                        "--pairs", "1", "--config", str(SHORT)],  # (the machinery, not a figure)
                       capture_output=True, text=True, timeout=540)
    assert p.returncode == 0, p.stderr[-2000:]
    out = p.stdout
    assert "--- pair 1/1, base (HEAD)" in out and "--- pair 1/1, head (this code)" in out
    factors = re.findall(r"lockstep N=5: real-time factor ([\d.]+)x", out)
    assert len(factors) == 2, out  # one mission per side
    med = re.search(r"lockstep: real-time factor: ([\d.]+) vs ([\d.]+) "
                    r"\(this / base = ([\d.]+)\)", out)
    assert med is not None, out
    base, head, ratio = (float(x) for x in med.groups())
    assert [base, head] == pytest.approx([float(f) for f in factors], rel=0.05)
    assert ratio == pytest.approx(head / base, rel=0.05)
    assert worktrees() == before  # (removed at the end)
