"""Build the world's and a robot's logger from their ``--rrd`` / ``--rerun-url`` options.

Without either, the no-op :mod:`core.ports` loggers are returned and ``rerun`` is not even
imported (``--viewer none`` costs nothing).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from core.model.config import Scenario
from core.ports import AgentViz, WorldViz


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``--rrd PATH`` and ``--rerun-url URL`` of ``python -m world`` / ``python -m agent``."""
    p.add_argument("--rrd", default=None,
                   help="save this process's part of the Rerun recording to PATH")
    p.add_argument("--rerun-url", default=None, metavar="URL",
                   help="stream this process's part live to a Rerun gRPC proxy "
                        "(rerun+http://127.0.0.1:PORT/proxy)")


def world_viz(scen: Scenario, run_id: str, *, rrd: str | Path | None,
              url: str | None) -> WorldViz:
    """The world's logger (sends the default blueprint and the recording's properties)."""
    if rrd is None and url is None:
        return WorldViz()
    try:
        from viz.blueprint import send_default_blueprint
        from viz.recording import open_recording
        from viz.world_log import WorldLog

        rec = open_recording(run_id, rrd=rrd, url=url, properties=True)
        if rec is None:
            return WorldViz()
        send_default_blueprint(rec)
        return WorldLog(rec, scen)
    except Exception as err:  # a run never fails for its visualization
        print(f"world: Rerun logging off: {err}", file=sys.stderr)
        return WorldViz()


def agent_viz(scen: Scenario, run_id: str, rid: int, *, rrd: str | Path | None,
              url: str | None) -> AgentViz:
    """Robot ``rid``'s logger."""
    if rrd is None and url is None:
        return AgentViz()
    try:
        from viz.agent_log import AgentLog
        from viz.recording import open_recording

        rec = open_recording(run_id, rrd=rrd, url=url)
        if rec is None:
            return AgentViz()
        return AgentLog(rec, rid, scen.shape.shape, scen.team.robots)
    except Exception as err:
        print(f"agent {rid}: Rerun logging off: {err}", file=sys.stderr)
        return AgentViz()
