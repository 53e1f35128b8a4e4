"""Diagnostics of the process shells go through :mod:`logging`, one line each on stderr as
``<logger>: <message>`` (the logger names the program: ``ringfence run``, ``agent 3``,
``world``). The terminal view of a run (:mod:`ringfence.progress`) is not a diagnostic and
stays as it is."""

from __future__ import annotations

import logging
import sys

FORMAT = "%(name)s: %(message)s"


def setup_logging(level: int = logging.INFO) -> None:
    """One stderr handler on the root logger (once; a second call changes nothing)."""
    root = logging.getLogger()
    if any(getattr(h, "_ringfence", False) for h in root.handlers):
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(FORMAT))
    handler._ringfence = True  # type: ignore[attr-defined]
    root.addHandler(handler)
    root.setLevel(level)
