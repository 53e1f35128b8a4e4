"""A robot's decision parts, each pure and testable without Zenoh: the ring controller
(Eq. 8–10), the token protocol (extended DMA-RRT), the bid convergecast, the plan book, a team
member's rooms (the token's rounds, commits, bids, failures, obstacle hearsay, refusals, relays)
under a thin coordinator (:mod:`core.team.member`), the two clocks, ring membership and relay
flooding, the realtime pacing of a tree; and the robot's
decision loop over them (:mod:`core.team.robot`) behind a transport port, with an in-process
ring (:mod:`core.team.memnet`) for ``ringfence sim``. Imports :mod:`core.model`,
:mod:`core.planner`, :mod:`core.wire`."""
