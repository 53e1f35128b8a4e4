"""Rerun logging of a run: one recording (application ``ringfence``, recording id = the run id)
fed by every process on the ``sim_time`` timeline (the world's mission clock).

Imports nothing of ``agent`` or ``ringfence``, and nothing of ``rerun`` at import time:
:mod:`viz.hooks` (no-op loggers the world and the robots hold when Rerun is off) and
:mod:`viz.viewer` (modes of ``--viewer``) stay cheap; :mod:`viz.recording`,
:mod:`viz.world_log`, :mod:`viz.agent_log` and :mod:`viz.blueprint` import ``rerun``.
"""
