"""The functional core of ringfence: pure, deterministic (seeded), no processes, sockets,
clocks or Rerun. Every process and the in-process simulation are shells over it.

Layers (each imports only those below it; :mod:`tests.test_layers` holds the arrows):

- :mod:`core.model`: the world model both processes share: shapes, geometry, collision,
  plans ``τ(t)``, the scenario, the mission's set-up, the referee's measures;
- :mod:`core.planner`: DIMT, the modified DIMT-RRT and one robot's planning rounds;
- :mod:`core.wire`: the wire format of a distributed run: codec, key expressions, messages;
- :mod:`core.team`: a robot's decision parts: controller, token protocol, ring membership and
  relay, pacing;
- :mod:`core.ports`: the logging ports a process is handed (no-op unless Rerun is on).
"""
