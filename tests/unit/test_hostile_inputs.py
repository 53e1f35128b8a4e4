"""The edge inputs of issue 18 item 5 that no other test gives to the command line itself:
``--kill-on-win 99``, ``robots = 10000`` and ``dt = 1e9``. Exit 2, one error naming the flag,
or the file and field, and why; no traceback, nothing started. (The others: a non-UTF-8 config
and a directory as config ``tests/unit/test_config.py``; ``--kill 99@5``, ``--time-limit -5``
and ``nan``, ``--state-wait -1``, ``--tick-deadline 0`` ``tests/unit/test_options.py``, which
also runs the command as a process; an unwritable ``--summary-json``
``tests/unit/test_tls_inputs.py``.)"""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from ringfence.cli import main
from tests.helpers.runs import CONFIG


def _refused(caplog: pytest.LogCaptureFixture, tmp: Path, *argv: str) -> str:
    caplog.clear()
    with caplog.at_level(logging.INFO):
        rc = main(["run", *argv, "--headless", "--viewer", "none", "--run-dir", str(tmp / "r")])
    errors = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert rc == 2 and len(errors) == 1 and errors[0].exc_info is None, caplog.text
    assert not (tmp / "r").exists()  # nothing started
    return f"{errors[0].name}: {errors[0].getMessage()}"


def test_a_winner_to_kill_who_is_not_in_the_team(caplog: pytest.LogCaptureFixture,
                                                 tmp_path: Path) -> None:
    assert _refused(caplog, tmp_path, str(CONFIG), "--kill-on-win", "99") == (
        "ringfence run: --kill-on-win: robot 99 is not in a team of 5 (ids 0..4)")


@pytest.mark.parametrize(("old", "new", "says"), [
    ("robots = 5", "robots = 10000",
     "team.robots: 10000 robots are more than this machine runs: at most "),
    ("dt = 0.05", "dt = 1e9", "team.k_rho: k_rho·world.dt = 1e+09 must be <= 1")])
def test_ten_thousand_robots_and_a_tick_of_1e9_s(caplog: pytest.LogCaptureFixture,
                                                 tmp_path: Path, old: str, new: str,
                                                 says: str) -> None:
    cfg = tmp_path / "edge.toml"
    cfg.write_text(CONFIG.read_text().replace(old, new))
    assert _refused(caplog, tmp_path, str(cfg)).startswith(
        f"ringfence: bad scenario: {cfg}: {says}")
