"""Rerun: one recording from every process of a real run, and the ``--viewer`` fallbacks.

The real runs use the harness of ``tests/helpers/runs.py`` and the ``runner`` fixture (fresh
run ids, isolated run dirs under ``tmp_path``, no process left behind) on
``configs/small.toml`` with 3 robots in lockstep and a short mission time limit; one robot is
SIGKILLed half-way, so its part of the recording has no footer, and the others' parts must be whole.
"""

from __future__ import annotations

import datetime as dt
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import psutil
import pytest
from rerun.chunk import RrdReader

from core.model.mission import token_holder
from ringfence.launcher import Launcher, RunOptions
from tests.helpers.runs import CONFIG, Runner
from viz import viewer
from viz.agent_log import ROW_PERIOD
from viz.columns import FLUSH_PERIOD, FLUSH_WAIT, Batch
from viz.recording import reachable
from viz.style import ERR_KINDS

ROBOTS = 3
T_LIMIT = 8.0
T_KILL = 5.0


def no_display(mp: pytest.MonkeyPatch) -> None:
    mp.delenv("DISPLAY", raising=False)
    mp.delenv("WAYLAND_DISPLAY", raising=False)


def sim_times(path: Path) -> dict[str, list[float]]:
    """Entity path -> the ``sim_time`` (s) of every row of the recording (static rows: [])."""
    reader = RrdReader(path)
    out: dict[str, list[float]] = defaultdict(list)
    for chunk in reader.stream().collect().stream():
        rows = out[chunk.entity_path]
        batch = chunk.to_record_batch()
        if "sim_time" in batch.schema.names:
            rows += [v.total_seconds() for v in batch.column("sim_time").to_pylist()
                     if isinstance(v, dt.timedelta)]
    return out


def rerun_leftovers(tmp: Path) -> list[psutil.Process]:
    left = []
    for p in psutil.process_iter(["name", "cmdline"]):
        cmd = " ".join(p.info["cmdline"] or [])
        if "rerun" in (p.info["name"] or "") + cmd and str(tmp) in cmd:
            left.append(p)
    return left


@pytest.fixture
def clean(tmp_path: Path) -> Iterator[None]:
    yield
    left = rerun_leftovers(tmp_path)
    for p in left:
        p.kill()
    assert not left, left


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_run_records_every_process(runner: Runner, tmp_path: Path,
                                   monkeypatch: pytest.MonkeyPatch, clean: None) -> None:
    no_display(monkeypatch)  # the default (auto) then saves <run dir>/recording.rrd
    victim = next(r for r in range(ROBOTS) if r != token_holder(3, list(range(ROBOTS))))
    run = runner.run("--robots", str(ROBOTS), "--time-limit", str(T_LIMIT),
                     "--kill", f"{victim}@{T_KILL}", viewer=None)  # (the default: auto)
    s = run.summary
    assert s["end_reason"] == "time_limit", run.stderr[-3000:]
    assert s["viewer"] == "save" and "no display" in run.stderr
    rec = run.run_dir / viewer.RECORDING
    assert s["recording"] == str(rec) and rec.exists()
    assert f"rerun {rec}" in run.stderr
    assert not (run.run_dir / viewer.PARTS_DIR).exists()  # merged, parts removed

    reader = RrdReader(rec)
    stores = reader.recordings()
    assert [(e.application_id, e.recording_id) for e in stores] == [("ringfence", s["run_id"])]
    assert reader.blueprints(), "the default blueprint is missing"

    rows = sim_times(rec)

    def spans(path: str, lo: float, hi: float, at_least: int = 2) -> None:
        ts = rows.get(path)
        assert ts is not None, f"{path} missing; have {sorted(rows)}"
        assert len(set(ts)) >= at_least, (path, sorted(set(ts))[:5])
        assert min(ts) <= lo + 1e-9 and max(ts) >= hi - 1e-9, (path, min(ts), max(ts))

    # the world: the truth every tick, static map, the committed plan
    end = T_LIMIT - 0.2
    for path in ("/map/shape", "/map/robots", "/truth/clearance",
                 *(f"/truth/{k}" for k in ERR_KINDS)):
        spans(path, 0.0, end, at_least=int(T_LIMIT / 0.05) - 5)
    spans("/map/trails", 0.5, end - 0.3)
    spans("/map/watch", 0.5, end - 0.5)  # the boundary by time since watched, every 10 ticks
    for path in ("/map/plan/centre", "/map/plan/outlines", "/map/obstacles/unknown"):
        spans(path, 0.0, 0.0, at_least=1)
    for path in ("/map/goal", "/map/obstacles/known", "/map/bounds"):
        assert path in rows  # static
    assert len(rows["/events/world"]) >= 3
    # every robot: its tree (at most every 1 s), its own errors, pose and links (10 Hz), until
    # it died
    # (a SIGKILLed process loses what it had not written: each flush waits for the writes, so
    # at most its last FLUSH_PERIOD of sim_time; here one more of margin)
    for r in range(ROBOTS):
        last = T_KILL - 2 * FLUSH_PERIOD if r == victim else end
        spans(f"/map/agents/{r}/tree", 0.0, min(last, 3.0), at_least=2)
        assert len(rows[f"/map/agents/{r}/tree"]) <= T_LIMIT + 1
        for path in (f"/map/agents/{r}/pose", f"/map/agents/{r}/links",
                     *(f"/errors/{k}/{r}" for k in ERR_KINDS)):
            spans(path, 0.0, last, at_least=int(last / ROW_PERIOD) - 3)
    assert max(rows[f"/errors/e_rho/{victim}"]) <= T_KILL + 0.5  # it died there
    assert all(f"/ring/{r}" in rows for r in range(ROBOTS))
    holder = token_holder(3, list(range(ROBOTS)))
    assert rows.get(f"/events/robot_{holder}"), "the holder's plan_committed event"


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_web_viewer_is_served_and_stopped(runner: Runner, clean: None) -> None:
    run = runner.run("--robots", str(ROBOTS), "--time-limit", "3", "--viewer", "web")
    s = run.summary
    assert s["end_reason"] == "time_limit", run.stderr[-3000:]
    assert s["viewer"] == "web", run.stderr[-2000:]
    assert "web viewer (loopback only): http://127.0.0.1:" in run.stderr
    assert Path(s["recording"]).exists()
    assert sim_times(Path(s["recording"]))["/map/shape"]
    [pid] = s["processes"]["viewer"]  # not a terminal: stopped with the run
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE


def test_no_display_falls_back_to_saving() -> None:
    auto = viewer.choose("auto", env={})
    assert (auto.mode, auto.record) == ("save", True)
    assert any("no display" in n for n in auto.notes)
    spawn = viewer.choose("spawn", env={"DISPLAY": ""})
    assert (spawn.mode, spawn.record) == ("save", True) and "display" in spawn.notes[0]
    assert viewer.choose("auto", env={"DISPLAY": ":0"}).mode == "spawn"
    assert viewer.choose("spawn", env={"WAYLAND_DISPLAY": "wayland-0"}).mode == "spawn"
    none = viewer.choose("none", env={})
    assert (none.mode, none.record) == ("none", False)
    assert viewer.choose("none", rrd="x.rrd").mode == "save"
    assert viewer.choose("connect").url == viewer.DEFAULT_CONNECT_URL
    with pytest.raises(ValueError):
        viewer.choose("window")


def test_launcher_falls_back_without_a_viewer(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """No display for ``spawn``, nobody listening for ``connect``: the run still records."""
    no_display(monkeypatch)
    for mode, url in (("spawn", None), ("connect", f"rerun+http://127.0.0.1:{_closed()}/proxy")):
        la = Launcher(RunOptions(str(CONFIG), viewer=mode, viewer_url=url,
                                 run_dir=str(tmp_path / mode), quiet=True))
        la.viewing.start()
        assert la.viewing.choice.mode == "save" and la.viewing.rerun_url is None, mode
        assert la.viewing.recording == tmp_path / mode / viewer.RECORDING
        told = la.viewing.process_settings("world")  # (what the manifest tells the world)
        assert told == {"rrd": str(viewer.part_path(tmp_path / mode, "world")),
                        "rerun_url": None}
        assert not la.viewing.procs.children
    assert not reachable(f"rerun+http://127.0.0.1:{_closed()}/proxy", timeout=0.5)
    assert viewer.url_address("rerun+http://127.0.0.1:9876/proxy") == ("127.0.0.1", 9876)
    assert viewer.url_address("nonsense") is None


def test_loopback_only_commands() -> None:
    web = viewer.web_command("rerun", 1, 2)
    assert web[web.index("--bind") + 1] == "127.0.0.1" and "--serve-web" in web
    spawn = viewer.spawn_command("rerun", 1)
    assert spawn[spawn.index("--bind") + 1] == "127.0.0.1"
    assert viewer.web_url(5, 6) == ("http://127.0.0.1:6/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1"
                                    "%3A5%2Fproxy")


def test_rerun_binary_not_its_wrapper() -> None:
    """The launcher ends what it starts: the binary itself, not a wrapper that forks it."""
    exe = viewer.rerun_exe()
    assert exe is not None
    with open(exe, "rb") as f:
        assert f.read(2) != b"#!"


def _closed() -> int:
    """A port nobody listens on (it was free a moment ago)."""
    from ringfence.procs import free_port

    return free_port()


def test_a_flush_waits_for_the_writes_until_one_wait_times_out(caplog: pytest.LogCaptureFixture
                                                               ) -> None:
    """Each due flush waits (bounded) for the pipeline; after a wait timed out (a slow live
    viewer) flushes start and no longer wait, said once."""
    class Rec:
        def __init__(self) -> None:
            self.waits: list[float] = []

        def flush(self, *, timeout_sec: float) -> None:
            self.waits.append(timeout_sec)
            if timeout_sec > 0 and len(self.waits) == 2:
                raise TimeoutError("flush timed out")

    rec = Rec()
    batch = Batch(rec, period=1.0)  # type: ignore[arg-type]
    for t in (0.0, 0.5, 1.0, 2.0, 3.0):
        batch.due(t)
    assert rec.waits == [FLUSH_WAIT, FLUSH_WAIT, 0.0, 0.0]
    assert [r.message for r in caplog.records].count(
        "the recording is slow to write (flush timed out); no longer waiting for it") == 1
