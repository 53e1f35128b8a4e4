"""The truth of a mission, stepped tick by tick: true positions, noise, sensing, motion, referee.

Pure (no processes, no clocks): both shells drive it through the one tick pipeline
(:class:`world.tick.WorldTick`), so both draw the same noise in the same order and integrate
the same motion. A tick is two halves around the robots' answers: :meth:`observe` (what each
robot is told, :meth:`sense`, and what the referee measures, :meth:`judge`) and :meth:`advance`
(the held commands integrated over ``dt``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import Scenario
from core.model.geometry import Obstacle
from core.model.mission import mission_draws
from core.model.referee import Referee, TickMeasure
from core.model.trajectory import Plan
from runtime.faults import HOLDER, FaultSpec
from world.motion import step_robots
from world.noise import LocalizationNoise
from world.sensing import Sensor


@dataclass(frozen=True)
class Sensed:
    """What tick ``k`` tells the live robots, in ring order."""

    est: np.ndarray  # (len(ring), 2) noisy positions, as each robot is told
    seen: list[list[Obstacle]]  # the true obstacles within sensing range of each


@dataclass(frozen=True)
class TickOut:
    """What tick ``k`` at mission time ``t`` shows, for the live ``ring`` (ring order)."""

    k: int
    t: float
    ring: list[int]
    est: np.ndarray  # (len(ring), 2) noisy positions, as each robot is told
    seen: list[list[Obstacle]]  # the true obstacles within sensing range of each
    q: np.ndarray  # the true shape τ(t) of the committed plan
    measure: TickMeasure  # the referee's errors and clearance


class WorldSim:
    """One mission's truth. Robots not in the ring passed in keep their last position; the
    scripted ``faults`` of robots not in the team are dropped."""

    def __init__(self, scen: Scenario, positions: np.ndarray, noise_rng: np.random.Generator,
                 *, noise: bool = True, faults: Iterable[FaultSpec] = ()) -> None:
        self.scen = scen
        sc, nz = scen.shape, scen.noise
        self.p = np.array(positions, float)
        self.noise = LocalizationNoise(nz.mean_error if noise else 0.0, nz.max_error, noise_rng)
        self.checker = CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds,
                                        sc.margin, sc.q_min, sc.q_max)
        self.referee = Referee(sc.shape, self.checker, robot_radius=scen.robot_radius)
        self.sensor = Sensor(scen.world.obstacles, scen.world.sensing_range)
        self.faults = sorted(f for f in faults
                             if f.robot == HOLDER or 0 <= f.robot < scen.team.robots)
        self.t = 0.0
        self.k = 0

    @classmethod
    def of(cls, scen: Scenario, seed: int, faults: Iterable[FaultSpec] = ()) -> WorldSim:
        """The truth a distributed run of ``scen`` with ``seed`` starts from."""
        draws = mission_draws(scen, seed)
        return cls(scen, draws.positions.copy(), np.random.default_rng(draws.noise_seed),
                   faults=faults)

    def due_faults(self, holder: int) -> list[FaultSpec]:
        """The scripted faults due at ``t`` (removed from the schedule), ``holder@T`` resolved
        to ``holder``, the robot that holds the token now."""
        due = []
        while self.faults and self.faults[0].t <= self.t + 1e-9:
            f = self.faults.pop(0)
            due.append(FaultSpec(f.t, holder, f.kind) if f.robot == HOLDER else f)
        return due

    def sense(self, ring: list[int]) -> Sensed:
        """Tick ``k``'s noisy positions (drawn in ring order) and the obstacles each live robot
        senses (from its true position)."""
        return Sensed(self.p[ring] + self.noise.sample(len(ring)),
                      self.sensor.in_range(self.p[ring]))

    def judge(self, ring: list[int], plan: Plan) -> tuple[np.ndarray, TickMeasure]:
        """The true shape ``τ(t)`` and the referee's measure of the truth against it."""
        q, _, _ = plan.state(np.array(self.t))
        return q, self.referee.measure(self.t, q, self.p, ring)

    def observe(self, ring: list[int], plan: Plan) -> TickOut:
        """Tick ``k`` whole: :meth:`sense`, then :meth:`judge`."""
        s = self.sense(ring)
        q, m = self.judge(ring, plan)
        return TickOut(self.k, self.t, list(ring), s.est, s.seen, q, m)

    def advance(self, ring: list[int], w: np.ndarray) -> None:
        """Integrate the ring's held commands ``w (len(ring), 2)`` over one ``dt`` (RK4)."""
        w = np.asarray(w, float).reshape(-1, 2)
        self.p[ring] = step_robots(self.p[ring], w, self.scen.world.dt, self.scen.team.v_max)
        self.t = round(self.t + self.scen.world.dt, 9)
        self.k += 1
