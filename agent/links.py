"""The Zenoh declarations of one ring node: each one recorded, the neighbour links as a port.

:class:`Declarations` makes (and undoes) every declaration of a node and logs it as a
:class:`KeyDeclaration`, which is how the tests check that a robot names only its own keys, its
neighbours' and the world's. :class:`ZenohLinks` is the
:class:`core.team.membership.LinkPort` over a session: a link on neighbour ``n`` is a subscriber
on ``robot/<n>/state`` and ``robot/<n>/relay`` and a liveliness subscriber on ``alive/<n>/*``;
a probe is a liveliness get on that one robot's ``alive/<n>/*``, never on all robots. With
``state_ring`` (the states that wake nobody: realtime) a neighbour's states wait in a Zenoh ring
channel of that many, the newest kept, instead of a Python callback each: the owner takes them
(:meth:`ZenohLinks.take_states`) when it polls, and a flood of them costs it nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import zenoh

from agent.inbox import Inbox, Item
from core.wire.keys import RunKeys


@dataclass(frozen=True, slots=True)
class KeyDeclaration:
    """One declaration or undeclaration made by a node."""

    t: float
    op: str  # "declare" | "undeclare"
    role: str  # "publisher" | "subscriber" | "liveliness_token" | "liveliness_subscriber"
    key: str


Declared = tuple[str, Any, str]  # (role, entity, key)


class Declarations:
    """Declares on ``session`` and records each declaration and undeclaration in :attr:`log`."""

    def __init__(self, session: zenoh.Session, clock: Callable[[], float]) -> None:
        self.session = session
        self.clock = clock
        self.log: list[KeyDeclaration] = []

    def publisher(self, key: str, **options: Any) -> Declared:
        """A publisher on ``key``."""
        return self._made("publisher", self.session.declare_publisher(key, **options), key)

    def subscriber(self, key: str, cb: Callable[[zenoh.Sample], None] | Any) -> Declared:
        """A subscriber on ``key`` (``cb``: a callback or a Zenoh handler)."""
        return self._made("subscriber", self.session.declare_subscriber(key, cb), key)

    def token(self, key: str) -> Declared:
        """A liveliness token on ``key``."""
        return self._made("liveliness_token", self.session.liveliness().declare_token(key), key)

    def liveliness_subscriber(self, key: str, cb: Callable[[zenoh.Sample], None]) -> Declared:
        """A liveliness subscriber on ``key``, with the tokens already there (history)."""
        sub = self.session.liveliness().declare_subscriber(key, cb, history=True)
        return self._made("liveliness_subscriber", sub, key)

    def undeclare(self, declared: Declared) -> None:
        """Undo one declaration (one already gone with the session is not an error)."""
        role, ent, key = declared
        try:
            ent.undeclare()
        except zenoh.ZError:
            pass
        self._record("undeclare", role, key)

    def _made(self, role: str, ent: Any, key: str) -> Declared:
        self._record("declare", role, key)
        return role, ent, key

    def _record(self, op: str, role: str, key: str) -> None:
        self.log.append(KeyDeclaration(self.clock(), op, role, key))


class ZenohLinks:
    """Subscriptions on my neighbours and liveliness probes of one robot at a time."""

    def __init__(self, decl: Declarations, keys: RunKeys, inbox: Inbox, *,
                 probe_timeout_s: float, state_ring: int | None = None) -> None:
        self.decl = decl
        self.keys = keys
        self.inbox = inbox
        self.probe_timeout_s = probe_timeout_s
        self.state_ring = state_ring
        self.queried: list[tuple[float, str]] = []  # (node clock, key) of every probe
        self._held: dict[int, list[Declared]] = {}
        self._rings: dict[int, Any] = {}  # neighbour -> its state subscriber (a ring channel)

    def link(self, rid: int) -> None:
        """Subscribe to ``rid``'s state, relays and tokens (samples go to the inbox, states to
        a ring channel with ``state_ring``)."""
        k, inbox = self.keys, self.inbox
        if self.state_ring is None:
            state = self.decl.subscriber(k.state(rid), inbox.data_callback("state", rid))
        else:
            state = self.decl.subscriber(k.state(rid),
                                         zenoh.handlers.RingChannel(self.state_ring))
            self._rings[rid] = state[1]
        held = [state, self.decl.subscriber(k.relay(rid), inbox.data_callback("relay", rid))]
        held.append(self.decl.liveliness_subscriber(k.alive_any(rid), inbox.alive_callback(rid)))
        self._held[rid] = held

    def unlink(self, rid: int) -> None:
        """Undeclare what :meth:`link` declared."""
        self._rings.pop(rid, None)
        for declared in self._held.pop(rid):
            self.decl.undeclare(declared)

    def take_states(self) -> Iterator[Item]:
        """The states waiting in the ring channels (oldest first, per neighbour), as inbox
        items received now."""
        now = self.decl.clock()
        for rid, sub in list(self._rings.items()):
            while (sample := sub.try_recv()) is not None:
                yield "state", rid, sample.payload.to_bytes(), now

    def probe(self, rid: int) -> set[str]:
        """Incarnations of ``rid`` whose token answers a liveliness get now."""
        key = self.keys.alive_any(rid)
        self.queried.append((self.decl.clock(), key))
        incs: set[str] = set()
        for reply in self.decl.session.liveliness().get(key, timeout=self.probe_timeout_s):
            if reply.ok is not None:
                parsed = self.keys.parse_alive(str(reply.ok.key_expr))
                if parsed is not None and parsed[0] == rid:
                    incs.add(parsed[1])
        return incs
