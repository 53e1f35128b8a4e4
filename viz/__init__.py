"""Rerun logging of a run: one recording (application ``ringfence``, recording id = the run id)
fed by every process on the ``sim_time`` timeline (the world's mission clock).

Imports :mod:`core` only (it implements the ports of :mod:`core.ports`), and nothing of
``rerun`` at import time: :mod:`viz.setup` and :mod:`viz.viewer` (modes of ``--viewer``) stay
cheap; :mod:`viz.recording`,
:mod:`viz.world_log`, :mod:`viz.agent_log` and :mod:`viz.blueprint` import ``rerun``.
"""
