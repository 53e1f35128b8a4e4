"""The robot process: one robot of the team over Zenoh (:mod:`agent.robot` over the ring node
:mod:`agent.net`), started by :mod:`agent.cli`. Imports :mod:`core`, :mod:`net` and :mod:`viz`;
never imported by :mod:`world`.
"""
