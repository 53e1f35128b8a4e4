"""No split brain: only a side that holds a majority of the team may commit improvements, pure.

A partition looks like deaths from both sides (each side sees the other's leases run out,
rewires into a ring of its own and regenerates the token in an epoch of its own), so the
failure detector alone cannot keep two sides from committing two plans. The token holder
therefore commits an improvement (or passes the token to a winner who would) only for a round
whose answers (the bids that reached it, its own included) come from a strict majority of
the *agreed roster*: fresh evidence, from this round, that the holder is on a majority side,
not a belief that the others are alive. Any two majorities of one roster share a robot, and a
robot bids in one epoch at a time, so two sides never both commit on the same roster.

The agreed roster is the team at the start (no roster change is agreed yet): a team that has
truly lost more than half of its robots commits no more improvements and follows its last
committed ``τ``, which reaches the goal (or ends at rest after an e-stop). E-stops are not
gated: braking is always allowed and always safe. A holder without a majority says so
(event ``no_quorum``) and keeps the token to itself: its side follows the last committed
``τ``. docs/protocol.md ("Partitions: no split brain").
"""

from __future__ import annotations

from collections.abc import Collection, Iterable


def majority(roster: Collection[int]) -> int:
    """The least number of robots that is more than half of ``roster``."""
    return len(roster) // 2 + 1


def has_quorum(roster: Collection[int], answered: Iterable[int]) -> bool:
    """Whether the robots that ``answered`` (holder included) are a strict majority of
    ``roster`` (robots outside it do not count)."""
    return len(set(answered) & set(roster)) >= majority(roster)


def sides_that_may_commit(roster: Collection[int], sides: Iterable[Collection[int]]
                          ) -> list[int]:
    """Indices of the ``sides`` (disjoint groups of robots that hear each other) that hold a
    quorum: at most one for disjoint sides."""
    return [i for i, side in enumerate(sides) if has_quorum(roster, side)]
