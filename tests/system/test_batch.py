"""``ringfence batch`` end to end, on short cases (a 4 s mission of ``configs/small.toml``, about
2 s of wall each): a batch and its report, resumed after the batch was killed, a hanging case
and a crashing one as rows with their errors, and the same cases on Dask: a ``LocalCluster``,
and a scheduler plus two workers started as separate processes on loopback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import psutil
import pytest

from ringfence.batch import results, runner
from ringfence.batch.cases import Case
from ringfence.batch.shell import main
from ringfence.procs import free_port

ROOT = Path(__file__).resolve().parents[2]


def tiny(tmp_path: Path) -> Path:
    cfg = tmp_path / "tiny.toml"
    text = (ROOT / "configs" / "small.toml").read_text()
    cfg.write_text(text.replace('name = "small"', 'name = "tiny"')
                   .replace("time_limit = 120.0", "time_limit = 4.0"))
    return cfg


def spec(tmp_path: Path, seeds: int, extra: str = "") -> Path:
    cfg = tiny(tmp_path)
    path = tmp_path / "spec.toml"
    path.write_text(f"""name = "t"\ntimeout = 120\n[[faults]]\nname = "kill"\nkind = "kill"
window = [1.0, 3.0]\n[[cases]]\nconfigs = ["{cfg.name}"]\nseeds = {{count = {seeds}}}
faults = ["none", "kill"]\n{extra}""")
    return path


def need_distributed() -> ModuleType:
    """``distributed``, or a skip that says why (a failure under CI, which installs the extra:
    ``.ci/run`` sets ``RINGFENCE_CI``)."""
    try:
        import distributed
    except ImportError:
        why = "the 'dask' extra is not installed (pip install -e '.[dask]')"
        if os.environ.get("RINGFENCE_CI"):
            pytest.fail(f"CI must run the Dask tests: {why}")
        pytest.skip(why)
    return distributed


def no_children() -> None:
    left = psutil.Process().children(recursive=True)
    assert not left, f"left behind: {left}"


def test_a_batch_is_resumed_after_a_kill_and_reported(tmp_path: Path) -> None:
    sp, out = spec(tmp_path, 2), tmp_path / "out"
    cmd = [sys.executable, "-m", "ringfence.cli", "batch", str(sp), "--out", str(out),
           "--jobs", "1", "--quiet"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    csv = out / "results.csv"
    deadline = time.monotonic() + 60
    while not results.read_rows(csv) and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)  # (the batch killed, a case in flight)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    first = results.read_rows(csv)
    assert 1 <= len(first) < 4
    no_children()
    with csv.open("a") as f:  # (and a row torn by the kill)
        f.write("tiny:kill:9:sim,tin")
    assert main(str(sp), jobs=2, out=str(out), scheduler=None, quiet=True) == 0
    rows = results.read_rows(csv)
    assert [r["case"] for r in rows[:len(first)]] == [r["case"] for r in first]
    assert sorted(r["case"] for r in rows) == sorted(
        f"tiny:{f}:{s}:sim" for f in ("none", "kill") for s in range(2))
    assert all(r["status"] == "ok" and r["mission_time"] == pytest.approx(4.0, abs=0.06)
               for r in rows)
    kills = [r for r in rows if r["schedule"] == "kill"]
    assert all(r["robots_alive"] == 4 and r["failures"] == 1 and r["rewires"] == 2
               for r in kills)
    k = kills[0]
    again = subprocess.run(k["replay"].replace("ringfence", f"{sys.executable} -m ringfence.cli",
                                               1).split() + ["--quiet"],
                           cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert again.returncode == 1 and "did NOT reach the goal at t=4.0 s" in again.stderr
    report = (out / "report.md").read_text()
    assert "4 cases, 0 successes" in report and "| tiny | 0% [0, 66] (2) | 0% [0, 66] (2) |" \
        in report
    assert (out / "mission_time.png").stat().st_size > 0 and (out / "cost_lb.png").exists()
    no_children()


def test_a_hanging_case_and_a_crashing_one_are_rows_with_their_errors(tmp_path: Path) -> None:
    hang = Case(id="small:none:3:sim", config="configs/small.toml", map="small", seed=3,
                schedule="none", kind="NoFault", engine="sim", timeout=1.0)
    row = runner.execute(hang)
    assert row["status"] == "timeout" and "time limit of 1 s" in row["error"]
    assert row["replay"] == "ringfence sim configs/small.toml --seed 3"
    assert 1.0 <= row["wall_s"] < 15
    crash = Case(id="gone:none:3:sim", config=str(tmp_path / "gone.toml"), map="gone", seed=3,
                 schedule="none", kind="NoFault", engine="sim", timeout=60.0)
    row = runner.execute(msgspec_dict(crash))
    assert row["status"] == "error" and row["error"].startswith("exit 2, no summary:")
    assert "gone.toml" in row["error"]
    no_children()


def msgspec_dict(case: Case) -> dict:
    import msgspec

    return msgspec.to_builtins(case)


def test_a_local_dask_cluster_runs_the_same_cases(tmp_path: Path) -> None:
    distributed = need_distributed()
    sp, out = spec(tmp_path, 1), tmp_path / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None, scheduler_port=0) as cluster:
        assert main(str(sp), jobs=None, out=str(out), scheduler=cluster.scheduler_address,
                    quiet=True) == 0
    rows = results.read_rows(out / "results.csv")
    assert sorted(r["case"] for r in rows) == ["tiny:kill:0:sim", "tiny:none:0:sim"]
    assert all(r["status"] == "ok" for r in rows)
    no_children()


@pytest.fixture
def dask_cluster(tmp_path: Path) -> Iterator[str]:
    """``dask scheduler`` and two ``dask worker`` processes on loopback, free ports; all ended
    (their process groups) afterwards."""
    need_distributed()
    dask = str(Path(sys.executable).with_name("dask"))
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    log = (tmp_path / "dask.log").open("wb")
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=log, stderr=log, env=env, cwd=ROOT,
                              start_new_session=True)]
    procs += [subprocess.Popen([dask, "worker", address, "--host", "127.0.0.1", "--nthreads",
                                "1", "--no-nanny", "--no-dashboard", "--name", f"w{i}"],
                               stdout=log, stderr=log, env=env, cwd=ROOT,
                               start_new_session=True) for i in range(2)]
    try:
        from distributed import Client

        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):  # (the workers first: they would wait for their scheduler)
            try:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait(5)
            except ProcessLookupError:
                pass
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)
        log.close()


def test_a_scheduler_and_two_worker_processes_run_the_cases(tmp_path: Path,
                                                            dask_cluster: str) -> None:
    from distributed import Client

    sp, out = spec(tmp_path, 1), tmp_path / "out"
    assert main(str(sp), jobs=None, out=str(out), scheduler=dask_cluster, quiet=True) == 0
    rows = results.read_rows(out / "results.csv")
    assert sorted(r["case"] for r in rows) == ["tiny:kill:0:sim", "tiny:none:0:sim"]
    assert all(r["status"] == "ok" for r in rows)
    with Client(dask_cluster, timeout=30) as c:  # (both workers still there)
        assert len(c.scheduler_info()["workers"]) == 2
    kids = psutil.Process().children(recursive=True)  # (only the cluster's own processes)
    assert all("dask" in " ".join(k.cmdline()) for k in kids), kids
