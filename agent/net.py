"""The Zenoh shell of the ring: configuration and :class:`RingNode`.

A :class:`RingNode` takes an already open ``zenoh.Session`` (open it in the process that uses
it) and talks only to its two current ring neighbours:

- publishes on its own keys: ``robot/<me>/state``, ``robot/<me>/relay``, ``world/from/<me>``,
  plus its liveliness token ``alive/<me>/<incarnation>``;
- subscribes to ``robot/<n>/state``, ``robot/<n>/relay`` and liveliness ``alive/<n>/*`` of its
  two neighbours ``n`` only, and to ``world/to/<me>``. Never a wildcard over robots.

Zenoh callbacks only enqueue; everything is processed in the owner's thread by :meth:`poll`.
When a neighbour's last token goes (DELETE), the node walks the roster to the nearest robot whose
token is alive (a liveliness ``get`` on that one robot's ``alive/<id>/*``), moves its
subscriptions there and records a :class:`RewireEvent`. Both sides of a gap do the same, so they
converge on each other. Every ``maintenance_s`` it also probes the robots inside its gaps, so a
robot that (re)appears there is wired back in (cause ``"rejoin"``), and, if ``missing_grace_s``
is set, drops a neighbour whose token never showed up in that time (cause ``"missing"``).

Team-wide messages (:meth:`RingNode.relay`) are flooded along the ring: each robot re-publishes
on its own relay key what it has not seen, de-duplicated by ``(origin, incarnation, seq)``;
and once more a duplicate that came the short way after a copy that went the long way
(:class:`core.team.ring.RelayFlood`), so that every robot hears a copy within
``⌊N/2⌋ <= ⌈N/2⌉`` hops.
A neighbour that appears after a rewire may have missed relays: ``on_new_neighbour`` is called
for it (anti-entropy is the owner's business).

Readiness: tokens are declared *after* the subscribers, so seeing a neighbour's token means its
subscriptions on my keys were declared before (:meth:`RingNode.wait_ready`). Each state message
lists the sender's current neighbours; :meth:`RingNode.link_confirmed` tells that a neighbour
hears me too.
"""

from __future__ import annotations

import queue
import random
import time
import uuid
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import zenoh

from core.team.ring import RelayFlood, check_roster, neighbours, walk
from core.wire import codec as wire
from core.wire.codec import DropCounter, DropReason, Message, WireError
from core.wire.keys import RunKeys
from runtime.session import zenoh_config as zenoh_config  # re-exported

RELAY_KIND = "relay"
STATE_KIND = "state"

# Relays are rare, must not be lost and are latency-critical: BLOCK instead of the default
# DROP (Zenoh's tx queue holds only 2 batches per priority; DROP discards after waiting 1 ms),
# and express (unbatched). States keep DROP: the newest one supersedes a lost one, and the
# owner's loop never blocks on a slow neighbour. Messages to the world (commands, plan
# reports, events) must not be lost either: the lockstep world waits for them.
_PUB_OPTIONS: dict[str, dict[str, Any]] = {
    "relay": {"congestion_control": zenoh.CongestionControl.BLOCK, "express": True},
    "world": {"congestion_control": zenoh.CongestionControl.BLOCK, "express": True},
}


VERIFY_AFTER_S = (0.05, 0.2)  # re-probe new neighbours this long after a rewire


def new_incarnation() -> str:
    """A fresh incarnation id (a restart under the same robot id gets a new one)."""
    return uuid.uuid4().hex[:12]


@dataclass(frozen=True, slots=True)
class RelayMessage:
    """A team-wide message, delivered once per (origin, incarnation, seq)."""

    origin: int
    incarnation: str
    seq: int
    hops: int  # publications it took to reach me (1 = straight from the origin)
    kind: str
    body: dict[str, Any]
    via: int  # the neighbour it came from
    target: int | None = None  # None: every robot; else that neighbour of the sender only


@dataclass(frozen=True, slots=True)
class NeighbourState:
    """The latest state message of one neighbour."""

    robot: int
    incarnation: str
    seq: int
    body: dict[str, Any]
    neighbours: tuple[int, ...]  # the sender's current neighbours
    received: float  # node clock


@dataclass(frozen=True, slots=True)
class RewireEvent:
    """One change of neighbours."""

    cause: str  # "delete" | "missing" | "rejoin"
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


@dataclass(frozen=True, slots=True)
class KeyDeclaration:
    """One declaration or undeclaration made by a node."""

    t: float
    op: str  # "declare" | "undeclare"
    role: str  # "publisher" | "subscriber" | "liveliness_token" | "liveliness_subscriber"
    key: str


@dataclass(slots=True)
class PollResult:
    """What :meth:`RingNode.poll` hands back."""

    relays: list[RelayMessage] = field(default_factory=list)
    states: dict[int, NeighbourState] = field(default_factory=dict)
    world: list[Message] = field(default_factory=list)
    rewires: list[RewireEvent] = field(default_factory=list)


@dataclass(slots=True)
class _Link:
    """Subscriptions held on one neighbour."""

    robot: int
    subs: list[Any]
    declared_at: float
    alive: set[str] = field(default_factory=set)  # incarnations whose token is up
    seen: set[str] = field(default_factory=set)  # every incarnation ever seen on this link
    ever_alive: bool = False


class RingNode:
    """One robot's ring transport over an open Zenoh session. Use from one thread.

    ``run_id`` scopes every key; ``roster`` is the ring order and ``me`` my id in it;
    ``incarnation`` defaults to a fresh random id. ``max_bytes`` bounds an accepted payload,
    ``max_queue`` the samples waiting for :meth:`poll` (more are dropped as ``queue_full``),
    ``max_batch`` the samples handled per poll. ``probe_timeout_s`` bounds a liveliness get.
    With ``state_wakes`` off, a neighbour's state does not wake a waiting :meth:`poll`: it is
    queued aside and taken at the next poll that something else (a tick, a relay) wakes
    (``realtime``, where nobody waits for a state: two wake-ups fewer per robot per tick).
    ``drop_rate`` drops that fraction of my relay publications (originated or forwarded) at the
    sender, seeded by ``drop_seed``: message-loss injection for the anti-entropy path.
    ``on_new_neighbour(rid)`` is called (in the owner's thread) for every neighbour that
    becomes current after the start, and for a neighbour seen with a new incarnation: both may
    have missed relays.
    """

    def __init__(
        self,
        session: zenoh.Session,
        *,
        run_id: str,
        roster: Sequence[int],
        me: int,
        incarnation: str | None = None,
        max_bytes: int = wire.DEFAULT_MAX_BYTES,
        max_queue: int = 10_000,
        max_batch: int = 1_000,
        probe_timeout_s: float = 0.5,
        maintenance_s: float | None = 1.0,
        missing_grace_s: float | None = None,
        on_new_neighbour: Callable[[int], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        drop_rate: float = 0.0,
        drop_seed: int | None = None,
        state_wakes: bool = True,
    ) -> None:
        check_roster(roster, me)
        self.session = session
        self.keys = RunKeys(run_id)
        self.roster = tuple(roster)
        self.me = me
        self.incarnation = incarnation or new_incarnation()
        self.max_bytes = max_bytes
        self.max_queue = max_queue
        self.max_batch = max_batch
        self.probe_timeout_s = probe_timeout_s
        self.maintenance_s = maintenance_s
        self.missing_grace_s = missing_grace_s
        self.on_new_neighbour = on_new_neighbour
        self.clock = clock
        if not 0.0 <= drop_rate < 1.0:
            raise ValueError(f"drop_rate must be in [0, 1), got {drop_rate}")
        self.drop_rate = drop_rate
        self._drop_rng = random.Random(drop_seed)
        self.injected_drops = 0  # relay publications dropped on purpose (--drop-rate)
        self.drops = DropCounter()
        self.traffic: Counter[str] = Counter()  # samples in/out by key ("rx state", "tx relay")
        self.flood = RelayFlood(len(self.roster))
        self.declared_keys: list[KeyDeclaration] = []
        self.queried_keys: list[tuple[float, str]] = []
        self.rewires: list[RewireEvent] = []
        self.prev: int | None = None
        self.next: int | None = None
        self._links: dict[int, _Link] = {}
        self._states: dict[int, NeighbourState] = {}
        self._q: queue.SimpleQueue[tuple[Any, ...]] = queue.SimpleQueue()
        # states aside (state_wakes off): nobody blocks on this queue, so a put wakes no one
        self._aside: queue.SimpleQueue[tuple[Any, ...]] | None = (
            None if state_wakes else queue.SimpleQueue())
        self._pending = PollResult()
        self._own: list[tuple[str, Any, str]] = []  # (role, entity, key) on my own keys
        self._pubs: dict[str, zenoh.Publisher] = {}
        self._seq = 0
        self._relay_seq = 0
        self._next_maintenance = 0.0
        self._verify: list[float] = []  # times to re-probe the neighbours after a rewire
        # incarnations whose token I saw go: never alive again (a restart is a new incarnation),
        # whatever a lagging router still answers for them
        self._gone: dict[int, set[str]] = {}
        self._started = False
        self._closed = False

    # ----------------------------------------------------------------------------- lifecycle

    def start(self) -> RingNode:
        """Declare publishers, subscribers on the initial neighbours, then the token (last)."""
        if self._started:
            raise RuntimeError("already started")
        self._started = True
        k = self.keys
        for name, key in (
            ("state", k.state(self.me)),
            ("relay", k.relay(self.me)),
            ("world", k.world_from(self.me)),
        ):
            pub = self.session.declare_publisher(key, **_PUB_OPTIONS.get(name, {}))
            self._pubs[name] = pub
            self._own.append(("publisher", pub, key))
            self._record("declare", "publisher", key)
        world_key = k.world_to(self.me)
        sub = self.session.declare_subscriber(world_key, self._data_cb("world", self.me))
        self._own.append(("subscriber", sub, world_key))
        self._record("declare", "subscriber", world_key)
        # Optimistic initial wiring: everyone on the roster is presumed alive.
        self._apply(neighbours(self.roster, self.me, lambda _rid: True), initial=True)
        token_key = k.alive(self.me, self.incarnation)
        token = self.session.liveliness().declare_token(token_key)
        self._own.append(("liveliness_token", token, token_key))
        self._record("declare", "liveliness_token", token_key)
        self._next_maintenance = self.clock() + (self.maintenance_s or 0.0)
        return self

    def close(self) -> None:
        """Undeclare everything this node declared (the session stays open)."""
        if self._closed or not self._started:
            self._closed = True
            return
        self._closed = True
        for rid in list(self._links):
            self._unlink(rid)
        for role, ent, key in reversed(self._own):
            try:
                ent.undeclare()
            except zenoh.ZError:
                pass
            self._record("undeclare", role, key)
        self._own.clear()

    def __enter__(self) -> RingNode:
        return self.start() if not self._started else self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------------------- sending

    def publish_state(self, body: dict[str, Any]) -> None:
        """Publish my per-tick state (read by my two neighbours)."""
        nb = [r for r in dict.fromkeys((self.prev, self.next)) if r is not None]
        self._put("state", STATE_KIND, {"nb": nb, "i": self.incarnation, "b": body})

    def relay(self, kind: str, body: dict[str, Any]) -> int:
        """Originate a team-wide message; returns its relay seq."""
        return self._originate(kind, body, None)

    def tell(self, rid: int, kind: str, body: dict[str, Any]) -> int:
        """A message for my neighbour ``rid`` only, on my relay key: it delivers it, nobody
        forwards it. Returns its relay seq."""
        if rid == self.me or rid not in self._links:
            raise ValueError(f"robot {rid} is not a neighbour of robot {self.me}")
        return self._originate(kind, body, rid)

    def _originate(self, kind: str, body: dict[str, Any], to: int | None) -> int:
        wire.str_field(kind, max_len=wire.MAX_KIND_LEN, name="kind")
        seq = self._relay_seq
        head = {"o": self.me, "i": self.incarnation, "q": seq, "h": 0, "k": kind, "b": body}
        if to is not None:
            head["t"] = to
        self._put("relay", RELAY_KIND, head)  # raises (seq not used) on a bad body
        self._relay_seq += 1
        self.flood.originated((self.me, self.incarnation), seq)
        return seq

    def send_world(self, kind: str, body: dict[str, Any]) -> None:
        """Publish to the world on ``world/from/<me>``."""
        self._put("world", kind, body)

    def _put(self, pub: str, kind: str, body: dict[str, Any]) -> None:
        payload = wire.encode(kind, body, sender=self.me, seq=self._seq)
        self._seq += 1
        if pub == "relay" and self.drop_rate and self._drop_rng.random() < self.drop_rate:
            self.injected_drops += 1  # message-loss injection: lost at the sender
            return
        self.traffic["tx " + pub] += 1
        self._pubs[pub].put(payload)

    # ----------------------------------------------------------------------------- receiving

    def poll(self, timeout: float = 0.0) -> PollResult:
        """Process queued samples (waiting up to ``timeout`` s for the first); forward relays.

        Returns the new relay messages, world messages and rewire events since the last poll,
        and the latest state of each current neighbour.
        """
        self._pump(timeout)
        out, self._pending = self._pending, PollResult()
        out.states = dict(self._states)
        return out

    def wait_ready(self, timeout: float, *, drop_missing: bool = False) -> bool:
        """Wait until the tokens of both current neighbours are seen; True if they are.

        With ``drop_missing``, a neighbour still unseen at the deadline is treated as failed
        and the node rewires around it. Samples received meanwhile are kept for :meth:`poll`.
        """
        deadline = self.clock() + timeout
        while not self.ready():
            left = deadline - self.clock()
            if left <= 0:
                break
            self._pump(min(left, 0.05))
        if not self.ready() and drop_missing:
            for rid in [r for r, ln in self._links.items() if not ln.alive]:
                if rid in self._links:
                    self._lost(rid, self.clock(), cause="missing")
        return self.ready()

    def ready(self) -> bool:
        """Whether every current neighbour's liveliness token has been seen."""
        return all(ln.alive for ln in self._links.values())

    def link_confirmed(self, rid: int) -> bool:
        """Whether neighbour ``rid``'s latest state lists me among its neighbours."""
        st = self._states.get(rid)
        return st is not None and self.me in st.neighbours

    def confirmed(self) -> bool:
        """Both current neighbours have told (via their state) that they are wired to me."""
        return all(self.link_confirmed(r) for r in self._links)

    @property
    def neighbours(self) -> tuple[int | None, int | None]:
        """Current ``(prev, next)``."""
        return self.prev, self.next

    # ----------------------------------------------------------------------------- internals

    def _record(self, op: str, role: str, key: str) -> None:
        self.declared_keys.append(KeyDeclaration(self.clock(), op, role, key))

    def _data_cb(self, tag: str, rid: int) -> Callable[[zenoh.Sample], None]:
        clock = self.clock
        q = self._aside if tag == "state" and self._aside is not None else self._q

        def cb(sample: zenoh.Sample) -> None:
            if q.qsize() >= self.max_queue:
                self.drops.add(DropReason.QUEUE_FULL)
                return
            q.put((tag, rid, sample.payload.to_bytes(), clock()))

        return cb

    def _alive_cb(self, rid: int) -> Callable[[zenoh.Sample], None]:
        q, clock = self._q, self.clock

        def cb(sample: zenoh.Sample) -> None:
            gone = sample.kind == zenoh.SampleKind.DELETE
            q.put(("alive", rid, (str(sample.key_expr), gone), clock()))

        return cb

    def _pump(self, block_s: float) -> None:
        """Drain up to ``max_batch`` queued samples; then deliver relays, fewest hops first.

        Copies of one relay that arrive in the same batch by both ways round the ring are thus
        delivered (and their hop count reported) by the shortest way.
        """
        relays: list[tuple[int, RelayMessage]] = []
        try:
            item = self._q.get(timeout=block_s) if block_s > 0 else self._q.get_nowait()
        except queue.Empty:
            item = None
        if self._aside is not None:  # (before the item that woke me: a tick uses them)
            for _ in range(self.max_batch):
                try:
                    self._handle(self._aside.get_nowait(), relays)
                except queue.Empty:
                    break
        for _ in range(self.max_batch):
            if item is None:
                break
            self._handle(item, relays)
            try:
                item = self._q.get_nowait()
            except queue.Empty:
                item = None
        else:
            if item is not None:
                self._handle(item, relays)
        relays.sort(key=lambda x: x[0])
        for _, msg in relays:
            self._deliver_relay(msg)
        if self._verify and self.clock() >= self._verify[0]:
            self._verify.pop(0)
            self._verify_links()
        if self.maintenance_s is not None and self.clock() >= self._next_maintenance:
            self._next_maintenance = self.clock() + self.maintenance_s
            self._maintain()

    def _handle(self, item: tuple[Any, ...], relays: list[tuple[int, RelayMessage]]) -> None:
        tag, rid, data, t = item
        self.traffic["rx " + tag] += 1
        if tag == "alive":
            self._on_alive(rid, data[0], data[1], t)
            return
        msg = wire.try_decode(data, max_bytes=self.max_bytes, drops=self.drops)
        if msg is None:
            return
        try:
            if tag == "world":
                self._pending.world.append(msg)
            elif tag == "state":
                self._on_state(rid, msg, t)
            else:
                relay = self._parse_relay(rid, msg)
                relays.append((relay.hops, relay))
        except WireError as err:
            self.drops.add(err.reason)

    def _check_sender(self, rid: int, msg: Message, kind: str) -> None:
        if msg.sender != rid:
            raise WireError(DropReason.WRONG_SENDER, f"{msg.sender} on robot {rid}'s key")
        if msg.kind != kind:
            raise WireError(DropReason.UNKNOWN_KIND, msg.kind)

    def _on_state(self, rid: int, msg: Message, t: float) -> None:
        self._check_sender(rid, msg, STATE_KIND)
        nb = wire.require(msg.body, "nb")
        inc = wire.str_field(wire.require(msg.body, "i"), max_len=64, name="incarnation")
        body = wire.require(msg.body, "b")
        if not isinstance(nb, list) or len(nb) > 2 or not all(map(wire.is_int, nb)):
            raise WireError(DropReason.BAD_BODY, "state nb")
        if not isinstance(body, dict):
            raise WireError(DropReason.BAD_BODY, "state body")
        if rid not in self._links:
            return  # late sample from a former neighbour
        old = self._states.get(rid)
        if old is not None and old.incarnation == inc and old.seq >= msg.seq:
            return  # out of order (a restarted robot's seqs start again at 0)
        self._states[rid] = NeighbourState(rid, inc, msg.seq, body, tuple(nb), t)

    def _parse_relay(self, rid: int, msg: Message) -> RelayMessage:
        """Validate a relay envelope from neighbour ``rid``; raises WireError."""
        self._check_sender(rid, msg, RELAY_KIND)
        b = msg.body
        origin = wire.int_field(wire.require(b, "o"), name="origin")
        inc = wire.str_field(wire.require(b, "i"), max_len=64, name="incarnation")
        seq = wire.int_field(wire.require(b, "q"), lo=0, name="relay seq")
        hops = wire.int_field(wire.require(b, "h"), lo=0, hi=len(self.roster), name="hops")
        kind = wire.str_field(wire.require(b, "k"), max_len=wire.MAX_KIND_LEN, name="kind")
        body = wire.require(b, "b")
        target = b.get("t")
        if target is not None and (not wire.is_int(target) or target not in self.roster
                                   or target == origin or origin != rid):
            raise WireError(DropReason.BAD_BODY, "relay target")
        if origin not in self.roster or not isinstance(body, dict):
            raise WireError(DropReason.BAD_BODY, "relay origin/body")
        return RelayMessage(origin, inc, seq, hops + 1, kind, body, rid, target)

    def _deliver_relay(self, r: RelayMessage) -> None:
        """Deliver and forward a relay the first time it is seen, forward a duplicate that came
        the short way (:class:`core.team.ring.RelayFlood`); one told to a neighbour is delivered by
        that one only, never forwarded."""
        if r.target is not None and r.target != self.me:
            self.traffic["rx relay for another"] += 1  # (my neighbour's other neighbour's)
            return
        deliver, forward = self.flood.receive((r.origin, r.incarnation), r.seq, r.hops)
        if deliver:
            self.traffic["rx relay " + r.kind] += 1
            self._pending.relays.append(r)
        else:
            self.traffic["rx relay seen"] += 1
            if forward:
                self.traffic["tx relay shorter"] += 1  # (RelayFlood: the short way's copy)
        if forward and r.target is None:
            self._forward(r)

    def _forward(self, r: RelayMessage) -> None:
        fwd = {"o": r.origin, "i": r.incarnation, "q": r.seq, "h": r.hops, "k": r.kind,
               "b": r.body}
        self._put("relay", RELAY_KIND, fwd)

    def _on_alive(self, rid: int, key: str, gone: bool, t: float) -> None:
        parsed = self.keys.parse_alive(key)
        link = self._links.get(rid)
        if parsed is None or parsed[0] != rid or link is None:
            return
        inc = parsed[1]
        if gone:
            self._gone.setdefault(rid, set()).add(inc)
            link.alive.discard(inc)
            if not link.alive and link.ever_alive:
                self._lost(rid, t, cause="delete")
            return
        if inc in self._gone.get(rid, ()):
            return  # (a stale copy of a token that went)
        restarted = bool(link.seen) and inc not in link.seen
        link.alive.add(inc)
        link.seen.add(inc)
        link.ever_alive = True
        if restarted and self.on_new_neighbour is not None:
            self.on_new_neighbour(rid)  # same id, new incarnation: it may have missed relays

    def _probe(self, rid: int) -> set[str]:
        """Incarnations of ``rid`` whose token is alive, by a liveliness get on that robot;
        not those I saw go (in the ``ring`` topology a router that has not yet heard of a
        death may still answer for the dead robot's token: seen here, two robots wired back to
        a robot SIGKILLed 6 s before, and the survivors' spacing never recovered)."""
        key = self.keys.alive_any(rid)
        self.queried_keys.append((self.clock(), key))
        incs: set[str] = set()
        for reply in self.session.liveliness().get(key, timeout=self.probe_timeout_s):
            if reply.ok is not None:
                parsed = self.keys.parse_alive(str(reply.ok.key_expr))
                if parsed is not None and parsed[0] == rid:
                    incs.add(parsed[1])
        return incs - self._gone.get(rid, set())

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

    def _lost(self, rid: int, seen_at: float, *, cause: str) -> None:
        """Neighbour ``rid`` is gone: rewire around it."""
        link = self._links.get(rid)
        if link is not None:
            link.alive.clear()
        self._rewire(rid, seen_at, cause, exclude=rid)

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
        self._pending.rewires.append(event)
        if self.on_new_neighbour is not None:
            for r in event.added:
                if r in self._links:
                    self.on_new_neighbour(r)

    def _apply(self, new: tuple[int | None, int | None], *, initial: bool = False) -> list[int]:
        """Subscribe to the neighbours in ``new``, unsubscribe the others; returns added ids."""
        want = [r for r in dict.fromkeys(new) if r is not None]
        for rid in [r for r in self._links if r not in want]:
            self._unlink(rid)
        added = []
        for rid in want:
            if rid in self._links:
                continue
            self._link(rid)
            added.append(rid)
            if not initial:
                # The subscriber is declared before this get, so a token vanishing from now
                # on shows up as a DELETE; one gone already is caught here.
                link = self._links[rid]
                link.alive |= self._probe(rid)
                link.seen |= link.alive
                link.ever_alive = bool(link.alive)
        self.prev, self.next = new
        return added

    def _link(self, rid: int) -> None:
        k = self.keys
        subs = []
        for tag, key in (("state", k.state(rid)), ("relay", k.relay(rid))):
            subs.append(self.session.declare_subscriber(key, self._data_cb(tag, rid)))
            self._record("declare", "subscriber", key)
        alive_key = k.alive_any(rid)
        subs.append(
            self.session.liveliness().declare_subscriber(alive_key, self._alive_cb(rid),
                                                         history=True)
        )
        self._record("declare", "liveliness_subscriber", alive_key)
        self._links[rid] = _Link(rid, subs, self.clock())

    def _unlink(self, rid: int) -> None:
        link = self._links.pop(rid)
        self._states.pop(rid, None)
        roles = ("subscriber", "subscriber", "liveliness_subscriber")
        for role, sub in zip(roles, link.subs, strict=True):
            key = str(sub.key_expr)
            try:
                sub.undeclare()
            except zenoh.ZError:
                pass
            self._record("undeclare", role, key)

    def _verify_links(self) -> None:
        """Re-probe the current neighbours; one whose token is gone is lost (cause 'vanished')."""
        for rid in [r for r in dict.fromkeys((self.prev, self.next)) if r is not None]:
            if rid in self._links and not self._probe(rid):
                self._lost(rid, self.clock(), cause="vanished")
                return

    def _maintain(self) -> None:
        """Periodic: drop never-seen neighbours, and wire in robots that appeared in my gaps."""
        now = self.clock()
        if self.missing_grace_s is not None:
            for rid, link in list(self._links.items()):
                if not link.ever_alive and now - link.declared_at > self.missing_grace_s:
                    if rid in self._links:
                        self._lost(rid, now, cause="missing")
        for rid in self._gap():
            if self._probe(rid):
                self._rewire(rid, now, "rejoin")
                return

    def gap(self) -> list[int]:
        """Robots strictly between me and my current neighbours: the ring skips them."""
        return self._gap()

    def _gap(self) -> list[int]:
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
