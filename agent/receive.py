"""The receiving half of a ring node (:class:`agent.net.RingNode`): what it does with each
sample its Zenoh callbacks queued (:mod:`agent.inbox`), in its owner's thread.

A world's message is read as its kind's struct, a neighbour's state by
:func:`core.wire.relay.parse_state` and a relay by the node's
:class:`~core.wire.relay.RelayReader` (its origin's signature checked and its body read once per
relay, the world's attestations of an ``O_new`` vetted); anything bad is dropped, counted by
reason and logged once per sender and reason. A relay is then delivered, forwarded, both or
neither (:class:`core.team.ring.RelayFlood`), fewest hops first.
"""

from __future__ import annotations

import logging
from collections import Counter
from typing import TYPE_CHECKING, Any

from agent.inbox import Inbox, Item
from core.team.membership import Membership
from core.team.ring import RelayFlood
from core.team.transport import PollResult
from core.wire import codec as wire
from core.wire import relay as ring_wire
from core.wire.codec import DropCounter, WireError
from core.wire.fields import Ctx
from core.wire.keys import RunKeys
from core.wire.messages import TO_ROBOT, WORLD, ObstaclesMsg, Tick
from core.wire.messages import decode as read_world
from core.wire.relay import RelayMessage, RelayReader

if TYPE_CHECKING:
    from runtime.attestation import Attestations

log = logging.getLogger("agent.net")


class Receiving:
    """The receive path of :class:`agent.net.RingNode`, which holds these fields."""

    me: int
    keys: RunKeys
    ctx: Ctx
    max_bytes: int
    max_batch: int
    drops: DropCounter
    traffic: Counter[str]
    flood: RelayFlood
    reader: RelayReader
    attest: Attestations | None
    membership: Membership
    _inbox: Inbox
    _pending: PollResult
    _logged: set[tuple[int, str]]

    def _send(self, pub: str, payload: bytes) -> None:
        raise NotImplementedError

    def _next_seq(self) -> int:
        raise NotImplementedError

    def _pump(self, block_s: float) -> None:
        """Handle up to ``max_batch`` queued samples; then deliver relays, fewest hops first.

        Copies of one relay that arrive in the same batch by both ways round the ring are thus
        delivered (and their hop count reported) by the shortest way.
        """
        relays: list[tuple[int, RelayMessage]] = []
        for item in self._inbox.take(block_s, self.max_batch):
            self._handle(item, relays)
        relays.sort(key=lambda x: x[0])
        for _, msg in relays:
            self._deliver_relay(msg)
        self.membership.housekeep()

    def _handle(self, item: Item, relays: list[tuple[int, RelayMessage]]) -> None:
        tag, rid, data, t = item
        self.traffic["rx " + tag] += 1
        if tag == "alive":
            self._on_alive(rid, data[0], data[1], t)
            return
        try:
            if tag == "world":
                msg = read_world(data, TO_ROBOT, self.ctx, max_bytes=self.max_bytes)
                self._keep_attestations(msg)
                self._pending.world.append(msg)
            elif tag == "state":
                self.membership.on_state(ring_wire.parse_state(
                    rid, data, t, self.ctx, max_bytes=self.max_bytes))
            else:
                relay = self.reader.read(rid, data)
                if relay is None:
                    self.traffic["rx relay for another"] += 1  # (my neighbour's other one's)
                else:
                    relays.append((relay.hops, relay))
        except WireError as err:
            self.drops.add(err.reason)
            if (rid, err.reason) not in self._logged:
                self._logged.add((rid, err.reason))
                log.warning("robot %s: dropped a %s from robot %s (%s; further ones are "
                            "only counted)", self.me, tag, rid, err)

    def _vet(self, origin: int, body: Any) -> None:
        """A relay's body once read: an ``O_new`` carries the world's attestation of each of
        its obstacles (raises WireError ``bad_attestation``)."""
        if isinstance(body, ObstaclesMsg) and self.attest is not None:
            self.attest.check(origin, body.obs, body.att)

    def _keep_attestations(self, m: wire.Message) -> None:
        """The world's tick (only the world may put on ``world/to/<me>``): keep what it
        attests."""
        b = m.body
        if (self.attest is not None and isinstance(b, Tick) and m.sender == WORLD
                and b.obs is not None):
            self.attest.keep(b.obs, b.att)

    def _on_alive(self, rid: int, key: str, gone: bool, t: float) -> None:
        """A liveliness sample on robot ``rid``'s token key ``key`` (``gone``: a DELETE)."""
        parsed = self.keys.parse_alive(key)
        if parsed is not None and parsed[0] == rid:
            self.membership.on_token(rid, parsed[1], gone, t)

    def _deliver_relay(self, r: RelayMessage) -> None:
        """Deliver and forward a relay the first time it is seen, forward a duplicate that came
        the short way (:class:`core.team.ring.RelayFlood`); one told to a neighbour is delivered
        by that one only, never forwarded."""
        deliver, forward = self.flood.receive((r.origin, r.incarnation), r.seq, r.hops)
        if deliver:
            self.traffic["rx relay " + r.kind] += 1
            self._pending.relays.append(r)
        else:
            self.traffic["rx relay seen"] += 1
            if forward:
                self.traffic["tx relay shorter"] += 1  # (RelayFlood: the short way's copy)
        if forward and r.target is None:
            self._send("relay", ring_wire.forward_payload(r, self.me, self._next_seq()))
