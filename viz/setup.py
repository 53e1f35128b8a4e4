"""Build the world's and a robot's logger from their ``--rrd`` / ``--rerun-url`` options.

Without either, the no-op :mod:`core.ports` loggers are returned and ``rerun`` is not even
imported (``--viewer none`` costs nothing).
"""

from __future__ import annotations

import logging
from pathlib import Path

from core.model.config import Scenario
from core.ports import AgentViz, WorldViz

log = logging.getLogger(__name__)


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
        log.warning("world: Rerun logging off: %s", err)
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
        log.warning("agent %s: Rerun logging off: %s", rid, err)
        return AgentViz()
