"""``ringfence report``: figures and report.md from REAL runs (distributed and in-process).

One short ``ringfence run`` (10 s of mission time, a robot killed at 5 s) and one ``ringfence
sim --run-dir`` are made once per module; the report is made by the CLI as a user runs it.
"""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from ringfence.report import Progress
from ringfence.report.table import fmt
from world.output import METRICS_HEADER, read_metrics

pytestmark = pytest.mark.timeout(300)
FIGURES = ("map.png", "replanning.png", "errors.png", "watch.png")
CLI = [sys.executable, "-m", "ringfence.cli"]


def _cli(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("run") / "run"
    p = _cli("run", "configs/small.toml", "--headless", "--time-limit", "10", "--kill", "1@5",
             "--run-dir", str(d))
    assert (d / "summary.json").exists(), p.stderr[-3000:]
    return d


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("sim") / "sim"
    p = _cli("sim", "configs/small.toml", "--quiet", "--run-dir", str(d))
    assert p.returncode == 0, p.stderr[-3000:]
    return d


def _report(run: Path, out: Path) -> subprocess.CompletedProcess[str]:
    p = _cli("report", str(run), "--out", str(out))
    assert p.returncode == 0, p.stderr[-3000:]
    assert "Traceback" not in p.stderr
    return p


def _check_png(path: Path) -> None:
    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
    assert len(raw) > 20_000, f"{path.name} is only {len(raw)} bytes"
    img = mpimg.imread(io.BytesIO(raw), format="png")[..., :3]
    assert img.shape[0] > 400 and img.shape[1] > 600
    assert float(img.std()) > 0.03, f"{path.name} is (nearly) one colour"
    rgb = (img.reshape(-1, 3) * 255).round().astype(np.int64)
    colours = np.unique(rgb[:, 0] << 16 | rgb[:, 1] << 8 | rgb[:, 2])  # 1-D: fast
    assert len(colours) > 30, f"{path.name} has only {len(colours)} colours"


def _check_table(md: str, s: dict) -> None:
    assert f"| mission time | {fmt(s['mission_time'])} s |" in md
    assert f"{fmt(s['plan_cost'])} s vs {fmt(s['lower_bound'])} s" in md
    assert f"| min clearance | {fmt(s['min_clearance'])} m |" in md
    assert f"| collisions | {s['collisions']} " in md
    assert f"| robots alive | {s['robots_alive']} of 5 |" in md
    assert f"| improvements | {s['improvements']} (won by robots {s['plan_authors']}) |" in md
    tok = s["token"]
    assert (f"| token | {tok['passes']} passes, {tok['regenerations']} regenerations, "
            f"{tok['conflicts']} epochs with two tokens |") in md
    assert f"| emergency stops | {s['estops']} |" in md
    assert ("| reached goal | yes" if s["reached_goal"] else "| reached goal | no") in md
    for f in FIGURES:
        assert f"]({f})" in md


def test_report_of_a_distributed_run(run_dir, tmp_path):
    p = _report(run_dir, tmp_path / "rep")
    for f in FIGURES:
        _check_png(tmp_path / "rep" / f)
    s = json.loads((run_dir / "summary.json").read_text())
    md = (tmp_path / "rep" / "report.md").read_text()
    _check_table(md, s)
    assert s["robots_alive"] == 4 and f"{s['drops_total']} by robots" in md
    fail = s["failures"][0]
    assert f"robot 1 kill at t = {fmt(fail['t'])} s" in md
    for nb, v in fail["rewired_by"].items():  # the rewire latencies, in ms
        assert f"robot {nb}: detect {v['detect'] * 1e3:.1f} ms" in md
    assert p.stdout.split() == [str(tmp_path / "rep" / f) for f in (*FIGURES, "report.md")]


def test_run_outputs_hold_positions_plans_and_trees(run_dir):
    rows = read_metrics(run_dir / "metrics.csv")
    assert tuple(rows[0]) == METRICS_HEADER and {"x", "y"} <= set(rows[0])
    assert all(0 <= r["x"] <= 100 and 0 <= r["y"] <= 80 for r in rows)
    assert 1 not in {r["robot"] for r in rows if r["t"] > 5.5}  # killed at 5 s
    plans = json.loads((run_dir / "plans.json").read_text())
    s = json.loads((run_dir / "summary.json").read_text())
    assert [p["cost"] for p in plans["plans"]] == [p["cost"] for p in s["plans"]]
    assert plans["scenario"]["name"] == "small" and "[shape]" in plans["scenario"]["toml"]
    reports = [json.loads(f.read_text()) for f in run_dir.glob("agent-*.json")]
    assert len(reports) == 4  # robot 1 was SIGKILLed: no report
    for rep in reports:
        tree = np.asarray(rep["tree"], float).reshape(-1, 2, 2)
        assert len(tree) <= 1500
    assert any(len(rep["tree"]) for rep in reports)
    assert all("tree" not in a for a in s["agents"].values() if a)  # kept out of the summary


def test_report_of_a_sim_run(sim_dir, tmp_path):
    assert {"summary.json", "metrics.csv", "plans.json"} <= {f.name for f in sim_dir.iterdir()}
    _report(sim_dir, tmp_path / "rep")
    for f in FIGURES:
        _check_png(tmp_path / "rep" / f)
    s = json.loads((sim_dir / "summary.json").read_text())
    assert s["reached_goal"]
    _check_table((tmp_path / "rep" / "report.md").read_text(), s)


@pytest.mark.parametrize("missing", ["metrics.csv", "plans.json", "summary.json"])
def test_missing_file_is_a_clear_error(sim_dir, tmp_path, missing):
    d = tmp_path / "partial"
    shutil.copytree(sim_dir, d)
    (d / missing).unlink()
    p = _cli("report", str(d))
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert str(d / missing) in p.stderr and "missing" in p.stderr
    assert not (d / "report.md").exists()


def test_bad_metrics_and_no_dir_are_clear_errors(sim_dir, tmp_path):
    d = tmp_path / "old"
    shutil.copytree(sim_dir, d)
    lines = (d / "metrics.csv").read_text().splitlines()
    (d / "metrics.csv").write_text("\n".join(",".join(x.split(",")[:6]) for x in lines) + "\n")
    p = _cli("report", str(d))
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "metrics.csv" in p.stderr and "x, y" in p.stderr
    p = _cli("report", str(tmp_path / "nowhere"))
    assert p.returncode == 2 and "no such run directory" in p.stderr


def test_progress_only_after_a_second():
    quiet, loud = io.StringIO(), io.StringIO()
    p = Progress(quiet, quiet_for=60.0)
    p.step("drawing")
    p.close("done")
    assert quiet.getvalue() == ""
    p = Progress(loud, quiet_for=0.0)
    p.step("drawing map.png")
    p.close("done")
    assert "drawing map.png" in loud.getvalue() and "done" in loud.getvalue()
