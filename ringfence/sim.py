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
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from agent.controller import control
from agent.planning import (
    first_plan,
    gains_of,
    lower_bound,
    rrt_settings,
    start_round,
    take_improvement,
)
from agent.rrt import DimtRRT
from world.collision import CollisionChecker
from world.config import Scenario
from world.mission import at_goal, initial_positions
from world.motion import step_robots
from world.noise import LocalizationNoise
from world.referee import Referee
from world.runfiles import PlanEntry
from world.trajectory import Plan

__all__ = ["Simulation", "SimResult", "first_plan", "gains_of", "initial_positions",
           "lower_bound", "rrt_settings"]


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
        self.plans: list[PlanEntry] = []  # every committed plan, oldest first (plans.json)
        self.rows: list[tuple] = []
        self.record = record
        self.faults = sorted(scen.faults, key=lambda f: f.at)
        self.pending: float | None = None  # t_root of the round being grown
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
        self.plans.append(PlanEntry([0, 0, "sim"], self.t, plan, "first"))
        self.events.append({"t": self.t, "kind": "plan_committed", "cost": plan.cost(),
                            "reason": "first", "author": "sim", "iterations": iters, "wall": wall})
        self.next_round = self.t
        return True

    def _planning_round(self) -> None:
        """Algorithm 2 for a team of one: root at τ.next_node(t + round), commit at t + round."""
        cfg = self.scen.planner
        if self.pending is not None:
            t_root = self.pending
            self.pending = None
            new = take_improvement(self.planner, self.plan, t_root)
            if new is not None:
                old = self.plan.tf
                self.plan = new
                self.improvements += 1
                self.plans.append(PlanEntry([0, self.improvements, "sim"], t_root, new,
                                            "improve"))
                self.events.append({"t": self.t, "kind": "plan_committed", "author": "sim",
                                    "reason": "improve", "cost": self.plan.tf,
                                    "improvement": old - self.plan.tf})
        t_root = start_round(self.planner, self.plan, self.t, cfg.round)
        if t_root is None:
            return
        self.planner.grow(cfg.iterations_per_round, bound=self.plan.tf - t_root)
        self.pending = t_root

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
            self.rows.extend(m.rows())
        self.p[idx] = step_robots(self.p[idx], cmd.w, dt, scen.team.v_max)
        self.t = round(self.t + dt, 9)

    def at_goal(self) -> bool:
        return at_goal(self.plan, self.t, self.scen.shape)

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
        robots = self.referee.final_errors()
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
