"""Entity paths and colours shared by the loggers and the blueprint.

Spatial data lives under ``map/`` (one 2D view), the truth's errors under ``truth/``, each
robot's own errors under ``errors/<kind>/<i>`` (one plot per error kind), events under
``events/``.
"""

from __future__ import annotations

import numpy as np

MAP = "map"
SHAPE = "map/shape"  # true boundary Φ(φ, τ(t)), every tick
ROBOTS = "map/robots"  # true positions, one Points2D for all
TRAILS = "map/trails"
GOAL = "map/goal"
BOUNDS = "map/bounds"
OBSTACLES_KNOWN = "map/obstacles/known"
OBSTACLES_UNKNOWN = "map/obstacles/unknown"  # not yet sensed by any robot
OBSTACLES_SENSED = "map/obstacles/sensed"
PLAN_CENTRE = "map/plan/centre"  # the centre C of τ over the plan
PLAN_OUTLINES = "map/plan/outlines"
WATCH = "map/watch"  # the boundary's samples, coloured by the time since each was watched
INTRUDERS = "map/intruders"  # under way, detected, breached
TRUTH = "truth"
ERR_KINDS = ("e_rho", "e_drho", "e_phi")
EVENTS = "events"

GREY = (150, 150, 150)
RED = (220, 60, 60, 110)
ORANGE = (255, 150, 30)
BLUE = (60, 140, 255)
GREEN = (60, 220, 100)
PURPLE = (190, 110, 255)
GOLD = (255, 215, 0)
DARK_RED = (160, 0, 0)
TREE = (120, 200, 255, 70)


def agent_path(rid: int, what: str) -> str:
    """``map/agents/<i>/<what>``: robot i's own view (pose, tree, links)."""
    return f"{MAP}/agents/{rid}/{what}"


def error_path(kind: str, rid: int) -> str:
    """``errors/<kind>/<i>``: robot i's own ``e_ρ``, ``e_δρ`` or ``e_φ``."""
    return f"errors/{kind}/{rid}"


def truth_path(kind: str) -> str:
    """``truth/<kind>``: the referee's errors of every robot (one series per robot id)."""
    return f"{TRUTH}/{kind}"


def robot_colours(n: int) -> np.ndarray:
    """One distinct RGB colour per robot id (golden-angle hues)."""
    h = (np.arange(n) * 0.618034) % 1.0
    k = (np.array([5.0, 3.0, 1.0])[None, :] + h[:, None] * 6.0) % 6.0
    rgb = 1.0 - 0.7 * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return (rgb * 255).astype(np.uint8)


def closed(points: np.ndarray) -> np.ndarray:
    """A polygon ``(k, 2)`` as a closed strip ``(k + 1, 2)``; batches ``(..., k, 2)`` too."""
    return np.concatenate([points, points[..., :1, :]], axis=-2)
