"""The logging points of the world and of a robot, as no-op base classes.

:class:`world.server.World` and :class:`agent.robot.Robot` call these at clearly named points;
with Rerun off they hold the no-op base, so the control loop pays one method call. The real
loggers (:class:`viz.world_log.WorldLog`, :class:`viz.agent_log.AgentLog`) override them.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

import numpy as np

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    from core.model.geometry import Obstacle
    from core.model.referee import TickMeasure
    from core.model.trajectory import Plan


class WorldViz:
    """What the world process shows: the truth (no-op here)."""

    def tick(self, t: float, q: np.ndarray, p: np.ndarray, ring: list[int],
             measure: TickMeasure, plan: Plan, seen: list[list[Obstacle]]) -> None:
        """One tick at mission time ``t``: true shape ``τ(t) = q``, true positions ``p (N, 2)``
        (indexed by robot id), live ``ring``, the referee's errors, the committed plan ``τ``,
        and the true obstacles each live robot senses (same order as ``ring``)."""

    def watch(self, t: float, now: Any, intruders: dict[str, np.ndarray]) -> None:
        """The boundary's watch at ``t`` (:class:`world.watch.WatchNow`: the samples and the
        time since each was watched) and the intruders by state (``(k, 2)`` positions)."""

    def event(self, ev: dict[str, Any]) -> None:
        """An event of the run (the world's or a robot's, as the ledger records it)."""

    def close(self) -> None:
        """Flush and detach the recording."""


class AgentViz:
    """What one robot process shows: its own view (no-op here)."""

    def tick(self, t: float, p_hat: np.ndarray, q: np.ndarray, e_rho: float, e_drho: float,
             e_phi: float, phi_nb: tuple[float, float], neighbours: tuple[int | None, ...],
             planner: Any) -> None:
        """After answering tick ``t``: noisy position ``p̂_i``, ``τ(t) = q``, the controller's
        errors ``e_ρ, e_δρ, e_φ`` (Eq. 11), the neighbours' angles ``φ_{i∓1}`` and ids, and
        the robot's DIMT-RRT (anything with ``segments() -> (M, 2, 2)``)."""

    def event(self, kind: str, t: float, fields: dict[str, Any]) -> None:
        """One of the robot's events at mission time ``t`` (``t < 0``: before the mission)."""

    def close(self) -> None:
        """Flush and detach the recording."""


def safe(fn: Any) -> Any:
    """Decorate a logger method: an error turns that logger off (reported once), never raises.

    A run must never fail for its visualization.
    """
    import functools

    @functools.wraps(fn)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> None:
        if getattr(self, "_viz_off", False):
            return
        try:
            fn(self, *args, **kwargs)
        except Exception:
            self._viz_off = True
            log.exception("%s.%s failed; logging off", type(self).__name__, fn.__name__)

    return wrapper
