"""What every process shell of a run shares, below the world and the robot processes: the Zenoh
session configuration for the ``ring`` and ``mesh`` topologies (:mod:`runtime.session`), the
run's options declared once (:mod:`runtime.options`, their flags :mod:`runtime.flags`), the run
manifest the launcher hands them down in (:mod:`runtime.manifest`), scripted faults
(:mod:`runtime.faults`), the one atomic file writer (:mod:`runtime.files`) and diagnostics
(:mod:`runtime.logs`). Imports :mod:`core` only (and ``zenoh``, lazily)."""
