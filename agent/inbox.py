"""The queue between Zenoh's callback threads and the node's own thread.

Zenoh callbacks only enqueue ``(tag, robot, data, received)``; the owner takes the items in its
own thread (:meth:`Inbox.take`). A full queue drops the sample (counted as ``queue_full``).
States may go to a queue aside that nobody blocks on, so that they wake no waiting poll.
"""

from __future__ import annotations

import queue
from collections.abc import Callable, Iterator
from typing import Any

import zenoh

from core.wire.codec import DropCounter, DropReason

Item = tuple[str, int, Any, float]  # (tag, robot, data, received on the node clock)


class Inbox:
    """Samples waiting for the owner. ``max_queue`` bounds each queue; with ``states_aside``,
    the ``"state"`` samples wait on a queue of their own that wakes no :meth:`take`."""

    def __init__(self, *, max_queue: int, drops: DropCounter, clock: Callable[[], float],
                 states_aside: bool = False) -> None:
        self.max_queue = max_queue
        self.drops = drops
        self.clock = clock
        self._q: queue.SimpleQueue[Item] = queue.SimpleQueue()
        # nobody blocks on this queue, so a put wakes no one
        self._aside: queue.SimpleQueue[Item] | None = (
            queue.SimpleQueue() if states_aside else None)

    def data_callback(self, tag: str, rid: int) -> Callable[[zenoh.Sample], None]:
        """A subscriber callback queueing the payloads of robot ``rid``'s ``tag`` key."""
        clock = self.clock
        q = self._aside if tag == "state" and self._aside is not None else self._q

        def cb(sample: zenoh.Sample) -> None:
            if q.qsize() >= self.max_queue:
                self.drops.add(DropReason.QUEUE_FULL)
                return
            q.put((tag, rid, sample.payload.to_bytes(), clock()))

        return cb

    def alive_callback(self, rid: int) -> Callable[[zenoh.Sample], None]:
        """A liveliness subscriber callback queueing ``(key, gone)`` of robot ``rid``'s tokens."""
        q, clock = self._q, self.clock

        def cb(sample: zenoh.Sample) -> None:
            gone = sample.kind == zenoh.SampleKind.DELETE
            q.put(("alive", rid, (str(sample.key_expr), gone), clock()))

        return cb

    def take(self, block_s: float, max_batch: int) -> Iterator[Item]:
        """The queued items, waiting up to ``block_s`` for the first: the states aside first (a
        tick that wakes me uses them), then about ``max_batch`` of the main queue, each fetched
        only once the one before was handled (so what that handling queued may follow)."""
        try:
            item: Item | None = (self._q.get(timeout=block_s) if block_s > 0
                                 else self._q.get_nowait())
        except queue.Empty:
            item = None
        if self._aside is not None:
            for _ in range(max_batch):
                try:
                    aside = self._aside.get_nowait()
                except queue.Empty:
                    break
                yield aside
        for _ in range(max_batch):
            if item is None:
                break
            yield item
            try:
                item = self._q.get_nowait()
            except queue.Empty:
                item = None
        else:
            if item is not None:
                yield item
