"""Ground truth: the referee measures what really happened (true positions, true obstacles).

Per tick it computes, for the live robots in ring order, the errors of Eq. 11 from true
positions and the true shape ``τ(t)``, the clearance of the true shape to every true
obstacle and wall (negative = collision), and the contacts of the true robots (discs of the
scenario's robot radius) with a true obstacle or with each other. It accumulates the summary
the CLI writes. :class:`GoalRing` is the goal rule on the truth: the robots' true positions
must ring the goal shape, whatever plan anyone reports.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import Scenario
from core.model.perimeter import phi_error, radius_errors, winding
from core.model.shapes import TWO_PI, Shape


@dataclass(frozen=True)
class Ring:
    """How the live robots' true positions sit round a shape: the worst radial distance to its
    boundary ``|ρ_i − ρ(φ_i, q_C)|`` and the largest angular gap between ring neighbours."""

    radial: float
    gap: float


@dataclass(frozen=True)
class GoalRing:
    """The goal rule on the truth: every live robot within ``tolerance`` of the goal shape's
    boundary ``ρ(φ, q_C goal)``, and the live robots spread round it (no angular gap of two
    spacings ``2·2π/N``: a ring with one robot's place empty is not spread round the shape).

    ``tolerance`` (:meth:`of`) follows from the scenario: the robot's radius, plus the radial
    error the controller leaves of the localization noise (Eq. 9 corrects ``K_ρ·dt`` of the
    error a tick, a low-pass of i.i.d. noise whose stationary spread is ``σ·sqrt(K_ρ dt /
    (2 − K_ρ dt))``; taken at the noise's bound ``max_error``, about 3σ), plus how far the goal
    shape's boundary moves within the plan's goal tolerance of ``q_f``.
    """

    shape: Shape
    goal: np.ndarray
    tolerance: float

    @classmethod
    def of(cls, scen: Scenario, *, noise: bool = True) -> GoalRing:
        sc, team = scen.shape, scen.team
        kdt = min(team.k_rho * scen.world.dt, 1.0)
        noise_part = scen.noise.max_error * np.sqrt(kdt / (2.0 - kdt)) if noise else 0.0
        return cls(sc.shape, np.asarray(sc.goal, float),
                   scen.robot_radius + float(noise_part) + goal_offset(sc.shape, sc.goal,
                                                                       sc.goal_tolerance))

    def max_gap(self, alive: int) -> float:
        """The largest angular gap a ring of ``alive`` robots may leave: two spacings."""
        return 2.0 * TWO_PI / max(alive, 1)

    def measure(self, xy: np.ndarray) -> Ring:
        """The ring of the robots at ``xy (n, 2)`` round the goal shape."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        if len(xy) == 0:
            return Ring(np.inf, TWO_PI)
        rho, phi = self.shape.to_body(xy, self.goal)
        radial = float(np.max(np.abs(rho - self.shape.g(phi, self.goal[: self.shape.n_c]))))
        ang = np.sort(phi)
        gaps = np.diff(np.concatenate((ang, ang[:1] + TWO_PI)))
        return Ring(radial, float(gaps.max()))

    def ringed(self, xy: np.ndarray) -> bool:
        """Whether the robots at ``xy`` ring the goal shape (both conditions)."""
        return self.holds(self.measure(xy), len(xy))

    def holds(self, m: Ring, alive: int) -> bool:
        """Whether the ring ``m`` of ``alive`` robots meets both conditions."""
        return m.radial <= self.tolerance and m.gap <= self.max_gap(alive) + 1e-12


@dataclass
class GoalWatch:
    """When a mission reaches its goal. Two facts: the committed plan is at the goal
    (``plan_at``: τ over, within goal tolerance of ``q_f``, as reported), and the goal is
    reached (``reached_at``): the plan is at the goal *and* the robots' true positions ring the
    goal shape (:class:`GoalRing`). A plan at the goal with the robots elsewhere is not."""

    rule: GoalRing
    plan_at: float | None = None
    reached_at: float | None = None
    last: Ring | None = None  # the ring measured at the last tick the plan was at the goal
    alive: int = 0

    def tick(self, t: float, plan_at_goal: bool, xy: np.ndarray) -> tuple[bool, bool]:
        """Tick at ``t`` with the live robots' true positions ``xy``: whether the plan reached
        the goal now, and whether the goal was reached now (each true once)."""
        plan_now = plan_at_goal and self.plan_at is None
        if plan_now:
            self.plan_at = t
        if not plan_at_goal or self.reached_at is not None:
            return plan_now, False
        self.last, self.alive = self.rule.measure(xy), len(xy)
        if self.rule.holds(self.last, self.alive):
            self.reached_at = t
            return plan_now, True
        return plan_now, False

    def summary(self) -> dict[str, Any]:
        m = self.last
        return {"plan_at": self.plan_at, "reached_at": self.reached_at,
                "tolerance": self.rule.tolerance,
                "max_gap": self.rule.max_gap(self.alive) if self.alive else None,
                "radial": None if m is None else m.radial, "gap": None if m is None else m.gap}


def goal_offset(shape: Shape, goal: np.ndarray, goal_tolerance: float) -> float:
    """How far the boundary may move for a shape within the goal tolerance of ``q_f`` (each
    coordinate within ``goal_tolerance·(1 + |q_f|)``), to first order: the centre's shift, the
    rotation's sweep of the largest radius and ``|∂g/∂q_C|·δq_C`` (at ``q_f``, over φ)."""
    goal = np.asarray(goal, float)
    d = goal_tolerance * (1.0 + np.abs(goal))
    n_c = shape.n_c
    phi = np.linspace(0.0, TWO_PI, 361)
    g_max = float(shape.g(phi, goal[:n_c]).max())
    dq = np.abs(shape.dg_dqc(phi, goal[:n_c])).reshape(len(phi), -1).max(axis=0)
    return float(np.hypot(d[n_c], d[n_c + 1]) + g_max * d[n_c + 2] + np.sum(dq * d[:n_c]))


@dataclass
class TickMeasure:
    t: float
    robots: list[int]
    e_rho: np.ndarray
    e_drho: np.ndarray
    e_phi: np.ndarray
    clearance: float
    winding: int = 1  # times the ring winds round the shape (1 when sound)
    xy: np.ndarray | None = None  # (len(robots), 2) true positions, ring order

    def rows(self) -> list[tuple]:
        """Metrics rows ``(t, robot, e_rho, e_drho, e_phi, clearance, x, y)``, one per robot."""
        t = round(self.t, 6)
        xy = np.full((len(self.robots), 2), np.nan) if self.xy is None else self.xy
        return [(t, r, float(self.e_rho[k]), float(self.e_drho[k]), float(self.e_phi[k]),
                 self.clearance, float(xy[k, 0]), float(xy[k, 1]))
                for k, r in enumerate(self.robots)]


@dataclass
class Referee:
    shape: Shape
    truth: CollisionChecker  # every obstacle, known or not
    min_clearance: float = np.inf
    collision_ticks: int = 0
    collisions: int = 0  # separate episodes of negative clearance
    winding_ticks: int = 0  # ticks in which the ring did not wind exactly once
    _in_collision: bool = False
    last: TickMeasure | None = None
    events: list[dict] = field(default_factory=list)
    robot_radius: float = 0.0  # m: a robot is a disc, for its contacts
    obstacle_contacts: int = 0  # separate episodes of a robot touching an obstacle
    robot_contacts: int = 0  # separate episodes of two robots touching
    contact_ticks: int = 0  # ticks with any contact
    _touching: frozenset = frozenset()  # (robot, "o", obstacle id) / (robot, "r", robot)
    _bounds: tuple[np.ndarray, np.ndarray] | None = None

    def measure(self, t: float, q: np.ndarray, p_true: np.ndarray, ring: list[int]) -> TickMeasure:
        """``p_true (N_all, 2)`` indexed by robot id; ``ring`` = live ids in ring order."""
        clearance = self.truth.clearance(q)
        self.min_clearance = min(self.min_clearance, clearance)
        if clearance < 0:
            self.collision_ticks += 1
            if not self._in_collision:
                self.collisions += 1
                self.events.append({"t": t, "kind": "collision", "clearance": clearance})
        self._in_collision = clearance < 0
        idx = np.asarray(ring, int)
        rho, phi = self.shape.to_body(p_true[idx], q)
        rho_star = self.shape.g(phi, q[: self.shape.n_c])
        e_rho, e_drho = radius_errors(rho, rho_star)
        prev = np.concatenate((phi[-1:], phi[:-1]))  # np.roll(phi, ±1) without its overhead
        nxt = np.concatenate((phi[1:], phi[:1]))
        e_phi = phi_error(prev, phi, nxt, len(ring))
        w = winding(phi)
        if w != 1:
            self.winding_ticks += 1
        self._contacts(t, ring, p_true[idx])
        self.last = TickMeasure(t, list(ring), e_rho, e_drho, e_phi, clearance, w,
                                p_true[idx].copy())
        return self.last

    def _contacts(self, t: float, ring: list[int], xy: np.ndarray) -> None:
        """Robot–obstacle (distance < r) and robot–robot (< 2r) contacts; a pair that starts
        touching is an episode (event ``contact``), counted once until it parts."""
        r = self.robot_radius
        now: dict[tuple, float] = {}
        if self._bounds is None:  # each obstacle's bounding disc (centre, radius), once
            obs = self.truth.obstacles
            centres = [o.center if o.kind == "circle" else o.vertices.mean(0) for o in obs]
            radii = [o.radius if o.kind == "circle"
                     else float(np.max(np.linalg.norm(o.vertices - c, axis=1)))
                     for o, c in zip(obs, centres, strict=True)]
            self._bounds = (np.array(centres, float).reshape(-1, 2), np.array(radii, float))
        centres, radii = self._bounds
        near = (np.linalg.norm(xy[:, None, :] - centres[None], axis=-1) - radii < r).any(0)
        for m in np.flatnonzero(near):  # (exact distances only near an obstacle)
            o = self.truth.obstacles[m]
            d = o.distance(xy) - r
            for k in np.flatnonzero(d < 0):
                now[(ring[k], "o", o.id)] = float(d[k])
        if len(ring) > 1:
            gap = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1) - 2 * r
            for i, j in zip(*np.nonzero(np.triu(gap < 0, 1)), strict=True):
                now[(min(ring[i], ring[j]), "r", max(ring[i], ring[j]))] = float(gap[i, j])
        if now:
            self.contact_ticks += 1
        at = dict(zip(ring, xy.tolist(), strict=True))
        for key in sorted(now.keys() - self._touching):
            robot, what, other = key
            ev = {"t": t, "kind": "contact", "robot": robot, "xy": at[robot],
                  "depth": -now[key]}
            if what == "o":
                self.obstacle_contacts += 1
                ev["obstacle"] = other
            else:
                self.robot_contacts += 1
                ev["other"] = other
            self.events.append(ev)
        self._touching = frozenset(now)

    def safety(self, events: Iterable[dict]) -> dict[str, Any]:
        """The summary's contacts and the team's unavoidable stops (from its events)."""
        unavoidable = [e.get("t") for e in events if e.get("kind") == "collision_unavoidable"]
        return {"robot_radius": self.robot_radius,
                "contacts": {"obstacle": self.obstacle_contacts, "robot": self.robot_contacts,
                             "ticks": self.contact_ticks},
                "collisions_unavoidable": len(unavoidable),
                "collisions_unavoidable_at": unavoidable}

    def final_errors(self) -> dict[str, dict[str, float]]:
        """Per robot (id as a string) the last measured ``e_rho``, ``e_drho``, ``e_phi``."""
        m = self.last
        if m is None:
            return {}
        return {str(r): {"e_rho": float(m.e_rho[k]), "e_drho": float(m.e_drho[k]),
                         "e_phi": float(m.e_phi[k])} for k, r in enumerate(m.robots)}
