"""A robot's counters: what its decision core did in a run (its report's ``stats``)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from core.wire.events import ROBOT_FAILSAFES


@dataclass
class RobotStats:
    ticks: int = 0
    skipped_ticks: int = 0
    nb_timeouts: int = 0  # neighbours' states a tick went on without (lockstep: a failsafe)
    plans_adopted: int = 0
    plans_late: int = 0
    commits: int = 0
    estops: int = 0
    bids: int = 0  # rounds that ended with an improvement of mine
    rounds: int = 0
    resends: int = 0
    obstacles_sensed: int = 0
    obstacles_learnt: int = 0
    iterations: int = 0
    bundle_timeouts: int = 0  # bids that went on without the rest of their round's bundle
    rejected: Counter[str] = field(default_factory=Counter)  # relays dropped, by kind
    refused: Counter[str] = field(default_factory=Counter)  # receipt checks failed, by why
    unextendable: int = 0  # rounds whose τ the tree could not extend (a PlanError): no bid
    obstacles_forgotten: int = 0  # learnt by relay, then not seen where my sensing covers
    # lockstep: the wall-clock failsafes that fired, by name (FAILSAFES); a healthy team's
    # waits all end by a message or a death, so a run equal to the sim has none
    failsafes: Counter[str] = field(default_factory=Counter)

FAILSAFES = ROBOT_FAILSAFES  # (declared with the event kinds: the reports carry them)
