"""Shared fixtures: ``runner`` starts real runs (see :mod:`runs`) and checks none is left."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from pathlib import Path

import psutil
import pytest

from tests.helpers.runs import Runner


@pytest.fixture
def runner(tmp_path: Path) -> Iterator[Runner]:
    r = Runner(tmp_path)
    try:
        yield r
    finally:
        left = r.leftovers()
        for p in left:  # do not leak them into other tests, but fail this one
            try:
                p.send_signal(signal.SIGCONT)
                p.kill()
            except psutil.Error:
                pass
        assert not left, f"processes of the run left behind: {left}"
        assert not psutil.Process().children(recursive=True)


