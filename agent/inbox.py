"""The queues between Zenoh's callback threads and the node's own thread.

Zenoh callbacks only enqueue ``(tag, robot, data, received)``; the owner takes the items in its
own thread (:meth:`Inbox.take`), in the order they came (one queue: a take pops its head).
Each traffic class (:data:`CLASSES`: the world's messages, the neighbours' states, their relays,
liveliness) has its own bound on the items it has waiting, and each sender of a class its own
token bucket (:class:`Bucket`, rates from :func:`sender_rates`), so a flood on one robot's keys
takes neither the room of the world's ticks nor another robot's share: what is over its rate is
dropped as ``rate_limited``, what finds its class's room full as ``queue_full``, both counted
by reason (the node's :class:`DropCounter`) and by class and
reason (:attr:`Inbox.class_drops`) before anything is decoded. A class may split a sender's
bucket further (``bucket_of``; relays: by the relayed kind, read from the headers alone), so
that a flood of one kind costs the flooder none of its others (its bids, when it floods plans).
States may wait aside: a state then wakes no waiting :meth:`Inbox.take`.
"""

from __future__ import annotations

import contextlib
import queue
import threading
from collections import Counter, deque
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import zenoh

from core.wire.codec import DropCounter, DropReason

Item = tuple[str, int, Any, float]  # (tag, robot, data, received on the node clock)
CLASSES = ("world", "state", "relay", "alive")  # the tags of the queues

#: How far above the most a well-behaved sender says a sender's rate is set (a burst of
#: retries, copies both ways round, a slow tick that let a few pile up stay well within it).
HEADROOM = 4.0


@dataclass(frozen=True, slots=True)
class Rate:
    """A token bucket's refill (``per_s`` of the node clock and ``per_tick`` of the world's
    ticks) and its size ``burst``."""

    per_s: float
    per_tick: float
    burst: float


def sender_rates(*, robots: int, dt: float, round_s: float,
                 republish_s: float) -> dict[str, Rate]:
    """The rate of one sender per class, from the scenario (``robots``, the tick ``dt``, the
    planning round ``round_s``), :data:`HEADROOM` above what a robot sends at most:

    - ``state``: one per tick, and one per ``republish_s`` while the world waits (a lockstep
      robot repeats its state that often, ``core.team.robot.REPUBLISH_PERIOD``);
    - ``relay``: per round a neighbour publishes its bids bundle, and at most two copies (one
      each way round, the short way's again) of each team-wide relay: the winner, the plan,
      and per robot an e-stop plan, an ``O_new`` and a failure; before the first tick each
      robot's plan once a second (anti-entropy), two copies. A burst holds a round's worth;
    - ``alive``: a token comes and goes a few times (restarts), none per tick.

    Each relayed kind has a bucket of its own at the ``relay`` rate (see :class:`Inbox`).

    The world's messages have no rate: only the world may put them (:mod:`runtime.acl`)."""
    ticks = max(1.0, round_s / dt)
    per_round = 1 + 2 * (2 + 3 * robots)
    return {
        "state": Rate(per_s=HEADROOM / republish_s, per_tick=HEADROOM,
                      burst=HEADROOM * ticks),
        "relay": Rate(per_s=HEADROOM * 2 * robots, per_tick=HEADROOM * per_round / ticks,
                      burst=HEADROOM * per_round),
        "alive": Rate(per_s=HEADROOM, per_tick=0.0, burst=HEADROOM * 4),
    }


class Bucket:
    """A token bucket refilled by the clock and by the world's ticks; starts full."""

    __slots__ = ("rate", "tokens", "t", "k")

    def __init__(self, rate: Rate, now: float, ticks: int) -> None:
        self.rate = rate
        self.tokens = rate.burst
        self.t = now
        self.k = ticks

    def take(self, now: float, ticks: int) -> bool:
        """Spend one token if there is one (after refilling for the time and ticks since)."""
        r = self.rate
        self.tokens = min(r.burst, self.tokens + r.per_s * max(0.0, now - self.t)
                          + r.per_tick * max(0, ticks - self.k))
        self.t, self.k = now, ticks
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


class Inbox:
    """Samples waiting for the owner. ``max_queue`` bounds each class's items waiting; ``rates`` (by
    class, :func:`sender_rates`; None or a class missing: no limit) each sender's, each of
    its buckets (``bucket_of`` by class: which of them a payload goes to, None the shared one;
    the function must not raise and must return few values) at that rate; with
    ``states_aside``, the ``"state"`` samples wake no :meth:`take`. :attr:`ticks`, the world's
    messages queued (a tick each tick, and a few others), refills the buckets."""

    def __init__(self, *, max_queue: int, drops: DropCounter, clock: Callable[[], float],
                 states_aside: bool = False, rates: Mapping[str, Rate] | None = None,
                 bucket_of: Mapping[str, Callable[[Any], str | None]] | None = None) -> None:
        self.max_queue = max_queue
        self.bucket_of = dict(bucket_of or {})  # by class: which of a sender's buckets
        self.drops = drops
        self.clock = clock
        self.rates = dict(rates or {})
        self.ticks = 0
        self.class_drops: Counter[str] = Counter()  # "<class> <reason>" -> samples
        self._queued: Counter[str] = Counter()  # items waiting, per class (each one bounded)
        self._q: deque[Item] = deque()  # the items that wake a take, in the order they came
        self._states: deque[Item] = deque()  # with states_aside: the states, waking none
        self._aside = states_aside
        self.more_states: Callable[[], Iterator[Item]] | None = None  # states queued elsewhere
        self._buckets: dict[tuple[str, int, str | None], Bucket] = {}
        self._lock = threading.Lock()
        self._wake: queue.SimpleQueue[None] = queue.SimpleQueue()  # at most one token waiting

    def _put(self, tag: str, rid: int, data: Any) -> None:
        now = self.clock()
        split = self.bucket_of.get(tag)
        sub = None if split is None else split(data)  # (outside the lock: it reads headers)
        with self._lock:
            rate = self.rates.get(tag)
            if rate is not None:
                bucket = self._buckets.get((tag, rid, sub))
                if bucket is None:
                    bucket = self._buckets[(tag, rid, sub)] = Bucket(rate, now, self.ticks)
                if not bucket.take(now, self.ticks):
                    self._dropped(tag, DropReason.RATE_LIMITED)
                    return
            if self._queued[tag] >= self.max_queue:
                self._dropped(tag, DropReason.QUEUE_FULL)
                return
            self._queued[tag] += 1
            if tag == "world":
                self.ticks += 1  # (about one a tick: the buckets' clock; only the world puts them)
            if self._aside and tag == "state":
                self._states.append((tag, rid, data, now))
                return
            self._q.append((tag, rid, data, now))
        if self._wake.empty():  # (after the item: a take woken by it, or one that drops a
            self._wake.put(None)  # stale token, finds it)

    def _dropped(self, tag: str, reason: DropReason) -> None:
        self.drops.add(reason)
        self.class_drops[f"{tag} {reason.value}"] += 1

    def data_callback(self, tag: str, rid: int) -> Callable[[zenoh.Sample], None]:
        """A subscriber callback queueing the payloads of robot ``rid``'s ``tag`` key."""
        if tag not in CLASSES:
            raise ValueError(f"no queue for {tag!r}")

        def cb(sample: zenoh.Sample) -> None:
            self._put(tag, rid, sample.payload.to_bytes())

        return cb

    def alive_callback(self, rid: int) -> Callable[[zenoh.Sample], None]:
        """A liveliness subscriber callback queueing ``(key, gone)`` of robot ``rid``'s tokens."""

        def cb(sample: zenoh.Sample) -> None:
            self._put("alive", rid, (str(sample.key_expr), sample.kind == zenoh.SampleKind.DELETE))

        return cb

    def _wait(self, block_s: float) -> None:
        """Until an item that wakes a take is queued (at most ``block_s``): a token left by
        items taken already is dropped first."""
        if self._q:
            return
        with contextlib.suppress(queue.Empty):
            while True:
                self._wake.get_nowait()
        if not self._q:
            with contextlib.suppress(queue.Empty):
                self._wake.get(timeout=block_s)

    def _oldest(self) -> Item | None:
        """Pop the item that came first among those that wake a take."""
        with self._lock:
            if not self._q:
                return None
            item = self._q.popleft()
            self._queued[item[0]] -= 1
            return item

    def take(self, block_s: float, max_batch: int) -> Iterator[Item]:
        """The queued items, waiting up to ``block_s`` for the first: the states aside first (a
        tick that wakes me uses them), then up to ``max_batch`` of the others in the order they
        came, each fetched only once the one before was handled (so what that handling queued
        may follow)."""
        if block_s > 0:
            self._wait(block_s)
        if self._aside and self._states:
            with self._lock:
                states = [self._states.popleft()
                          for _ in range(min(max_batch, len(self._states)))]
                self._queued["state"] -= len(states)
            yield from states
        if self.more_states is not None:  # (a Zenoh ring channel's: agent.links)
            yield from self.more_states()
        for _ in range(max_batch):
            item = self._oldest()
            if item is None:
                return
            yield item
