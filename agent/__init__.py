"""The robot process: one robot of the team over Zenoh (:mod:`agent.robot`, the shell of the
decision core :mod:`core.team.robot`, over the ring node
:mod:`agent.net`, a Zenoh shell with :mod:`agent.inbox` and :mod:`agent.links`), started by
:mod:`agent.cli`. Imports :mod:`core`, :mod:`runtime` and :mod:`viz`;
never imported by :mod:`world`.
"""
