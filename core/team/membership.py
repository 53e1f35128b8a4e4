"""Who my two ring neighbours are, and when to change them: the ring's membership, pure.

A :class:`Membership` decides; a :class:`LinkPort` does (subscribe, unsubscribe, probe a robot's
liveliness tokens), so the walk and the rewiring run here without Zenoh. The rules are in
docs/protocol.md ("Failures and rewiring").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from core.team.ring import check_roster, neighbours, walk
from core.wire.fields import seq_step_ok
from core.wire.relay import NeighbourState

VERIFY_AFTER_S = (0.05, 0.2)  # re-probe new neighbours this long after a rewire


@dataclass(frozen=True, slots=True)
class RewireEvent:
    """One change of neighbours."""

    cause: str  # "delete" | "missing" | "rejoin" | "vanished"
    robot: int  # the failed (or missing, or reappeared) robot
    old: tuple[int | None, int | None]
    new: tuple[int | None, int | None]
    seen_at: float  # node clock: DELETE received (or condition detected)
    done_at: float  # node clock: new subscribers declared
    added: tuple[int, ...]  # neighbours newly subscribed to

    @property
    def latency(self) -> float:
        """Seconds from detection to the new subscribers being declared."""
        return self.done_at - self.seen_at


class LinkPort(Protocol):
    """What membership asks of the transport."""

    def link(self, rid: int) -> None:
        """Subscribe to robot ``rid``'s state, relays and liveliness tokens."""

    def unlink(self, rid: int) -> None:
        """Undo :meth:`link`."""

    def probe(self, rid: int) -> set[str]:
        """Incarnations of ``rid`` whose liveliness token answers now."""
        ...


@dataclass(slots=True)
class _Link:
    """What I know of one current neighbour's liveliness."""

    declared_at: float
    alive: set[str] = field(default_factory=set)  # incarnations whose token is up
    seen: set[str] = field(default_factory=set)  # every incarnation ever seen on this link
    ever_alive: bool = False


class Membership:
    """The ring neighbourhood of robot ``me``: current ``prev``/``next``, their liveliness and
    latest states, the rewires so far. Use from one thread; ``clock`` is the node's."""

    def __init__(
        self,
        roster: Sequence[int],
        me: int,
        port: LinkPort,
        *,
        clock: Callable[[], float],
        maintenance_s: float | None = 1.0,
        missing_grace_s: float | None = None,
        on_new_neighbour: Callable[[int], None] | None = None,
    ) -> None:
        check_roster(roster, me)
        self.roster = tuple(roster)
        self.me = me
        self.port = port
        self.clock = clock
        self.maintenance_s = maintenance_s
        self.missing_grace_s = missing_grace_s
        self.on_new_neighbour = on_new_neighbour
        self.prev: int | None = None
        self.next: int | None = None
        self.rewires: list[RewireEvent] = []
        self.states: dict[int, NeighbourState] = {}
        self._new_rewires: list[RewireEvent] = []
        self._links: dict[int, _Link] = {}
        self._gone: dict[int, set[str]] = {}
        self._verify: list[float] = []  # times to re-probe the neighbours after a rewire
        self._next_maintenance = 0.0
        self.implausible = 0  # states refused: their seq jumped further than any sender sends
        self._holding = False  # (lockstep, between ticks: see hold)
        self._held: list[tuple[int, str, float]] = []  # DELETEs seen while holding

    # ------------------------------------------------------------------------------ queries

    @property
    def neighbours(self) -> tuple[int | None, int | None]:
        """Current ``(prev, next)``."""
        return self.prev, self.next

    def linked(self, rid: int) -> bool:
        """Whether I hold links on ``rid`` (a current neighbour)."""
        return rid in self._links

    def ready(self) -> bool:
        """Whether every current neighbour's liveliness token has been seen."""
        return all(ln.alive for ln in self._links.values())

    def link_confirmed(self, rid: int) -> bool:
        """Whether neighbour ``rid``'s latest state lists me among its neighbours."""
        st = self.states.get(rid)
        return st is not None and self.me in st.neighbours

    def confirmed(self) -> bool:
        """Both current neighbours have told (via their state) that they are wired to me."""
        return all(self.link_confirmed(r) for r in self._links)

    def gap(self) -> list[int]:
        """Robots strictly between me and my current neighbours (all others if I am alone)."""
        if self.next is None:
            return list(walk(self.roster, self.me, +1))
        gap: list[int] = []
        for direction, nbr in ((+1, self.next), (-1, self.prev)):
            for rid in walk(self.roster, self.me, direction):
                if rid == nbr:
                    break
                if rid not in gap:
                    gap.append(rid)
        return gap

    def take_rewires(self) -> list[RewireEvent]:
        """The rewires since the last call."""
        out, self._new_rewires = self._new_rewires, []
        return out

    # ------------------------------------------------------------------------------ events

    def start(self) -> None:
        """Optimistic initial wiring: everyone on the roster is presumed alive."""
        self._apply(neighbours(self.roster, self.me, lambda _rid: True), initial=True)

    def start_maintenance(self) -> None:
        """The periodic checks start one period from now."""
        self._next_maintenance = self.clock() + (self.maintenance_s or 0.0)

    def close(self) -> None:
        """Drop every link."""
        for rid in list(self._links):
            self._unlink(rid)

    def on_state(self, st: NeighbourState) -> None:
        """Keep ``st`` as its sender's latest state, unless the sender is no neighbour (a late
        sample from a former one) or it is older than the one I hold."""
        if st.robot not in self._links:
            return
        old = self.states.get(st.robot)
        if old is not None and old.incarnation == st.incarnation:
            if old.seq >= st.seq:
                return  # out of order (a restarted robot's seqs start again at 0)
            if not seq_step_ok(st.seq - old.seq, st.received - old.received):
                self.implausible += 1  # (it would hide every real state after it)
                return
        self.states[st.robot] = st

    def hold(self, on: bool) -> None:
        """Hold (``on``) the DELETEs of neighbours' tokens until released (``on`` False: the
        held ones are applied now, in order).

        Lockstep: the world kills a robot between ticks ``k - 1`` and ``k`` and then sends tick
        ``k``; whether a neighbour sees the death or the tick first is a race. Held between
        ticks and released once tick ``k`` is taken, the death always takes effect after it
        (as in the in-process sim): the tick's round end and bids go out on the old ring."""
        self._holding = on
        if not on:
            held, self._held = self._held, []
            for rid, inc, t in held:
                self.on_token(rid, inc, True, t)

    def on_token(self, rid: int, inc: str, gone: bool, t: float) -> None:
        """Liveliness token ``inc`` of neighbour ``rid`` appeared (or went, at ``t``)."""
        link = self._links.get(rid)
        if link is None:
            return
        if gone and self._holding:
            self._held.append((rid, inc, t))
            return
        if gone:
            self._gone.setdefault(rid, set()).add(inc)
            link.alive.discard(inc)
            if not link.alive and link.ever_alive:
                self.lost(rid, t, cause="delete")
            return
        if inc in self._gone.get(rid, ()):
            return  # (a stale copy of a token that went)
        restarted = bool(link.seen) and inc not in link.seen
        link.alive.add(inc)
        link.seen.add(inc)
        link.ever_alive = True
        if restarted and self.on_new_neighbour is not None:
            self.on_new_neighbour(rid)  # same id, new incarnation: it may have missed relays

    def drop_unseen(self) -> None:
        """Treat every neighbour whose token is not seen as failed (cause ``"missing"``)."""
        for rid in [r for r, ln in self._links.items() if not ln.alive]:
            if rid in self._links:
                self.lost(rid, self.clock(), cause="missing")

    def lost(self, rid: int, seen_at: float, *, cause: str) -> None:
        """Neighbour ``rid`` is gone: rewire around it."""
        link = self._links.get(rid)
        if link is not None:
            link.alive.clear()
        self._rewire(rid, seen_at, cause, exclude=rid)

    def housekeep(self) -> None:
        """Run the re-probe after a rewire and the periodic maintenance when they are due."""
        if self._verify and self.clock() >= self._verify[0]:
            self._verify.pop(0)
            self._verify_links()
        if self.maintenance_s is not None and self.clock() >= self._next_maintenance:
            self._next_maintenance = self.clock() + self.maintenance_s
            self.maintain()

    def maintain(self) -> None:
        """Drop never-seen neighbours, and wire in robots that appeared in my gaps."""
        now = self.clock()
        if self.missing_grace_s is not None:
            for rid, link in list(self._links.items()):
                if not link.ever_alive and now - link.declared_at > self.missing_grace_s:
                    if rid in self._links:
                        self.lost(rid, now, cause="missing")
        for rid in self.gap():
            if self._probe(rid):
                self._rewire(rid, now, "rejoin")
                return

    # ------------------------------------------------------------------------------ internals

    def probe(self, rid: int) -> set[str]:
        """Incarnations of ``rid`` whose token answers now, not those I saw go."""
        return self._probe(rid)

    def _probe(self, rid: int) -> set[str]:
        """Incarnations of ``rid`` whose token answers, not those I saw go (a router that has
        not heard of a death yet may still answer for it: docs/measured.md, "Failures")."""
        return self.port.probe(rid) - self._gone.get(rid, set())

    def _is_alive(self, rid: int) -> bool:
        link = self._links.get(rid)
        if link is not None and link.alive:
            return True
        incs = self._probe(rid)
        if link is not None and incs:
            link.alive |= incs
            link.seen |= incs
            link.ever_alive = True
        return bool(incs)

    def _rewire(self, rid: int, seen_at: float, cause: str, exclude: int | None = None) -> None:
        old = (self.prev, self.next)
        added: list[int] = []
        excluded = {exclude} if exclude is not None else set()
        for _ in range(len(self.roster) + 1):  # converge: a new neighbour may vanish meanwhile
            new = neighbours(self.roster, self.me,
                             lambda r: r not in excluded and self._is_alive(r))
            added += self._apply(new)
            vanished = [r for r in self._links if not self._links[r].alive]
            if not vanished:
                break
            excluded.update(vanished)
        event = RewireEvent(cause, rid, old, (self.prev, self.next), seen_at, self.clock(),
                            tuple(dict.fromkeys(added)))
        if added:  # a neighbour that died while I wired to it may leave no DELETE for me
            now = self.clock()
            self._verify = sorted(self._verify + [now + d for d in VERIFY_AFTER_S])
        self.rewires.append(event)
        self._new_rewires.append(event)
        if self.on_new_neighbour is not None:
            for r in event.added:
                if r in self._links:
                    self.on_new_neighbour(r)

    def _apply(self, new: tuple[int | None, int | None], *, initial: bool = False) -> list[int]:
        """Link the neighbours in ``new``, unlink the others; returns added ids."""
        want = [r for r in dict.fromkeys(new) if r is not None]
        for rid in [r for r in self._links if r not in want]:
            self._unlink(rid)
        added = []
        for rid in want:
            if rid in self._links:
                continue
            self.port.link(rid)
            link = self._links[rid] = _Link(self.clock())
            added.append(rid)
            if not initial:
                # The link is made before this probe, so a token vanishing from now on shows
                # up as a DELETE; one gone already is caught here.
                link.alive |= self._probe(rid)
                link.seen |= link.alive
                link.ever_alive = bool(link.alive)
        self.prev, self.next = new
        return added

    def _unlink(self, rid: int) -> None:
        del self._links[rid]
        self.states.pop(rid, None)
        self.port.unlink(rid)

    def _verify_links(self) -> None:
        """Re-probe the current neighbours; one whose token is gone is lost (cause 'vanished')."""
        for rid in [r for r in dict.fromkeys((self.prev, self.next)) if r is not None]:
            if rid in self._links and not self._probe(rid):
                self.lost(rid, self.clock(), cause="vanished")
                return
