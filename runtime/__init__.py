"""What every process shell of a run shares, below the world and the robot processes: the Zenoh
session configuration for the ``ring`` and ``mesh`` topologies (:mod:`runtime.session`).
Imports :mod:`core` only (and ``zenoh``, lazily)."""
