"""An in-process ring network, deterministic: the transport of ``ringfence sim``'s robots.

:class:`MemNet` holds one :class:`MemNode` (a :class:`~core.team.transport.Transport`) per
robot. Every message goes through the wire codec as it would over Zenoh (so a robot reads
exactly what it would read from the network), and is delivered at once:

- a relay to every other live robot (``hops``: the live robots on the shorter way round;
  ``via``: the receiver's neighbour on that way), a ``tell`` to that neighbour only;
- a state is the sender's latest, read by its current neighbours at their next poll;
- messages to and from the world wait in queues the caller drains, in order.

A scripted :meth:`MemNet.kill` takes a robot out of the ring: its two neighbours get a
``delete`` rewire and become each other's neighbours. ``MemNet.delay`` (tests) holds a relay
back for a receiver: ``delay(origin, receiver, kind, seq)`` s of the net's clock, so relays may
arrive in any order a test draws (a real ring's timing, injected).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from core.team.ring import neighbours
from core.team.transport import NeighbourState, PollResult, RelayMessage, RewireEvent
from core.wire import codec as wire
from core.wire.codec import DropCounter, Message
from core.wire.messages import PLAN_MAX_BYTES, WORLD

INCARNATION = "memnet"


def _through_wire(kind: str, body: dict[str, Any], sender: int, seq: int) -> Message:
    """What the receiver decodes of ``body`` (a body the codec refuses raises here)."""
    return wire.decode(wire.encode(kind, body, sender=sender, seq=seq),
                       max_bytes=PLAN_MAX_BYTES)


class MemNode:
    """Robot ``me``'s end of the network."""

    def __init__(self, net: MemNet, me: int) -> None:
        self.net, self.me = net, me
        self.roster = list(net.roster)
        self.incarnation = INCARNATION
        self.drops = DropCounter()
        self.inbox = PollResult()
        self.woken = False  # a neighbour published a state since my last poll
        self._nbs: tuple[int | None, int | None] | None = None  # (cached until a kill)
        self._seq = 0
        self._relay_seq = 0

    @property
    def neighbours(self) -> tuple[int | None, int | None]:
        if self._nbs is None:
            self._nbs = neighbours(self.roster, self.me, self.net.alive)
        return self._nbs

    @property
    def prev(self) -> int | None:
        return self.neighbours[0]

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq - 1

    def publish_state(self, body: dict[str, Any]) -> None:
        m = _through_wire("state", body, self.me, self._next_seq())
        nbs = tuple(r for r in dict.fromkeys(self.neighbours) if r is not None)
        self.net.states[self.me] = NeighbourState(self.me, INCARNATION, m.seq, m.body, nbs,
                                                  self.net.time())
        for r in nbs:
            self.net.nodes[r].woken = True

    def relay(self, kind: str, body: dict[str, Any]) -> int:
        seq = self._relay_seq
        m = _through_wire(kind, body, self.me, self._next_seq())
        self._relay_seq += 1
        self.net.sent += 1
        self.net.flood(self.me, seq, kind, m.body)
        return seq

    def tell(self, rid: int, kind: str, body: dict[str, Any]) -> int:
        if rid == self.me or rid not in self.neighbours:
            raise ValueError(f"robot {rid} is not a neighbour of robot {self.me}")
        seq = self._relay_seq
        m = _through_wire(kind, body, self.me, self._next_seq())
        self._relay_seq += 1
        self.net.sent += 1
        self.net.nodes[rid].inbox.relays.append(
            RelayMessage(self.me, INCARNATION, seq, 1, kind, m.body, self.me, rid))
        return seq

    def send_world(self, kind: str, body: dict[str, Any]) -> None:
        self.net.sent += 1
        self.net.to_world.append((self.me, _through_wire(kind, body, self.me,
                                                         self._next_seq())))

    def poll(self, timeout: float = 0.0) -> PollResult:
        """What arrived since the last poll (the caller schedules: nothing is waited for)."""
        self.net.release()
        out, self.inbox = self.inbox, PollResult()
        self.woken = False
        out.states = {r: self.net.states[r] for r in self.neighbours
                      if r is not None and r in self.net.states}
        return out

    def poll_world(self) -> PollResult:
        """Only the world's messages (and the neighbours' states); relays and rewires wait."""
        out = PollResult(world=self.inbox.world)
        self.inbox.world = []
        out.states = {r: self.net.states[r] for r in self.neighbours
                      if r is not None and r in self.net.states}
        return out

    def pending(self) -> bool:
        """Whether anything waits in my inbox (or a neighbour's state is new)."""
        self.net.release()
        box = self.inbox
        return self.woken or bool(box.relays or box.world or box.rewires)

    def gap(self) -> list[int]:
        """Robots strictly between me and my current neighbours: the ring skips them."""
        return [r for r in self.roster if r != self.me and r not in self.net.alive]

    def token_up(self, rid: int) -> bool:
        return rid in self.net.alive

    def hold_losses(self, on: bool) -> None:
        """(The sim rewires after every robot took the tick: :meth:`MemNet.rewire`.)"""

    def ready(self) -> bool:
        return True

    def confirmed(self) -> bool:
        return True

    def link_confirmed(self, rid: int) -> bool:
        return True


class MemNet:
    """The ring of ``roster`` in one process; ``time`` reads the clock events are stamped on."""

    def __init__(self, roster: Sequence[int], time: Any = None) -> None:
        self.roster = list(roster)
        self.alive: set[int] = set(self.roster)
        self.time = time or (lambda: 0.0)
        self.states: dict[int, NeighbourState] = {}
        self.to_world: list[tuple[int, Message]] = []  # (robot, message), in order sent
        self.sent = 0  # relays, tells and messages to the world so far (states not counted)
        self.nodes = {r: MemNode(self, r) for r in self.roster}
        self._old: dict[int, tuple[int | None, int | None]] = {}  # neighbours before kills
        self._dead: list[int] = []  # killed, their neighbours not rewired yet
        self.delay: Callable[[int, int, str, int], float] | None = None  # (tests) see above
        self._held: list[tuple[float, int, RelayMessage]] = []  # (due, receiver, relay)

    def release(self) -> None:
        """The held relays that are due reach their receivers (in the order they fall due)."""
        if not self._held:
            return
        now = self.time()
        due = sorted((h for h in self._held if h[0] <= now + 1e-12), key=lambda h: h[0])
        self._held = [h for h in self._held if h[0] > now + 1e-12]
        for _, r, m in due:
            if r in self.alive:
                self.nodes[r].inbox.relays.append(m)

    def held(self) -> bool:
        """Whether relays are still held back (:attr:`delay`)."""
        return bool(self._held)

    def flood(self, origin: int, seq: int, kind: str, body: dict[str, Any]) -> None:
        """A relay of ``origin`` reaches every other live robot, the nearest first."""
        ring = [r for r in self.roster if r in self.alive or r == origin]
        n, i = len(ring), ring.index(origin)
        order = sorted((min((ring.index(r) - i) % n, (i - ring.index(r)) % n), r)
                       for r in ring if r != origin)
        for hops, r in order:
            ahead = (ring.index(r) - i) % n
            via = ring[(ring.index(r) + (-1 if ahead <= n - ahead else 1)) % n]
            m = RelayMessage(origin, INCARNATION, seq, hops, kind, body, via)
            wait = 0.0 if self.delay is None else self.delay(origin, r, kind, seq)
            if wait > 0:
                self._held.append((self.time() + wait, r, m))
            else:
                self.nodes[r].inbox.relays.append(m)

    def to_robot(self, rid: int, kind: str, body: dict[str, Any], seq: int) -> None:
        """A message of the world for a live robot."""
        if rid in self.alive:
            self.nodes[rid].inbox.world.append(_through_wire(kind, body, WORLD, seq))

    def kill(self, rid: int, *, rewire: bool = True) -> None:
        """Robot ``rid`` is gone: nothing reaches it any more, and its neighbours rewire
        around it at their next poll (``rewire=False``: once :meth:`rewire` is called, as a
        real ring learns of a death some time after it)."""
        if rid not in self.alive:
            return
        self._old = self._old or {r: self.nodes[r].neighbours for r in self.alive}
        self.alive.discard(rid)
        self.states.pop(rid, None)
        self._dead.append(rid)
        if rewire:
            self.rewire()

    def killed(self) -> bool:
        """Whether robots were killed whose neighbours have not rewired yet."""
        return bool(self._dead)

    def rewire(self) -> None:
        """The live robots next to the robots killed since the last call rewire around them."""
        old, dead = self._old, self._dead
        self._old, self._dead = {}, []
        for node in self.nodes.values():
            node._nbs = None
        t = self.time()
        for r in self.roster:
            if r not in self.alive:
                continue
            new = self.nodes[r].neighbours
            if new != old.get(r, new):
                gone = next(x for x in old[r] if x in dead)
                added = tuple(x for x in new if x is not None and x not in old[r])
                self.nodes[r].inbox.rewires.append(
                    RewireEvent("delete", gone, old[r], new, t, t, added))
