"""In-process simulation: the same core (planner, controller, world model, referee) in one loop.

It is the fast path for tests and batch runs and the baseline the distributed system is compared
to. One planner plays the whole team: it knows every obstacle from the start (known and unknown
alike: there is no sensing or e-stop here; that is the distributed system's job). Robots run the
controller at every tick on their own noisy position and their ring neighbours' angles (as those
neighbours estimate them); the world integrates the held commands with RK4 at ``world.dt``.
Scripted failures drop a robot; its neighbours become neighbours.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from agent import dimt
from agent.controller import Gains, control
from agent.rrt import DimtRRT, RRTSettings
from world.collision import CollisionChecker
from world.config import Scenario
from world.motion import step_robots
from world.noise import LocalizationNoise
from world.referee import Referee
from world.trajectory import Plan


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


def gains_of(scen: Scenario) -> Gains:
    t = scen.team
    return Gains(omega=t.omega, k_rho=t.k_rho, k_phi=t.k_phi, v_max=t.v_max)


def rrt_settings(scen: Scenario) -> RRTSettings:
    p = scen.planner
    return RRTSettings(step=p.step, goal_bias=p.goal_bias, max_nodes=p.max_nodes,
                       goal_tolerance=scen.shape.goal_tolerance)


def lower_bound(scen: Scenario) -> float:
    """Obstacle-free DIMT time from start to goal (rest to rest)."""
    sc = scen.shape
    z = np.zeros_like(sc.start)
    return float(dimt.sync_time(sc.start, z, sc.goal, z, sc.v_max, sc.a_max))


def first_plan(planner: DimtRRT, scen: Scenario, start_t: float = 0.0,
               progress: Callable[[int], None] | None = None) -> tuple[Plan | None, int, float]:
    """Grow from the start until a first solution or ``first_plan_budget`` iterations.

    Returns ``(plan, iterations, wall seconds)``.
    """
    sc = scen.shape
    planner.reset(start_t, sc.start, np.zeros_like(sc.start))
    budget = scen.planner.first_plan_budget
    t0 = time.perf_counter()
    done = 0
    plan = None
    while plan is None and done < budget:
        k = min(100, budget - done)
        plan = planner.grow(k)
        done += k
        if progress:
            progress(done)
    return plan, planner.stats.iterations, time.perf_counter() - t0


@dataclass
class SimResult:
    summary: dict
    rows: list[tuple] = field(default_factory=list)


class Simulation:
    """One mission, stepped tick by tick (``step()``) or run to the end (``run()``)."""

    def __init__(self, scen: Scenario, seed: int | None = None, *, noise: bool = True,
                 record: bool = True, plan: Plan | None = None) -> None:
        self.scen = scen
        self.seed = scen.seed if seed is None else seed
        rng = np.random.default_rng(self.seed)
        self.rng_noise = np.random.default_rng(rng.integers(2**63))
        sc = scen.shape
        self.shape = sc.shape
        self.checker = CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds,
                                        sc.margin, sc.q_min, sc.q_max)
        self.referee = Referee(sc.shape, self.checker)
        self.planner = DimtRRT(self.checker, sc.v_max, sc.a_max, sc.goal, rrt_settings(scen),
                               seed=int(rng.integers(2**31)))
        self.gains = gains_of(scen)
        self.p = initial_positions(scen, rng)
        self.alive = list(range(scen.team.robots))
        nz = scen.noise
        self.noise = LocalizationNoise(nz.mean_error if noise else 0.0, nz.max_error,
                                       self.rng_noise)
        self.t = 0.0
        self.plan = plan
        self.events: list[dict] = []
        self.rows: list[tuple] = []
        self.record = record
        self.faults = sorted(scen.faults, key=lambda f: f.at)
        self.pending: tuple[float, float, np.ndarray, np.ndarray] | None = None
        self.next_round = 0.0
        self.first_plan_wall = math.nan
        self.first_plan_iterations = 0
        self.improvements = 0

    # ---------- planning ----------
    def plan_first(self, progress=None) -> bool:
        plan, iters, wall = first_plan(self.planner, self.scen, self.t, progress)
        self.first_plan_iterations, self.first_plan_wall = iters, wall
        if plan is None:
            self.events.append({"t": self.t, "kind": "no_plan", "iterations": iters})
            return False
        self.plan = plan
        self.events.append({"t": self.t, "kind": "plan_committed", "cost": plan.cost(),
                            "author": "sim", "iterations": iters, "wall": wall})
        self.next_round = self.t
        return True

    def _planning_round(self) -> None:
        """Algorithm 2 for a team of one: root at τ.next_node(t + round), commit at t + round."""
        cfg = self.scen.planner
        if self.pending is not None:
            t_root, cost_before, _, _ = self.pending
            self.pending = None
            best = self.planner.best
            if best is not None and best.t0 == t_root and best.tf < self.plan.tf - 1e-9:
                old = self.plan.tf
                self.plan = self.plan.spliced(t_root, best)
                self.improvements += 1
                self.events.append({"t": self.t, "kind": "plan_committed", "author": "sim",
                                    "cost": self.plan.tf, "improvement": old - self.plan.tf})
        if self.t + cfg.round >= self.plan.tf:
            return
        t_root, q_root, v_root = self.plan.next_node(self.t + cfg.round)
        if t_root >= self.plan.tf:
            return
        self.planner.reset(t_root, q_root, v_root)
        self.planner.grow(cfg.iterations_per_round, bound=self.plan.tf - t_root)
        self.pending = (t_root, self.plan.tf, q_root, v_root)

    # ---------- one tick ----------
    def step(self) -> None:
        scen, dt = self.scen, self.scen.world.dt
        while self.faults and self.faults[0].at <= self.t + 1e-9:
            f = self.faults.pop(0)
            if f.kill in self.alive and len(self.alive) > 1:
                self.alive.remove(f.kill)
                self.events.append({"t": self.t, "kind": "robot_failed", "robot": f.kill})
        if self.t + 1e-9 >= self.next_round:
            self._planning_round()
            self.next_round += scen.planner.round
        q, qd, _ = self.plan.state(np.array(self.t))
        ring = self.alive
        idx = np.asarray(ring)
        est = self.p[idx] + self.noise.sample(len(idx))
        _, phi_est = self.shape.to_body(est, q)
        cmd = control(self.shape, est, np.roll(phi_est, 1), np.roll(phi_est, -1), q, qd,
                      self.gains)
        m = self.referee.measure(self.t, q, self.p, ring)
        if self.record:
            for k, r in enumerate(ring):
                self.rows.append((round(self.t, 6), r, float(m.e_rho[k]), float(m.e_drho[k]),
                                  float(m.e_phi[k]), m.clearance))
        self.p[idx] = step_robots(self.p[idx], cmd.w, dt, scen.team.v_max)
        self.t = round(self.t + dt, 9)

    def at_goal(self) -> bool:
        sc = self.scen.shape
        q, _, _ = self.plan.state(np.array(self.t))
        return self.t >= self.plan.tf and bool(
            np.all(np.abs(q - sc.goal) <= sc.goal_tolerance * (1 + np.abs(sc.goal))))

    def run(self, progress: Callable[[float, Simulation], None] | None = None,
            settle: float = 0.0) -> dict:
        """Plan, then step until the goal is reached (plus ``settle`` s) or the time limit."""
        if self.plan is None and not self.plan_first():
            return self.summary(False)
        reached_at = None
        while self.t < self.scen.time_limit:
            self.step()
            if progress:
                progress(self.t, self)
            if reached_at is None and self.at_goal():
                reached_at = self.t
                self.events.append({"t": self.t, "kind": "goal_reached"})
            if reached_at is not None and self.t >= reached_at + settle:
                break
        return self.summary(reached_at is not None, reached_at)

    def summary(self, reached: bool, reached_at: float | None = None) -> dict:
        m = self.referee.last
        robots = {}
        if m is not None:
            for k, r in enumerate(m.robots):
                robots[str(r)] = {"e_rho": float(m.e_rho[k]), "e_drho": float(m.e_drho[k]),
                                  "e_phi": float(m.e_phi[k])}
        plan_cost = self.plan.cost() if self.plan is not None else None
        return {
            "scenario": self.scen.name,
            "mode": "sim",
            "seed": self.seed,
            "reached_goal": bool(reached),
            "mission_time": reached_at if reached_at is not None else self.t,
            "min_clearance": float(self.referee.min_clearance),
            "collisions": int(self.referee.collisions),
            "collision_ticks": int(self.referee.collision_ticks),
            "plan_cost": plan_cost,
            "lower_bound": lower_bound(self.scen),
            "first_plan_wall": self.first_plan_wall,
            "first_plan_iterations": self.first_plan_iterations,
            "improvements": self.improvements,
            "robots_alive": len(self.alive),
            "robots": robots,
            "events": self.events + self.referee.events,
        }
