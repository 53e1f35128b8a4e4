"""Mission set-up shared by the in-process simulation, the world process and the robot processes.

A seed fixes every random choice of a mission, in this order (the order of
:class:`ringfence.sim.Simulation`, so that ``ringfence sim`` and ``ringfence run`` of one seed
start from the same positions, draw the same localization noise and, for the robot holding the
token, grow the same first tree):

1. the noise stream seed (``rng.integers(2**63)``),
2. the planner seed (``rng.integers(2**31)``),
3. the initial robot positions (:func:`initial_positions`).

The world draws them all; a robot only needs the planner seed (:func:`mission_draws`).
The token holder at the start (Algorithm 2, line 2: "HaveToken ← false except for one random
robot") is drawn from the seed by :func:`token_holder`, so every robot agrees on it without a
message.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from core.model.config import ConfigError, Scenario, ShapeConfig
from core.model.trajectory import Plan


def initial_positions(scen: Scenario, rng: np.random.Generator) -> np.ndarray:
    """Robots start inside the start shape at random angles, listed in counter-clockwise order.

    Their ids are assigned in angular order, so the ring ``0 → 1 → … → N−1 → 0`` follows the
    boundary; radii are 50–100% of ``ρ*`` so they must still converge to it.
    """
    sh, q = scen.shape.shape, scen.shape.start
    n = scen.team.robots
    phi = np.sort(rng.uniform(0.0, 2 * math.pi, n))
    rho = sh.g(phi, q[: sh.n_c]) * rng.uniform(0.5, 1.0, n)
    _, c, th = sh.split(q)
    pts = np.stack([rho * np.cos(phi + th), rho * np.sin(phi + th)], -1) + c
    return pts


@dataclass(frozen=True)
class MissionDraws:
    """The seeded draws of one mission (see the module docstring for their order)."""

    noise_seed: int
    planner_seed: int
    positions: np.ndarray  # (N, 2) true start positions, robot id = row


def mission_draws(scen: Scenario, seed: int) -> MissionDraws:
    """Draw the noise seed, the planner seed and the start positions from ``seed``."""
    rng = np.random.default_rng(seed)
    noise_seed = int(rng.integers(2**63))
    planner_seed = int(rng.integers(2**31))
    return MissionDraws(noise_seed, planner_seed, initial_positions(scen, rng))


def robot_seed(seed: int, robot: int) -> int:
    """The planner seed of a robot that does not hold the token at the start."""
    return int(np.random.default_rng([seed, robot, 0x52]).integers(2**31))


def token_holder(seed: int, roster: list[int] | tuple[int, ...]) -> int:
    """The robot that holds the token at the start, drawn from ``seed``."""
    if not roster:
        raise ValueError("empty roster")
    return roster[int(np.random.default_rng([seed, 0x7043]).integers(len(roster)))]


def at_goal(plan: Plan, t: float, shape: ShapeConfig) -> bool:
    """Whether τ is over at ``t`` and ``τ(t)`` lies within the goal tolerance of ``q_f``."""
    q, _, _ = plan.state(np.array(t))
    return t >= plan.tf and bool(
        np.all(np.abs(q - shape.goal) <= shape.goal_tolerance * (1 + np.abs(shape.goal))))


def reaches_goal(plan: Plan, shape: ShapeConfig) -> bool:
    """Whether τ ends at rest within the goal tolerance of ``q_f``."""
    q, v = plan.end_state()
    tol = shape.goal_tolerance * (1 + np.abs(shape.goal))
    return bool(np.all(np.abs(q - shape.goal) <= tol) and np.all(np.abs(v) <= tol))


def plan_cost(plan: Plan, shape: ShapeConfig) -> float:
    """cost(τ): the arrival time ``t_f`` at the goal; infinite for a plan that stops short of it
    (an e-stop), so that any plan reaching the goal improves on it."""
    return plan.tf if reaches_goal(plan, shape) else math.inf


def with_robots(scen: Scenario, robots: int | None) -> Scenario:
    """The scenario with ``team.robots`` overridden (None keeps it); faults must name robots."""
    if robots is None or robots == scen.team.robots:
        return scen
    if robots < 3:
        raise ConfigError(scen.path, "team.robots", f"a ring needs at least 3 robots, got {robots}")
    for i, f in enumerate(scen.faults):
        if f.kill >= robots:
            raise ConfigError(scen.path, f"faults[{i}].kill", f"robot {f.kill} is not in a team "
                              f"of {robots}")
    return dataclasses.replace(scen, team=dataclasses.replace(scen.team, robots=robots))


def team_view(scen: Scenario) -> Scenario:
    """The scenario as the team knows it at the start: only the ``known = true`` obstacles.

    Robot processes load the config through this, so they never see an unknown obstacle except
    by sensing it.
    """
    known = tuple(o for o in scen.world.obstacles if o.known)
    return dataclasses.replace(scen, world=dataclasses.replace(scen.world, obstacles=known))
