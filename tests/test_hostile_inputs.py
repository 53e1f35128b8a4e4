"""The edge inputs of issue 18 item 5 that no other test gives to the command line itself:
``--kill-on-win 99``, ``robots = 10000`` and ``dt = 1e9``. Exit 2, one line naming the flag or
the file and field and why, no traceback, nothing started. (The others: a non-UTF-8 config and
a directory as config ``tests/test_config.py``; ``--kill 99@5``, ``--time-limit -5`` and
``nan``, ``--nb-wait -1``, ``--tick-deadline 0`` ``tests/test_options.py``; an unwritable
``--summary-json`` ``tests/test_tls_inputs.py``.)"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from runs import CONFIG, ROOT

from core.model.jit import COMPILE_NOTICE


def _refused(*argv: str) -> str:
    p = subprocess.run([sys.executable, "-m", "ringfence.cli", "run", *argv, "--headless",
                        "--viewer", "none"], capture_output=True, text=True, timeout=120,
                       cwd=ROOT)
    lines = [ln for ln in p.stderr.strip().splitlines() if ln != COMPILE_NOTICE]
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert "Traceback" not in p.stderr
    return lines[0]


def test_a_winner_to_kill_who_is_not_in_the_team() -> None:
    assert _refused(str(CONFIG), "--kill-on-win", "99") == (
        "ringfence run: --kill-on-win: robot 99 is not in a team of 5 (ids 0..4)")


def test_ten_thousand_robots_and_a_tick_of_1e9_s(tmp_path: Path) -> None:
    text = CONFIG.read_text()
    for name, old, new, says in (
            ("robots", "robots = 5", "robots = 10000", "team.robots: 10000 robots are more "
                                                       "than this machine runs: at most "),
            ("dt", "dt = 0.05", "dt = 1e9", "team.k_rho: k_rho·world.dt = 1e+09 must be <= 1")):
        cfg = tmp_path / f"{name}.toml"
        cfg.write_text(text.replace(old, new))
        assert _refused(str(cfg)).startswith(f"ringfence: bad scenario: {cfg}: {says}")
