"""``ringfence run --hosts netns`` on real processes: every process in a network namespace of
its own, links through the run's hub with delay, jitter and loss (docs/running.md).

Needs root (CI runs as root). Where namespaces cannot be made the test fails and says why: a
skip would hide that the mode was never run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import psutil
import pytest

from tests.helpers.runs import ROOT, Run, Runner

SHORT = ROOT / "tests" / "data" / "short.toml"  # ~13 s of mission
IMPAIRED = ("--hosts", "netns", "--clock", "realtime", "--link-delay-ms", "20",
            "--link-jitter-ms", "10", "--link-loss", "0.02")


def _netns() -> list[str]:
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, check=False)
    return [line.split()[0] for line in out.stdout.splitlines() if line.split()]


def _mine(run_id: str) -> list[str]:
    return [n for n in _netns() if n.startswith(f"rfn-{run_id}-")]


@pytest.fixture(autouse=True)
def _can_make_namespaces() -> None:
    if os.geteuid() != 0:
        pytest.fail("--hosts netns needs root to make network namespaces: run the system "
                    "tests as root (CI does)")
    probe = f"rfn-probe{os.getpid()}-hub"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    if made.returncode != 0:
        pytest.fail(f"cannot make a network namespace here: {made.stderr.strip()}")


def _start(runner: Runner, *args: str) -> tuple[str, subprocess.Popen[str], Path]:
    run_id = runner.new_id()
    cmd, d = runner.command(run_id, *args, config=SHORT)
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 90
    while not (d / "pids.json").exists():  # the world and every robot started
        assert proc.poll() is None and time.monotonic() < deadline, (
            proc.stderr and proc.stderr.read())
        time.sleep(0.2)
    assert len(_mine(run_id)) == 5 + 2
    return run_id, proc, d


def _running(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE  # (reaped by init or not)
    except psutil.NoSuchProcess:
        return False


def _gone(pids: list[int], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not any(_running(p) for p in pids):
            return True
        time.sleep(0.1)
    return False


def test_impaired_links_after_a_sigkilled_run(runner: Runner) -> None:
    """A launcher SIGKILLed mid-run leaves its namespaces (its processes exit on their own);
    the next start removes them by their run id; that run, N = 5 on hosts of their own, every
    link 20 ms ± 10 ms one way and 2% loss each way, reaches the goal with 0 collisions, and
    leaves nothing behind."""
    killed, proc, d = _start(runner, "--hosts", "netns")
    children = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
    proc.kill()
    proc.wait()
    # (each notices its launcher gone at its own pace: ~9 s under load here)
    assert _gone(children, 30), "the run's processes outlived their launcher"
    assert len(_mine(killed)) == 7  # what a SIGKILL leaves

    run: Run = runner.run(*IMPAIRED, config=SHORT, timeout=120)
    run.ok()
    hosts = run.summary["hosts"]
    assert killed in hosts["removed_leftovers"]
    assert _mine(killed) == [] and _mine(runner.run_ids[-1]) == []
    relay = hosts["relay"]
    assert len(relay) == 30  # every ordered pair of 6 hosts carried bytes
    chunks = sum(v["chunks"] for v in relay.values())
    mean = sum(v["delay_sum_ms"] for v in relay.values()) / chunks
    assert 17 <= mean <= 25 and max(v["delay_max_ms"] for v in relay.values()) <= 30.5, relay
    packets = sum(c["lossy"] for c in hosts["iptables"].values())
    dropped = sum(c["dropped"] for c in hosts["iptables"].values())
    assert 0.01 < dropped / packets < 0.03, hosts["iptables"]
    print(f"netns N=5, 20±10 ms, 2% loss: mission {run.summary['mission_time']:.2f} s, "
          f"relay mean delay {mean:.1f} ms over {chunks} chunks, dropped {dropped}/{packets} "
          f"packets ({100 * dropped / packets:.2f}%), plan spread "
          f"{max(p['spread'] for p in run.summary['plans']):.3f} s")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_leaves_no_namespace(runner: Runner, sig: signal.Signals) -> None:
    run_id, proc, _ = _start(runner, "--hosts", "netns")
    proc.send_signal(sig)
    assert proc.wait(timeout=60) in (1, 130)
    assert _mine(run_id) == []


def test_a_cut_of_two_from_five_commits_on_the_majority_side_only(runner: Runner) -> None:
    """Robots 3 and 4 cut from 0, 1, 2 for 5 s (mesh: no router carries their traffic across):
    only the majority side may commit; a holder on the minority side says ``no_quorum``."""
    run = runner.run(*IMPAIRED, "--topology", "mesh", "--partition", "3,4@4+5", config=SHORT,
                     timeout=120)
    run.ok()
    hosts = run.summary["hosts"]
    cut, heal = (e["t"] for e in hosts["events"])
    assert [e["kind"] for e in hosts["events"]] == ["partition", "heal"] and heal - cut > 4.5
    events = run.summary["events"]
    during = [e for e in events if cut <= e["t"] <= heal]
    minority, majority = {3, 4}, {0, 1, 2}
    commits = [e["robot_from"] for e in during if e["kind"] == "plan_committed"
               and e.get("reason") != "estop"]
    assert set(commits) <= majority or set(commits) <= minority
    assert not set(commits) & minority  # a minority of the roster never commits
    for e in events:
        if e["kind"] == "no_quorum":
            assert len(set(e["answered"]) & set(range(5))) < 3, e
    lost = {e["robot"] for e in events if e["kind"] == "rewire" and cut <= e["t"]}
    assert lost, "the cut was not seen: no robot rewired"
    assert run.summary["plans_followed"]["most"] <= 2
    assert _mine(runner.run_ids[-1]) == []
