"""Ring membership logic, pure (no Zenoh): neighbours on a roster, relay de-duplication and
flooding.

The roster is the list of robot ids in ring order; ``roster[k + 1]`` follows ``roster[k]`` and
the last robot is followed by the first. A robot always counts itself alive.

Survivor cases of :func:`neighbours`:

- 3 or more alive robots: ``prev != next``, both different from me.
- exactly 2 alive (me and ``x``): ``prev == next == x`` (the ring closes through ``x`` on both
  sides).
- only me: ``(None, None)``; there is nobody to talk to.
"""

from __future__ import annotations

from collections import Counter, OrderedDict
from collections.abc import Callable, Collection, Hashable, Iterator, Sequence

AlivePredicate = Callable[[int], bool] | Collection[int]


def check_roster(roster: Sequence[int], me: int) -> None:
    """Raise ValueError unless ``roster`` holds distinct ids and contains ``me``."""
    if len(set(roster)) != len(roster):
        raise ValueError(f"roster has duplicate ids: {list(roster)}")
    if me not in roster:
        raise ValueError(f"robot {me} is not in the roster {list(roster)}")


def walk(roster: Sequence[int], me: int, direction: int) -> Iterator[int]:
    """Ids after ``me`` in ring order (``direction=+1``) or before it (``-1``), me excluded.

    Each other robot is yielded exactly once, nearest first.
    """
    if direction not in (1, -1):
        raise ValueError("direction must be +1 or -1")
    check_roster(roster, me)
    n = len(roster)
    k = roster.index(me)
    for step in range(1, n):
        yield roster[(k + direction * step) % n]


def _as_predicate(alive: AlivePredicate) -> Callable[[int], bool]:
    if callable(alive):
        return alive
    return alive.__contains__


def next_alive(roster: Sequence[int], me: int, direction: int, alive: AlivePredicate) -> int | None:
    """The nearest robot in ``direction`` for which ``alive`` holds, or None.

    ``alive`` is evaluated lazily, nearest candidate first, so it may be an expensive probe.
    """
    is_alive = _as_predicate(alive)
    for rid in walk(roster, me, direction):
        if is_alive(rid):
            return rid
    return None


def neighbours(
    roster: Sequence[int], me: int, alive: AlivePredicate
) -> tuple[int | None, int | None]:
    """``(prev, next)``: the nearest alive robots before and after ``me`` on the ring.

    ``alive`` is a predicate or a collection of alive ids (``me`` needs not be in it).
    See the module docstring for the 2- and 1-survivor cases.
    """
    nxt = next_alive(roster, me, +1, alive)
    if nxt is None:
        return None, None
    prev = next_alive(roster, me, -1, alive)
    return prev, nxt


def on_way(roster: Sequence[int], origin: int, target: int, me: int) -> bool:
    """Whether ``me`` lies on the way of a relay from ``origin`` to ``target``: the shorter arc
    of the roster between them, ``origin`` excluded and ``target`` included (the increasing
    way when both arcs are as long).

    Dead robots on the arc are skipped by the ring's links, so the live robots of the arc
    carry it (a message to a target that is itself dead ends at the gap).
    """
    n = len(roster)
    i, j, k = roster.index(origin), roster.index(target), roster.index(me)
    ahead = (j - i) % n
    if ahead <= n - ahead:
        return 0 < (k - i) % n <= ahead
    return 0 < (i - k) % n <= n - ahead


class RelayDeduper:
    """Remembers which ``(origin, seq)`` pairs were seen, in bounded memory.

    Per origin it keeps a floor (every ``seq < floor`` counts as seen) and the set of seen
    ``seq >= floor``. The floor advances over contiguous seen seqs, and is forced up so that no
    more than ``window`` seqs are tracked: a message more than ``window`` behind the newest from
    the same origin is treated as already seen (dropped as stale). At most ``max_origins``
    origins are tracked; the least recently active is forgotten first.

    Origins are any hashable (a robot id, or ``(robot_id, incarnation)`` so that a restarted
    robot whose seqs restart at 0 is not mistaken for its old self).
    """

    def __init__(self, window: int = 256, max_origins: int = 1024) -> None:
        if window < 1 or max_origins < 1:
            raise ValueError("window and max_origins must be >= 1")
        self.window = window
        self.max_origins = max_origins
        self._origins: OrderedDict[Hashable, _OriginState] = OrderedDict()

    def seen(self, origin: Hashable, seq: int) -> bool:
        """Whether ``(origin, seq)`` counts as already seen (does not record it)."""
        st = self._origins.get(origin)
        return st is not None and (seq < st.floor or seq in st.seen)

    def accept(self, origin: Hashable, seq: int) -> bool:
        """Record ``(origin, seq)``; True if it is new (deliver it), False if a duplicate."""
        if seq < 0:
            raise ValueError("seq must be >= 0")
        st = self._origins.get(origin)
        if st is None:
            st = self._origins[origin] = _OriginState()
            if len(self._origins) > self.max_origins:
                self._origins.popitem(last=False)
        elif seq < st.floor or seq in st.seen:
            return False
        self._origins.move_to_end(origin)
        st.seen.add(seq)
        st.newest = max(st.newest, seq)
        forced = st.newest - self.window + 1
        if forced > st.floor:
            st.floor = forced
            st.seen = {s for s in st.seen if s >= forced}
        while st.floor in st.seen:
            st.seen.remove(st.floor)
            st.floor += 1
        return True

    def floor(self, origin: Hashable) -> int:
        """Every seq below this counts as seen for ``origin`` (0 for an unknown origin)."""
        st = self._origins.get(origin)
        return 0 if st is None else st.floor

    def tracked(self, origin: Hashable) -> int:
        """How many seqs are held in memory for ``origin`` (always < ``window``)."""
        st = self._origins.get(origin)
        return 0 if st is None else len(st.seen)

    def __len__(self) -> int:
        """Number of origins tracked."""
        return len(self._origins)


class RelayFlood:
    """What one robot does with each copy of a flooded relay: deliver it? forward it?

    Each robot publishes what it forwards on its own relay key, which both its neighbours
    hear, so the flood goes both ways round the ring: every robot is at most
    ``bound = ⌊N/2⌋ <= ⌈N/2⌉`` publications from the origin along one of them (``N =
    roster_size``; fewer robots alive only shorten the ring).
    The first copy to arrive is delivered and forwarded (:class:`RelayDeduper`), but under
    load it may be one that went the long way. Forwarded, it is first at the robots behind it
    too, and the short way's copy is then dropped before them as a duplicate. So a duplicate
    is forwarded once more when it came within ``bound`` hops and every copy here so far took
    more: each robot then hears a copy that came the short way, within ``bound`` hops, while
    it still takes the first (fastest) one. This costs a publication only when copies
    overtook each other.

    ``first`` and ``fewest`` count the relays seen here by the hops of their first copy and of
    their fewest-hops copy so far (the newest ``memory`` relays' copies are compared).
    """

    def __init__(self, roster_size: int, memory: int = 1024) -> None:
        if roster_size < 1 or memory < 1:
            raise ValueError("roster_size and memory must be >= 1")
        self.roster_size = roster_size
        self.bound = roster_size // 2
        self.memory = memory
        self.dedup = RelayDeduper()
        self._fewest: OrderedDict[Hashable, int] = OrderedDict()
        self.first: Counter[int] = Counter()
        self.fewest: Counter[int] = Counter()

    def originated(self, origin: Hashable, seq: int) -> None:
        """I published relay ``(origin, seq)`` myself (its copies coming back are duplicates)."""
        self.dedup.accept(origin, seq)
        self._remember((origin, seq), 0)

    def receive(self, origin: Hashable, seq: int, hops: int) -> tuple[bool, bool]:
        """A copy of ``(origin, seq)`` that took ``hops`` publications: ``(deliver, forward)``."""
        key = (origin, seq)
        if self.dedup.accept(origin, seq):
            self._remember(key, hops)
            self.first[hops] += 1
            self.fewest[hops] += 1
            return True, hops < self.roster_size
        best = self._fewest.get(key)
        if best is None or hops >= best:
            return False, False
        self._fewest[key] = hops
        if best > 0:
            self.fewest[best] -= 1
            self.fewest[hops] += 1
        return False, hops <= self.bound < best

    def _remember(self, key: Hashable, hops: int) -> None:
        self._fewest[key] = hops
        if len(self._fewest) > self.memory:
            self._fewest.popitem(last=False)

    def hops(self) -> dict[str, dict[int, int]]:
        """``{"first": {hops: relays}, "fewest": {hops: relays}}`` (JSON-able)."""
        return {"first": {h: n for h, n in sorted(self.first.items()) if n},
                "fewest": {h: n for h, n in sorted(self.fewest.items()) if n}}


class _OriginState:
    """Per-origin dedup state: ``floor``, ``newest`` seq seen and seen seqs ``>= floor``."""

    __slots__ = ("floor", "newest", "seen")

    def __init__(self) -> None:
        self.floor = 0
        self.newest = -1
        self.seen: set[int] = set()
