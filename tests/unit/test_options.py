"""Options of a run, declared once (:mod:`runtime.options`): the flags of ``ringfence run``,
``python -m agent`` and ``python -m world`` derive from the same fields, bad values are refused
naming the flag, and the launcher's manifest hands each process exactly its settings."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import msgspec
import pytest

from core.model.jit import COMPILE_NOTICE
from runtime.faults import FaultSpec
from runtime.flags import OptionError, add_flags, from_args
from runtime.manifest import ManifestError, read_manifest, settings_from, write_manifest
from runtime.options import (
    AGENT_TAKES,
    WORLD_TAKES,
    AgentSettings,
    RunOptions,
    WorldSettings,
    check_team,
    validated,
)
from runtime.session import Endpoints

ROOT = Path(__file__).resolve().parents[2]
CONFIG = str(ROOT / "configs" / "small.toml")


def run_options(*argv: str) -> RunOptions:
    p = argparse.ArgumentParser()
    add_flags(p, RunOptions, positional=("config",))
    return from_args(RunOptions, p.parse_args([CONFIG, *argv]), positional=("config",))


def test_defaults_are_the_structs_and_flags_set_fields() -> None:
    o = run_options()
    assert o == RunOptions(CONFIG)  # a flag not given is the field's own default
    assert (o.state_wait, o.bundle_wait, o.bid_wait, o.winner_wait, o.tick_deadline,
            o.lease_ms, o.clock, o.viewer) == (2.0, 2.0, 4.0, 4.0, 10.0, 1000, "lockstep", "auto")
    o = run_options("--state-wait", "2.5", "--kill", "1@3", "--kill", "holder@4.5", "--multicast",
                    "--clock", "realtime", "--kill-on-win", "2")
    assert (o.state_wait, o.kill, o.multicast, o.clock, o.kill_on_win) == (
        2.5, ["1@3", "holder@4.5"], True, "realtime", [2])
    assert o.faults() == [FaultSpec(3.0, 1, "kill"), FaultSpec(4.5, -1, "kill")]


@pytest.mark.parametrize(("argv", "flag", "why"), [
    (["--time-limit", "-5"], "--time-limit", "must be > 0"),
    (["--time-limit", "nan"], "--time-limit", "must be > 0, got nan"),
    (["--time-limit", "inf"], "--time-limit", "must be finite"),
    (["--bid-wait", "-1"], "--bid-wait", "must be > 0"),
    (["--tick-deadline", "0"], "--tick-deadline", "must be >= 0.01"),
    (["--tick-deadline", "1e-9"], "--tick-deadline", "must be >= 0.01"),  # (issue 25)
    (["--drop-rate", "1"], "--drop-rate", "must be < 1"),
    (["--lease-ms", "0"], "--lease-ms", "must be >= 1"),
    (["--robots", "2"], "--robots", "must be >= 3"),
    (["--kill", "2"], "--kill", "expected ID@T"),
    (["--freeze", "1@-3"], "--freeze", "time finite and >= 0"),
    (["--kill-on-win", "-1"], "--kill-on-win", "must be >= 0"),
    (["--run-id", "a/b"], "--run-id", "letters, digits"),
])
def test_bad_option_names_the_flag_and_why(argv: list[str], flag: str, why: str) -> None:
    with pytest.raises(OptionError) as ei:
        run_options(*argv).faults()
    assert ei.value.flag == flag and why in ei.value.reason, str(ei.value)
    assert str(ei.value).startswith(f"{flag}: ")


def test_options_naming_robots_must_name_robots_of_the_team() -> None:
    check_team(run_options("--kill", "4@5", "--kill-on-win", "4"), 5)
    for argv, flag in ((["--kill", "99@5"], "--kill"), (["--freeze", "5@1"], "--freeze"),
                       (["--kill-on-win", "5"], "--kill-on-win")):
        with pytest.raises(OptionError) as ei:
            check_team(run_options(*argv), 5)
        assert ei.value.flag == flag and "not in a team of 5" in ei.value.reason


def test_a_struct_built_in_code_is_checked_too() -> None:
    with pytest.raises(OptionError, match="--winner-wait: must be > 0"):
        validated(RunOptions(CONFIG, winner_wait=-1.0))
    assert validated(RunOptions(CONFIG, state_wait=3)).state_wait == 3.0


def test_the_processes_take_the_run_options_as_declared_there() -> None:
    run = {f.name: f for f in msgspec.structs.fields(RunOptions)}
    for struct, takes in ((AgentSettings, AGENT_TAKES), (WorldSettings, WORLD_TAKES)):
        mine = {f.name: f for f in msgspec.structs.fields(struct)}
        for name in takes:
            assert mine[name] == run[name], name  # same type, bounds, help and default
    with pytest.raises(msgspec.ValidationError):
        msgspec.convert({"config": "c", "run_id": "r", "id": 0, "tick_deadline": 1.0},
                        AgentSettings)  # (a robot has no tick deadline: unknown field)


def _manifest(tmp_path: Path):
    from ringfence.manifest import build_manifest

    opts = run_options("--bundle-wait", "2.5", "--tick-deadline", "5", "--kill", "1@3",
                       "--kill-on-win", "2", "--lease-ms", "700")
    eps = {r: Endpoints(listen=[f"unixsock-stream//x/{r}.sock"], connect=["w"]) for r in range(5)}
    m = build_manifest(opts, run_id="r1", run_dir=tmp_path, robots=5, seed=9, topology="ring",
                       world_eps=Endpoints(listen=["unixsock-stream//x/w.sock"], connect=[]),
                       robot_eps=eps, agent_nice=3,
                       viz=lambda name: {"rrd": f"/rrd/{name}", "rerun_url": None})
    return write_manifest(tmp_path / "manifest.json", m), m


def test_the_manifest_hands_each_process_its_settings(tmp_path: Path) -> None:
    path, m = _manifest(tmp_path)
    back = read_manifest(path)
    assert back == m
    w = back.world
    assert (w.run_id, w.robots, w.seed, w.tick_deadline, w.kill, w.lease_ms, w.zenoh_mode) == (
        "r1", 5, 9, 5.0, ["1@3"], 700, "router")
    assert w.pids_file == str(tmp_path / "pids.json") and w.rrd == "/rrd/world"
    a2 = back.agent(2)
    assert (a2.id, a2.bundle_wait, a2.die_on_win, a2.nice, a2.lease_ms, a2.out) == (
        2, 2.5, True, 3, 700, str(tmp_path))
    assert a2.listen == ["unixsock-stream//x/2.sock"] and not back.agent(1).die_on_win
    with pytest.raises(ValueError, match="robot 7 is not in this run"):
        back.agent(7)


def test_flags_given_with_the_manifest_override_it(tmp_path: Path) -> None:
    from agent.cli import build_parser, robot_config

    path, _ = _manifest(tmp_path)
    args = build_parser().parse_args(["--manifest", str(path), "--id", "3", "--winner-wait", "4"])
    st = settings_from(AgentSettings, args, lambda m: m.agent(args.id))
    assert (st.id, st.winner_wait, st.bundle_wait, st.run_id) == (3, 4.0, 2.5, "r1")
    cfg = robot_config(st)  # the robot's view of its settings
    assert (cfg.clock, cfg.winner_wait, cfg.bundle_wait, cfg.die_on_win, cfg.parent_pid) == (
        "lockstep", 4.0, 2.5, False, st.parent_pid)


def test_a_bad_manifest_is_refused_naming_the_file(tmp_path: Path) -> None:
    path, m = _manifest(tmp_path)
    data = json.loads(path.read_text())
    data["agents"][0]["state_wait"] = -1
    path.write_text(json.dumps(data))
    with pytest.raises(ManifestError, match=r"manifest.json: not a run manifest .*state_wait"):
        read_manifest(path)
    with pytest.raises(ManifestError, match="cannot read it"):
        read_manifest(tmp_path / "none.json")


def _cli(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *argv], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)


def test_ringfence_run_refuses_bad_options_in_one_line() -> None:
    """Exit 2 naming the flag and why, before any process starts (no traceback)."""
    for argv, flag in ((["--time-limit", "-5"], "--time-limit"),
                       (["--time-limit", "nan"], "--time-limit"),
                       (["--kill", "99@5"], "--kill"), (["--state-wait", "-1"], "--state-wait"),
                       (["--tick-deadline", "0"], "--tick-deadline")):
        p = _cli("ringfence.cli", "run", CONFIG, "--headless", "--viewer", "none", *argv)
        assert p.returncode == 2, p.stderr
        # (the progress line of a slow start, on a cold cache or a loaded host, is not the error)
        lines = [ln for ln in p.stderr.strip().splitlines() if ln != COMPILE_NOTICE]
        assert len(lines) == 1 and lines[0].startswith(f"ringfence run: {flag}: "), p.stderr


def test_the_processes_help_lists_their_flags() -> None:
    for module, flags in (("agent", ("--manifest", "--id", "--state-wait", "--bid-wait",
                                     "--connect")),
                          ("world", ("--manifest", "--tick-deadline", "--startup-timeout"))):
        p = _cli(module, "--help")
        assert p.returncode == 0 and all(f in p.stdout for f in flags), p.stdout
