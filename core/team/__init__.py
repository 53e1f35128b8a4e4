"""A robot's decision parts, each pure and testable without Zenoh: the ring controller
(Eq. 8–10), the token protocol (extended DMA-RRT), ring membership and relay flooding, and the
realtime pacing of a tree. Imports :mod:`core.model`, :mod:`core.planner`, :mod:`core.wire`."""
