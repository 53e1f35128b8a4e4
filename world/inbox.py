"""The world's queue of what the robots send, bounded per sender (issue 25): the Zenoh callbacks
put, the world's loop takes. A robot with more than :data:`MAX_QUEUED_BYTES` waiting has what
it sends dropped before it is queued (counted by key, ``queue_full``), so one robot's flood
costs the world bounded memory and the others' messages still come through."""

from __future__ import annotations

import queue
import threading
from collections import Counter
from typing import Any

MAX_QUEUED_BYTES = 32 << 20  # waiting per sender key (an honest robot's tick is a few KB)


class WorldInbox:
    """``("data", key, payload)`` and ``("alive", key, gone)`` items, in arrival order."""

    def __init__(self, max_bytes: int = MAX_QUEUED_BYTES) -> None:
        self.max_bytes = max_bytes
        self._q: queue.SimpleQueue[tuple[str, str, Any]] = queue.SimpleQueue()
        self._bytes: Counter[str] = Counter()
        self._dropped: Counter[str] = Counter()
        self._lock = threading.Lock()

    def put(self, item: tuple[str, str, Any]) -> None:
        """A callback's sample; a data sample over its key's bound is dropped (counted)."""
        tag, key, data = item
        if tag == "data":
            with self._lock:
                if self._bytes[key] + len(data) > self.max_bytes:
                    self._dropped[key] += 1
                    return
                self._bytes[key] += len(data)
        self._q.put(item)

    def get(self, timeout: float | None = None) -> tuple[str, str, Any]:
        """The next item (raises ``queue.Empty`` as :class:`queue.SimpleQueue` does)."""
        item = self._q.get(timeout=timeout) if timeout else self._q.get_nowait()
        if item[0] == "data":
            with self._lock:
                self._bytes[item[1]] -= len(item[2])
        return item

    def get_nowait(self) -> tuple[str, str, Any]:
        return self.get(None)

    def take_dropped(self) -> dict[str, int]:
        """The samples dropped since the last call, by key."""
        with self._lock:
            out, self._dropped = dict(self._dropped), Counter()
        return out
