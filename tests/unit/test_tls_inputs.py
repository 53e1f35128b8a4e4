"""The launcher's edge inputs (issue 18 item 5, the command line's part): an output nobody can
write, a team larger than the machine runs, a scenario's ``dt`` too long for its sensing, TLS
options that do not go together, plain endpoints in a TLS run. Each is refused before anything
starts: the flag or field and why, exit 2, no traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from core.model.config import ConfigError, load
from ringfence.launcher import Launcher
from ringfence.limits import PROCESS_FDS, PROCESS_RSS, Machine, max_robots
from runtime.flags import OptionError
from runtime.options import RunOptions
from tests.helpers.runs import CONFIG, ROOT


def _refused(*args: str) -> str:
    res = subprocess.run([sys.executable, "-m", "ringfence.cli", "run", *args, "--headless",
                          "--viewer", "none"], capture_output=True, text=True, timeout=60,
                         cwd=ROOT)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    return res.stderr


def test_unwritable_summary_fails_before_the_mission(tmp_path: Path) -> None:
    err = _refused(str(CONFIG), "--summary-json", "/proc/none/summary.json",
                   "--run-dir", str(tmp_path / "run"))
    assert "--summary-json: /proc/none/summary.json: cannot be written" in err
    assert not (tmp_path / "run").exists()  # nothing started, no run directory made


@pytest.mark.parametrize(("flag", "value", "why"), [
    ("summary_json", "/", "is a directory"),
    ("metrics", "/proc/none/m.csv", "cannot be written"),
    ("robots", 10_000, "more than this machine runs"),
    ("listen", ["tcp/127.0.0.1:7447"], "every link of a run is mutual TLS"),
    ("tls_ca_cert", "/etc/hostname", "--tls-ca-cert and --tls-ca-key go together"),
])
def test_bad_options_are_named(flag: str, value: object, why: str) -> None:
    with pytest.raises(OptionError, match=why) as e:
        Launcher(RunOptions(config=str(CONFIG), **{flag: value}))  # type: ignore[arg-type]
    assert e.value.flag == "--" + flag.replace("_", "-")


def test_a_ca_that_is_not_one_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "ca.pem"
    bad.write_text("not a certificate")
    with pytest.raises(OptionError, match="not a PEM certificate") as e:
        Launcher(RunOptions(config=str(CONFIG), tls_ca_cert=str(bad), tls_ca_key=str(bad)))
    assert e.value.flag == "--tls-ca-cert"


def test_a_team_too_large_in_the_config_names_the_field(tmp_path: Path) -> None:
    cfg = tmp_path / "huge.toml"
    cfg.write_text(CONFIG.read_text().replace("robots = 5", "robots = 100000"))
    with pytest.raises(ConfigError, match="team.robots: 100000 robots are more"):
        Launcher(RunOptions(config=str(cfg)))


def test_the_cap_follows_from_the_machine_and_the_scenario() -> None:
    big = Machine(cores=2, mem_available=10**15, nofile=10**9)
    assert max_robots(big, topology="ring", clock="lockstep", dt=0.05)[0] > 10**6
    mem = Machine(cores=2, mem_available=11 * PROCESS_RSS, nofile=10**9)
    assert max_robots(mem, topology="ring", clock="lockstep", dt=0.05)[0] == 10  # + the world
    fds = Machine(cores=2, mem_available=10**15, nofile=PROCESS_FDS + 51)
    assert max_robots(fds, topology="mesh", clock="lockstep", dt=0.05)[0] == 50
    assert max_robots(fds, topology="ring", clock="lockstep", dt=0.05)[0] > 50
    slow, fast = (max_robots(big, topology="ring", clock="realtime", dt=dt)[0]
                  for dt in (0.05, 0.1))
    assert 0 < slow < fast  # a longer tick holds more robots' CPU


def test_dt_too_long_for_the_sensing_range(tmp_path: Path) -> None:
    scen = load(CONFIG)
    dt = scen.world.sensing_range / scen.team.v_max  # a tick's step: the whole range
    cfg = tmp_path / "dt.toml"
    cfg.write_text(CONFIG.read_text().replace("dt = 0.05", f"dt = {dt}")
                   .replace("k_rho = ", "k_rho = 0.01 #").replace("k_phi = ", "k_phi = 0.01 #"))
    with pytest.raises(ConfigError, match=r"world.dt: team.v_max·dt = .* must be <= "):
        load(cfg)
    err = _refused(str(cfg))
    assert "world.dt" in err and "sensing_range" in err
