"""Zenoh key expressions of one ringfence run, shared by the world and the robots.

Every key lives under ``ringfence/<run_id>``. This module is owned by ``world`` (which must not
import ``agent``) and re-used by ``agent.net``. It builds strings only; it imports no Zenoh.

Layout (``<p>`` = ``ringfence/<run_id>``):

- ``<p>/robot/<id>/state``: a robot's per-tick state, read by its two ring neighbours.
- ``<p>/robot/<id>/relay``: team-wide messages; robot ``id`` publishes (originates or forwards)
  on its own key only, and its neighbours subscribe.
- ``<p>/alive/<id>/<incarnation>``: the liveliness token of one incarnation of robot ``id``.
- ``<p>/world/to/<id>`` and ``<p>/world/from/<id>``: world -> robot and robot -> world.

Only the world (the simulator and referee, not a robot) declares wildcards over robots:
``<p>/world/from/*`` and the liveliness subscriber ``<p>/alive/*/*``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

ROOT = "ringfence"

_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")


def _check_chunk(value: str, what: str) -> str:
    """Return ``value`` if it is a single, wildcard-free key chunk, else raise ValueError."""
    if not _CHUNK.match(value):
        raise ValueError(f"{what} must match [A-Za-z0-9_.-]+, got {value!r}")
    return value


def _check_id(robot_id: int) -> int:
    """Return ``robot_id`` if it is a non-negative int (not a bool), else raise ValueError."""
    if isinstance(robot_id, bool) or not isinstance(robot_id, int) or robot_id < 0:
        raise ValueError(f"robot id must be a non-negative int, got {robot_id!r}")
    return robot_id


def _robot_id(chunk: str) -> int | None:
    """The robot id a key chunk names in its one canonical form (ASCII decimal, no leading
    zero: ``00`` and ``²`` name nobody), else None."""
    if not (chunk.isascii() and chunk.isdecimal()) or str(int(chunk)) != chunk:
        return None
    return int(chunk)


@dataclass(frozen=True, slots=True)
class RunKeys:
    """Key-expression builders and parsers for one run id."""

    run_id: str

    def __post_init__(self) -> None:
        _check_chunk(self.run_id, "run_id")

    @property
    def prefix(self) -> str:
        """``ringfence/<run_id>``."""
        return f"{ROOT}/{self.run_id}"

    def state(self, robot_id: int) -> str:
        """``<p>/robot/<id>/state``."""
        return f"{self.prefix}/robot/{_check_id(robot_id)}/state"

    def relay(self, robot_id: int) -> str:
        """``<p>/robot/<id>/relay``."""
        return f"{self.prefix}/robot/{_check_id(robot_id)}/relay"

    def alive(self, robot_id: int, incarnation: str) -> str:
        """``<p>/alive/<id>/<incarnation>``: the key of one liveliness token."""
        inc = _check_chunk(incarnation, "incarnation")
        return f"{self.prefix}/alive/{_check_id(robot_id)}/{inc}"

    def alive_any(self, robot_id: int) -> str:
        """``<p>/alive/<id>/*``: every incarnation of ONE robot (never all robots)."""
        return f"{self.prefix}/alive/{_check_id(robot_id)}/*"

    def alive_all(self) -> str:
        """``<p>/alive/*/*``: every robot's tokens, for the world's own view (robots never)."""
        return f"{self.prefix}/alive/*/*"

    def world_to(self, robot_id: int) -> str:
        """``<p>/world/to/<id>``: world -> robot."""
        return f"{self.prefix}/world/to/{_check_id(robot_id)}"

    def world_from(self, robot_id: int) -> str:
        """``<p>/world/from/<id>``: robot -> world."""
        return f"{self.prefix}/world/from/{_check_id(robot_id)}"

    def world_from_all(self) -> str:
        """``<p>/world/from/*``: what the world subscribes to (robots never declare this)."""
        return f"{self.prefix}/world/from/*"

    def parse_alive(self, key: str) -> tuple[int, str] | None:
        """``(robot_id, incarnation)`` of a liveliness token key of this run, else None."""
        head = f"{self.prefix}/alive/"
        if not key.startswith(head):
            return None
        parts = key[len(head):].split("/")
        rid = _robot_id(parts[0])
        if len(parts) != 2 or rid is None or not _CHUNK.match(parts[1]):
            return None
        return rid, parts[1]

    def parse_robot(self, key: str) -> tuple[int, str] | None:
        """``(robot_id, "state" | "relay")`` of a robot data key of this run, else None."""
        head = f"{self.prefix}/robot/"
        if not key.startswith(head):
            return None
        parts = key[len(head):].split("/")
        rid = _robot_id(parts[0])
        if len(parts) != 2 or rid is None or parts[1] not in ("state", "relay"):
            return None
        return rid, parts[1]

    def parse_world_from(self, key: str) -> int | None:
        """Robot id of a ``<p>/world/from/<id>`` key of this run, else None."""
        head = f"{self.prefix}/world/from/"
        if not key.startswith(head):
            return None
        return _robot_id(key[len(head):])
