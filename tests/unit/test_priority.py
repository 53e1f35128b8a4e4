"""A robot's lower CPU priority (``--nice``, the launcher's ``--agent-nice``): its threads and,
where Linux groups each session for scheduling, its autogroup."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from agent.cli import AUTOGROUP, lower_priority

CHILD = """
import json, os
from agent.cli import AUTOGROUP, lower_priority
before = os.getpriority(os.PRIO_PROCESS, 0)
group = AUTOGROUP.read_text() if AUTOGROUP.exists() else None
lower_priority(4)
print(json.dumps({"before": before, "after": os.getpriority(os.PRIO_PROCESS, 0),
                  "group_before": group,
                  "group_after": AUTOGROUP.read_text() if AUTOGROUP.exists() else None}))
"""


def _group_nice(text: str) -> int:
    return int(text.split("nice")[1])


def test_autogroup_nice_is_raised_by_n(tmp_path: Path) -> None:
    f = tmp_path / "autogroup"
    f.write_text("/autogroup-77 nice 2\n")
    lower_priority(0, autogroup=f)  # nothing to do
    assert f.read_text() == "/autogroup-77 nice 2\n"
    lower_priority(3, autogroup=f)
    assert f.read_text() == "5"
    f.write_text("/autogroup-77 nice 18\n")
    lower_priority(3, autogroup=f)
    assert f.read_text() == "19"  # (nice stops at 19)


def test_no_autogroup_file_is_fine(tmp_path: Path) -> None:
    lower_priority(1, autogroup=tmp_path / "absent")  # (the process's own nice goes up by 1)


def test_a_new_session_lowers_its_threads_and_its_group() -> None:
    """As the launcher starts a robot: in a session of its own (its own autogroup)."""
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                         start_new_session=True, check=True, timeout=60)
    got = json.loads(out.stdout)
    assert got["after"] == min(19, got["before"] + 4)
    if got["group_before"] is None:
        pytest.skip(f"no {AUTOGROUP} on this kernel")
    assert _group_nice(got["group_after"]) == min(19, _group_nice(got["group_before"]) + 4)


def test_the_team_weighs_no_more_than_the_world() -> None:
    from ringfence.launcher import NICE_STEP, agent_nice

    assert agent_nice(1) == 0  # one robot: equal to the world
    for n in (2, 3, 5, 8, 15, 30, 60):
        k = agent_nice(n)
        assert NICE_STEP ** k >= n > NICE_STEP ** (k - 1)  # the least such nice
    assert agent_nice(30) == 16 and agent_nice(10**6) == 19  # (Linux stops at 19)


def test_children_of_a_run_get_one_thread_blas(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """Every child the launcher starts imports numpy and scipy without their BLAS thread pools
    (unless the user's environment says otherwise)."""
    from ringfence.procs import SINGLE_THREAD_ENV, ProcessGroup, child_env

    for k in SINGLE_THREAD_ENV:
        monkeypatch.delenv(k, raising=False)
    assert child_env({"OPENBLAS_NUM_THREADS": "4"})["OPENBLAS_NUM_THREADS"] == "4"  # (kept)
    code = ("import os, numpy, scipy.linalg; print(len(os.listdir('/proc/self/task')), "
            "os.environ['OPENBLAS_NUM_THREADS'])")
    group = ProcessGroup()
    out = tmp_path / "out.txt"
    with out.open("wb") as f:
        child = group.start("blas", [sys.executable, "-c", code], tmp_path / "log", stdout=f)
        assert child.proc.wait(timeout=60) == 0
    threads, blas = out.read_text().split()
    assert (int(threads), blas) == (1, "1")
