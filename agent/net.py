"""The Zenoh shell of the ring: :class:`RingNode`, one robot's transport to its two neighbours.

A :class:`RingNode` takes an already open ``zenoh.Session`` (open it in the process that uses
it) and talks only to its two current ring neighbours:

- publishes on its own keys: ``robot/<me>/state``, ``robot/<me>/relay``, ``world/from/<me>``,
  plus its liveliness token ``alive/<me>/<incarnation>``;
- subscribes to ``robot/<n>/state``, ``robot/<n>/relay`` and liveliness ``alive/<n>/*`` of its
  two neighbours ``n`` only, and to ``world/to/<me>``. Never a wildcard over robots.

Zenoh callbacks only enqueue (:mod:`agent.inbox`); everything is processed in the owner's thread
by :meth:`RingNode.poll` (its receive path: :mod:`agent.receive`). Who the neighbours are, and
the rewiring when one fails or a robot (re)appears in a gap, is
:class:`core.team.membership.Membership`'s decision over the links of :mod:`agent.links`; the
state and relay envelopes are :mod:`core.wire.relay`'s, built and read there, and the core
hands the node message structs and gets them back.

Team-wide messages (:meth:`RingNode.relay`) are flooded along the ring
(:class:`core.team.ring.RelayFlood`); readiness and link confirmation are as told in
docs/protocol.md ("Keys", "The relay").
"""

from __future__ import annotations

import random
import time
import uuid
from collections import Counter
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import msgspec
import zenoh

from agent.inbox import Inbox, Rate
from agent.links import Declarations, Declared, KeyDeclaration, ZenohLinks
from agent.receive import Receiving
from core.team.membership import VERIFY_AFTER_S, Membership, RewireEvent
from core.team.ring import RelayFlood, check_roster
from core.team.transport import PollResult  # (what a poll hands back: the robot's port)
from core.wire import codec as wire
from core.wire import relay as ring_wire
from core.wire.budget import CpuBudget
from core.wire.codec import DropCounter
from core.wire.fields import Body, Ctx
from core.wire.keys import RunKeys
from core.wire.messages import RELAYS, ObstaclesMsg
from core.wire.messages import pack_body as msg_bytes
from core.wire.relay import (
    RELAY_KIND,
    STATE_KIND,
    NeighbourState,
    RelayMessage,
    RelayReader,
)
from runtime.session import zenoh_config as zenoh_config  # re-exported

if TYPE_CHECKING:
    from collections.abc import Mapping

    from runtime.attestation import Attestations
    from runtime.signing import RelaySeal

__all__ = [
    "RELAY_KIND", "STATE_KIND", "VERIFY_AFTER_S", "KeyDeclaration", "NeighbourState",
    "PollResult", "RelayMessage", "RewireEvent", "RingNode", "new_incarnation", "zenoh_config",
]

# Relays are rare, must not be lost and are latency-critical: BLOCK instead of the default
# DROP (Zenoh's tx queue holds only 2 batches per priority; DROP discards after waiting 1 ms),
# and express (unbatched). States keep DROP: the newest one supersedes a lost one, and the
# owner's loop never blocks on a slow neighbour. Messages to the world (commands, plan
# reports, events) must not be lost either: the lockstep world waits for them.
_PUB_OPTIONS: dict[str, dict[str, Any]] = {
    "relay": {"congestion_control": zenoh.CongestionControl.BLOCK, "express": True},
    "world": {"congestion_control": zenoh.CongestionControl.BLOCK, "express": True},
}


STATE_RING = 4  # a neighbour's states kept (the newest) while nobody waits for them


def new_incarnation() -> str:
    """A fresh incarnation id (a restart under the same robot id gets a new one)."""
    return uuid.uuid4().hex[:12]


class RingNode(Receiving):
    """One robot's ring transport over an open Zenoh session. Use from one thread.

    ``run_id`` scopes every key; ``roster`` is the ring order and ``me`` my id in it;
    ``incarnation`` defaults to a fresh random id. ``max_bytes`` bounds an accepted payload,
    ``max_queue`` the samples of each traffic class waiting for :meth:`poll` (more are dropped
    as ``queue_full``),
    ``max_batch`` the samples handled per poll. ``probe_timeout_s`` bounds a liveliness get.
    Every ``maintenance_s`` the node probes the robots inside its gaps (a robot that (re)appears
    there is wired back in), and with ``missing_grace_s`` drops a neighbour whose token never
    showed up in that time.
    With ``state_wakes`` off, a neighbour's state does not wake a waiting :meth:`poll`: it
    waits in a Zenoh ring channel (the newest :data:`STATE_RING`, no Python callback, no
    rate bucket needed: a flood only overwrites it) and is taken at the next poll that
    something else (a tick, a relay) wakes (``realtime``, where nobody waits for a state: two
    wake-ups and two callbacks fewer per robot per tick).
    ``drop_rate`` drops that fraction of my relay publications (originated or forwarded) at the
    sender, seeded by ``drop_seed``: message-loss injection for the anti-entropy path.
    ``on_new_neighbour(rid)`` is called (in the owner's thread) for every neighbour that
    becomes current after the start, and for a neighbour seen with a new incarnation: both may
    have missed relays.
    ``seal`` (:class:`runtime.signing.RelaySeal`; None: an unsigned run) signs my relays and
    checks every relay's origin signature; every relay's body is read as its kind's struct of
    ``relays`` (default :data:`core.wire.messages.RELAYS`) and every state's as a
    :class:`~core.wire.team_msgs.State`, with ``ctx`` (default: the roster, no plan limits).
    All of it happens once per relay (:class:`core.wire.relay.RelayReader`), before it is
    delivered or forwarded: a forged or invalid relay stops at the first honest robot, dropped,
    counted and logged once per sender and reason. ``rates`` (:func:`agent.inbox.sender_rates`)
    limit each sender per traffic class. ``attest`` (:class:`runtime.attestation.Attestations`,
    with ``ctx``; None: not checked) keeps the world's attestation of each obstacle its ticks
    show me, puts them in every ``O_new`` I originate, and drops an ``O_new`` without the
    world's valid attestation of each of its obstacles (``bad_attestation``).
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
        seal: RelaySeal | None = None,
        ctx: Ctx | None = None,
        rates: dict[str, Rate] | None = None,
        attest: Attestations | None = None,
        relays: Mapping[str, type[Body]] = RELAYS,
    ) -> None:
        check_roster(roster, me)
        if not 0.0 <= drop_rate < 1.0:
            raise ValueError(f"drop_rate must be in [0, 1), got {drop_rate}")
        self.session = session
        self.keys = RunKeys(run_id)
        self.roster = tuple(roster)
        self.me = me
        self.incarnation = incarnation or new_incarnation()
        self.max_bytes = max_bytes
        self.max_batch = max_batch
        self.on_new_neighbour = on_new_neighbour
        self.clock = clock  # (the inbox, the links and the membership hold their own settings)
        self.drop_rate = drop_rate
        self._drop_rng = random.Random(drop_seed)
        self.injected_drops = 0  # relay publications dropped on purpose (--drop-rate)
        self.drops = DropCounter()
        self.seal = seal
        self.ctx = ctx or Ctx(self.roster)
        self.attest = attest
        self.reader = RelayReader(self.roster, me, self.ctx, table=relays, max_bytes=max_bytes,
                                  check=None if seal is None else seal.check,
                                  vet=self._vet, budget=CpuBudget(time.monotonic,
                                                                  time.thread_time))
        self._logged: set[tuple[int, str]] = set()  # (sender, reason) already logged
        self.traffic: Counter[str] = Counter()  # samples in/out by key ("rx state", "tx relay")
        self.flood = RelayFlood(len(self.roster))
        self._decl = Declarations(session, clock)
        kinds = frozenset(relays)
        self._inbox = Inbox(max_queue=max_queue, drops=self.drops, clock=clock,
                            states_aside=not state_wakes, rates=rates, bucket_of={
                                "relay": lambda data: ring_wire.peek_kind(
                                    data, kinds, max_bytes=self.max_bytes)})
        self._links = ZenohLinks(self._decl, self.keys, self._inbox,
                                 probe_timeout_s=probe_timeout_s,
                                 state_ring=None if state_wakes else STATE_RING)
        if not state_wakes:
            self._inbox.more_states = self._links.take_states
        self.membership = Membership(
            self.roster, me, self._links, clock=clock, maintenance_s=maintenance_s,
            missing_grace_s=missing_grace_s, on_new_neighbour=self._new_neighbour)
        self._pending = PollResult()
        self._own: list[Declared] = []  # on my own keys
        self._pubs: dict[str, zenoh.Publisher] = {}
        self._seq = 0
        self._relay_seq = 0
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
            declared = self._decl.publisher(key, **_PUB_OPTIONS.get(name, {}))
            self._pubs[name] = declared[1]
            self._own.append(declared)
        world_key = k.world_to(self.me)
        self._own.append(self._decl.subscriber(world_key,
                                               self._inbox.data_callback("world", self.me)))
        self.membership.start()
        self._own.append(self._decl.token(k.alive(self.me, self.incarnation)))
        self.membership.start_maintenance()
        return self

    def close(self) -> None:
        """Undeclare everything this node declared (the session stays open)."""
        if self._closed or not self._started:
            self._closed = True
            return
        self._closed = True
        self.membership.close()
        for declared in reversed(self._own):
            self._decl.undeclare(declared)
        self._own.clear()

    def __enter__(self) -> RingNode:
        return self.start() if not self._started else self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------------------- sending

    def publish_state(self, state: Body) -> None:
        """Publish my per-tick state (read by my two neighbours)."""
        self._send("state", ring_wire.state_payload(self.me, self._next_seq(), self.incarnation,
                                                    (self.prev, self.next), state))

    def relay(self, body: Body) -> int:
        """Originate a team-wide message; returns its relay seq."""
        return self._originate(body, None)

    def resend(self, r: RelayMessage) -> None:
        """Another robot's relay again, its signed part and signature as they came (only a
        plan's author relays it under its id): a duplicate to whoever has it."""
        if r.target is None:
            self._send("relay", ring_wire.forward_payload(r, self.me, self._next_seq()))

    def tell(self, rid: int, body: Body) -> int:
        """A message for my neighbour ``rid`` only, on my relay key: it delivers it, nobody
        forwards it. Returns its relay seq."""
        if rid == self.me or not self.membership.linked(rid):
            raise ValueError(f"robot {rid} is not a neighbour of robot {self.me}")
        return self._originate(body, rid)

    def _originate(self, body: Body, to: int | None) -> int:
        seq = self._relay_seq
        if isinstance(body, ObstaclesMsg) and self.attest is not None:  # (the core never
            body = msgspec.structs.replace(body, att=self.attest.of(body.obs))  # sets them)
        signed = ring_wire.signed_part(self.me, self.incarnation, seq, body.KIND, body, to)
        sig = None if self.seal is None else self.seal.sign(signed)
        self._send("relay", ring_wire.relay_payload(self.me, self._next_seq(), self.me, 0,
                                                    signed, sig))
        self._relay_seq += 1
        self.flood.originated((self.me, self.incarnation), seq)
        return seq

    def send_world(self, body: Body) -> None:
        """Publish to the world on ``world/from/<me>``."""
        self._send("world", wire.pack(body.KIND, msg_bytes(body), sender=self.me,
                                      seq=self._next_seq()))

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq - 1

    def _send(self, pub: str, payload: bytes) -> None:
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
        out.rewires = self.membership.take_rewires()
        out.states = dict(self.membership.states)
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
            self.membership.drop_unseen()
        return self.ready()

    def ready(self) -> bool:
        """Whether every current neighbour's liveliness token has been seen."""
        return self.membership.ready()

    def link_confirmed(self, rid: int) -> bool:
        """Whether neighbour ``rid``'s latest state lists me among its neighbours."""
        return self.membership.link_confirmed(rid)

    def confirmed(self) -> bool:
        """Both current neighbours have told (via their state) that they are wired to me."""
        return self.membership.confirmed()

    def gap(self) -> list[int]:
        """Robots strictly between me and my current neighbours: the ring skips them."""
        return self.membership.gap()

    def hold_losses(self, on: bool) -> None:
        self.membership.hold(on)

    def token_up(self, rid: int) -> bool:
        """Whether robot ``rid``'s liveliness token answers a get now (a token I saw go does
        not count): the evidence a failure claim is checked against."""
        return bool(self.membership.probe(rid))

    @property
    def neighbours(self) -> tuple[int | None, int | None]:
        """Current ``(prev, next)``."""
        return self.membership.neighbours

    @property
    def prev(self) -> int | None:
        """My current predecessor on the ring (None: alone)."""
        return self.membership.prev

    @property
    def next(self) -> int | None:
        """My current successor on the ring (None: alone)."""
        return self.membership.next

    @property
    def rewires(self) -> list[RewireEvent]:
        """Every change of neighbours so far."""
        return self.membership.rewires

    @property
    def class_drops(self) -> dict[str, int]:
        """Samples dropped before decoding, by ``"<class> <reason>"`` (:mod:`agent.inbox`)."""
        return dict(self._inbox.class_drops)

    @property
    def declared_keys(self) -> list[KeyDeclaration]:
        """Every declaration and undeclaration this node made, in order."""
        return self._decl.log

    @property
    def queried_keys(self) -> list[tuple[float, str]]:
        """``(node clock, key)`` of every liveliness get (one robot's tokens each)."""
        return self._links.queried

    # ----------------------------------------------------------------------------- internals

    def _new_neighbour(self, rid: int) -> None:
        if self.on_new_neighbour is not None:
            self.on_new_neighbour(rid)
