"""An in-process ring network, deterministic: the transport of ``ringfence sim``'s robots.

:class:`MemNet` holds one :class:`MemNode` (a :class:`~core.team.transport.Transport`) per
robot. Every message goes through the wire as it would over Zenoh, in the same envelopes: a
state and a relay are built and read by :mod:`core.wire.relay` (a relay's signed part unsigned,
as in an unsigned run; each robot reads its copies with its own
:class:`~core.wire.relay.RelayReader`, so a bad one is dropped and counted as a ``RingNode``
drops it), the world's to a robot as their kind's struct, the robots' to the world by the
plain codec. Each is delivered at once:

- a relay to every other live robot (``hops``: the live robots on the shorter way round;
  ``via``: the receiver's neighbour on that way, as whose forward it comes), a ``tell`` to
  that neighbour only;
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
from core.team.transport import NeighbourState, PollResult, RewireEvent
from core.wire import codec as wire
from core.wire import relay as ring_wire
from core.wire.codec import DropCounter, Message, WireError
from core.wire.fields import Body, Ctx
from core.wire.messages import PLAN_MAX_BYTES, TO_ROBOT, WORLD
from core.wire.messages import decode as read_world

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
        self.reader = ring_wire.RelayReader(self.roster, me, net.ctx, max_bytes=PLAN_MAX_BYTES)
        self.copies: list[tuple[int, bytes]] = []  # (neighbour it came from, relay envelope)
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

    def publish_state(self, state: Body) -> None:
        """My state, read (once, for both) as my neighbours read it."""
        nbs = tuple(r for r in dict.fromkeys(self.neighbours) if r is not None)
        payload = ring_wire.state_payload(self.me, self._next_seq(), INCARNATION, nbs, state)
        try:
            self.net.states[self.me] = ring_wire.parse_state(self.me, payload,
                                                             self.net.time(), self.net.ctx)
        except WireError as err:  # (dropped by each neighbour, as a RingNode drops it)
            for r in nbs:
                self.net.nodes[r].drops.add(err.reason)
            return
        for r in nbs:
            self.net.nodes[r].woken = True

    def relay(self, body: Body) -> int:
        seq, _, signed = self._signed(body, None)
        self.net.flood(self.me, seq, body.KIND, signed)
        return seq

    def resend(self, r: Any) -> None:
        """Another robot's relay again, as its origin signed it (read as a duplicate by whoever
        has it)."""
        self.net.sent += 1
        self.net.flood(r.origin, r.seq, r.kind, r.signed)

    def tell(self, rid: int, body: Body) -> int:
        if rid == self.me or rid not in self.neighbours:
            raise ValueError(f"robot {rid} is not a neighbour of robot {self.me}")
        seq, env_seq, signed = self._signed(body, rid)
        self.net.nodes[rid].copies.append(
            (self.me, ring_wire.relay_payload(self.me, env_seq, self.me, 0, signed)))
        return seq

    def _signed(self, body: Body, to: int | None) -> tuple[int, int, bytes]:
        """My next relay's seq, its envelope's seq and its signed part (unsigned, as in an
        unsigned run)."""
        seq = self._relay_seq
        signed = ring_wire.signed_part(self.me, INCARNATION, seq, body.KIND, body, to)
        self._relay_seq += 1
        self.net.sent += 1
        return seq, self._next_seq(), signed

    def send_world(self, body: Body) -> None:
        self.net.sent += 1
        self.net.to_world.append((self.me, _through_wire(body.KIND, body.to_body(), self.me,
                                                         self._next_seq())))

    def poll(self, timeout: float = 0.0) -> PollResult:
        """What arrived since the last poll (the caller schedules: nothing is waited for)."""
        self.net.release()
        out, self.inbox = self.inbox, PollResult()
        self.woken = False
        out.relays = self._read()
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
        return self.woken or bool(self.copies or box.world or box.rewires)

    def _read(self) -> list[Any]:
        """The relay copies that came, read as a ``RingNode`` reads them (a bad one dropped and
        counted)."""
        copies, self.copies = self.copies, []
        out = []
        for via, payload in copies:
            try:
                r = self.reader.read(via, payload)
            except WireError as err:
                self.drops.add(err.reason)
                continue
            if r is not None:
                out.append(r)
        return out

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

    def __init__(self, roster: Sequence[int], time: Any = None, ctx: Ctx | None = None) -> None:
        self.roster = list(roster)
        self.ctx = ctx or Ctx(self.roster)  # (what every robot reads its relays with)
        self.alive: set[int] = set(self.roster)
        self.time = time or (lambda: 0.0)
        self.states: dict[int, NeighbourState] = {}
        self.to_world: list[tuple[int, Message]] = []  # (robot, message), in order sent
        self.sent = 0  # relays, tells and messages to the world so far (states not counted)
        self.nodes = {r: MemNode(self, r) for r in self.roster}
        self._old: dict[int, tuple[int | None, int | None]] = {}  # neighbours before kills
        self._dead: list[int] = []  # killed, their neighbours not rewired yet
        self.delay: Callable[[int, int, str, int], float] | None = None  # (tests) see above
        self._held: list[tuple[float, int, tuple[int, bytes]]] = []  # (due, receiver, copy)

    def release(self) -> None:
        """The held relays that are due reach their receivers (in the order they fall due)."""
        if not self._held:
            return
        now = self.time()
        due = sorted((h for h in self._held if h[0] <= now + 1e-12), key=lambda h: h[0])
        self._held = [h for h in self._held if h[0] > now + 1e-12]
        for _, r, copy in due:
            if r in self.alive:
                self.nodes[r].copies.append(copy)

    def held(self) -> bool:
        """Whether relays are still held back (:attr:`delay`)."""
        return bool(self._held)

    def flood(self, origin: int, seq: int, kind: str, signed: bytes) -> None:
        """A relay of ``origin`` (its signed part) reaches every other live robot, the nearest
        first, as forwarded by its neighbour on the shorter way."""
        ring = [r for r in self.roster if r in self.alive or r == origin]
        n, i = len(ring), ring.index(origin)
        order = sorted((min((ring.index(r) - i) % n, (i - ring.index(r)) % n), r)
                       for r in ring if r != origin)
        for hops, r in order:
            ahead = (ring.index(r) - i) % n
            via = ring[(ring.index(r) + (-1 if ahead <= n - ahead else 1)) % n]
            copy = (via, ring_wire.relay_payload(via, 0, origin, hops - 1, signed))
            wait = 0.0 if self.delay is None else self.delay(origin, r, kind, seq)
            if wait > 0:
                self._held.append((self.time() + wait, r, copy))
            else:
                self.nodes[r].copies.append(copy)

    def to_robot(self, rid: int, kind: str, body: dict[str, Any], seq: int) -> None:
        """A message of the world for a live robot, read as a ``RingNode`` reads it (its
        kind's struct: a bad one dropped and counted)."""
        if rid not in self.alive:
            return
        node = self.nodes[rid]
        try:
            m = read_world(wire.encode(kind, body, sender=WORLD, seq=seq), TO_ROBOT, self.ctx,
                           max_bytes=PLAN_MAX_BYTES)
        except WireError as err:
            node.drops.add(err.reason)
            return
        node.inbox.world.append(m)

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
