"""The world's roll of the robots: who said hello, who is live, who left (hellos, liveliness
tokens, byes and failures). A robot's own view of its ring is another thing, its membership
(:mod:`core.team.membership`).

Pure state, fed by the world process's loop: a robot joins with its ``hello`` (incarnation,
pid, both ring links confirmed), holds one or more liveliness tokens while its process lives,
and leaves the ring for good when the world signals it, when its last token vanishes, or when
it never said hello.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from core.wire.messages import Hello


@dataclass
class RollEntry:
    """What the world knows of one robot's presence: its line of the roll."""

    rid: int
    inc: str | None = None  # incarnation, from its hello
    pid: int | None = None
    linked: bool = False  # both ring links confirmed
    started: bool = False  # it got ``start``
    live: bool = True  # in the ring (not failed)
    tokens: set[str] = field(default_factory=set)  # its liveliness tokens
    bye: bool = False


class Roll:
    """The roll of the roster's robots; the ring is the live ones in roster order."""

    def __init__(self, roster: list[int]) -> None:
        self.roster = list(roster)
        self.entries = {r: RollEntry(r) for r in self.roster}

    def __getitem__(self, rid: int) -> RollEntry:
        return self.entries[rid]

    def __contains__(self, rid: object) -> bool:
        return rid in self.entries

    def ring(self) -> list[int]:
        """Live robots in ring (roster) order."""
        return [r for r in self.roster if self.entries[r].live]

    def ready(self) -> bool:
        """Every robot said hello with both ring links confirmed."""
        return all(m.inc and m.linked for m in self.entries.values())

    def silent(self) -> list[int]:
        """Robots that never said hello."""
        return [r for r in self.roster if self.entries[r].inc is None]

    def unstarted(self) -> list[int]:
        """Live robots that have not confirmed ``start`` yet."""
        return [r for r in self.ring() if not self.entries[r].started]

    def all_left(self) -> bool:
        """Every live robot that joined has said bye."""
        return all(m.bye for m in self.entries.values() if m.live and m.inc)

    def hello(self, rid: int, h: Hello) -> None:
        m = self.entries[rid]
        m.inc, m.pid, m.linked, m.started = h.inc, h.pid, h.linked, h.started

    def bye(self, rid: int) -> None:
        self.entries[rid].bye = True

    def token(self, rid: int, token: str, gone: bool, *, ending: bool) -> bool:
        """A liveliness token of ``rid`` appeared or vanished; True when that makes it lost (its
        last token vanished while it was live, joined, and the mission not ending)."""
        m = self.entries[rid]
        if not gone:
            m.tokens.add(token)
            return False
        m.tokens.discard(token)
        return not m.tokens and m.live and m.inc is not None and not ending

    def leave(self, rid: int) -> bool:
        """``rid`` leaves the ring; False if it had already left."""
        m = self.entries[rid]
        if not m.live:
            return False
        m.live = False
        return True
