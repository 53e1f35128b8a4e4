"""In-process simulation: the same core (planner, controller, world model, referee) in one loop.

It is the fast path for tests and batch runs and the baseline the distributed system is compared
to. It knows every obstacle from the start (known and unknown alike: there is no sensing or
e-stop here; that is the distributed system's job). Planning, two ways:

- ``team=True`` (default): every robot has its own :class:`~core.planner.rounds.RoundPlanner`
  (seeded
  as the robot processes seed theirs) and :class:`~core.team.protocol.TokenState`, and the rounds'
  bids and winners are delivered at once: the distributed protocol with a perfect network. A
  lockstep ``ringfence run`` of a scenario whose obstacles are all known gives the same plans.
- ``team=False``: one planner plays the whole team with ``iterations`` per round (default
  ``planner.iterations_per_round``; N times that is the same total compute as the team).

Robots run the controller at every tick on their own noisy position and their ring neighbours'
angles (as those neighbours estimate them); the world integrates the held commands with RK4 at
``world.dt``. Scripted failures drop a robot; its neighbours become neighbours.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import Scenario
from core.model.mission import at_goal, initial_positions, robot_seed, token_holder
from core.model.referee import Referee
from core.model.trajectory import Plan
from core.planner.knowledge import Knowledge
from core.planner.planning import first_plan, lower_bound, rrt_settings
from core.planner.rounds import Candidate, RoundPlanner
from core.team.controller import control, gains_of
from core.team.protocol import Action, Commit, Event, SendBid, SendWinner, TokenState
from core.team.ring import neighbours, on_way
from world.ledger import token_summary
from world.motion import step_robots
from world.noise import LocalizationNoise
from world.runfiles import PlanEntry

__all__ = ["Simulation", "SimResult", "first_plan", "gains_of", "initial_positions",
           "lower_bound", "rrt_settings"]


@dataclass
class SimResult:
    summary: dict
    rows: list[tuple] = field(default_factory=list)


class Simulation:
    """One mission, stepped tick by tick (``step()``) or run to the end (``run()``)."""

    def __init__(self, scen: Scenario, seed: int | None = None, *, noise: bool = True,
                 record: bool = True, plan: Plan | None = None, team: bool = True,
                 iterations: int | None = None) -> None:
        self.scen = scen
        self.seed = scen.seed if seed is None else seed
        rng = np.random.default_rng(self.seed)
        self.rng_noise = np.random.default_rng(rng.integers(2**63))
        sc = scen.shape
        self.shape = sc.shape
        self.checker = CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds,
                                        sc.margin, sc.q_min, sc.q_max)
        self.referee = Referee(sc.shape, self.checker)
        planner_seed = int(rng.integers(2**31))
        self.roster = list(range(scen.team.robots))
        self.holder = token_holder(self.seed, self.roster)
        self.team = team
        if team:
            seeds = {r: planner_seed if r == self.holder else robot_seed(self.seed, r)
                     for r in self.roster}
        else:
            budget = iterations or scen.planner.iterations_per_round
            scen = dataclasses.replace(scen, planner=dataclasses.replace(
                scen.planner, iterations_per_round=budget))
            seeds = {self.holder: planner_seed}
        self.rounds = {r: RoundPlanner(scen, sd, Knowledge(scen))
                       for r, sd in seeds.items()}
        self.tokens = {r: TokenState(r, self.roster, self.holder, retry=2 * scen.planner.round)
                       for r in seeds}
        self.planner = self.rounds[self.holder].tree
        self.plan_id = (0, 0, self.holder)
        self.lead = 2 * scen.world.dt  # as a lockstep run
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
        self.plans.append(PlanEntry([0, 0, self.holder], self.t, plan, "first"))
        self.events.append({"t": self.t, "kind": "plan_committed", "cost": plan.cost(),
                            "author": self.holder, "reason": "first", "iterations": iters,
                            "wall": wall})
        self.next_round = self.t
        return True

    def _planning_round(self) -> None:
        """Algorithm 2 for every robot at a round boundary, bids delivered at once.

        Each live robot ends its round (an offer), the token protocol runs to quiescence over a
        perfect network, the winner's τ* is committed, and every robot starts the next round
        on the committed τ (a fresh tree rooted at ``τ.next_node(t + round + lead)``), growing
        its full budget at once.
        """
        rnd = int(round(self.t / self.scen.planner.round))
        live = [r for r in self.alive if r in self.rounds] if self.team else [self.holder]
        cands: dict[int, Candidate] = {}
        for r in live:
            rp = self.rounds[r]
            if rp.rnd >= 0:
                rp.grow_rest()
                c = rp.finish(self.plan, self.t, self.lead)
                if c is not None:
                    cands[r] = c
        base_cost = self.rounds[live[0]].cost(self.plan)
        queue = []
        for r in live:
            c = cands.get(r)
            queue += [(r, a) for a in self.tokens[r].end_round(
                rnd, self.plan_id, None if c is None else c.cost, base_cost, live, t=self.t,
                deadline=math.inf)]
        self._deliver(queue, live, cands, rnd)
        for r in live:
            self.rounds[r].start(self.plan, self.plan_id, self.t, rnd, self.lead)
            self.rounds[r].grow_rest()

    def _commit(self, author: int, cand: Candidate, rnd: int) -> None:
        old = self.plan.tf
        epoch = self.tokens[author].epoch
        seq = self.plan_id[1] + 1 if self.plan_id[0] == epoch else 0
        self.plan, self.plan_id = cand.plan, (epoch, seq, author)
        self.plans.append(PlanEntry(list(self.plan_id), cand.t_switch, cand.plan, "improve"))
        self.improvements += 1
        self.events.append({"t": self.t, "kind": "plan_committed", "author": author,
                            "reason": "improve", "round": rnd, "cost": self.plan.tf,
                            "improvement": old - self.plan.tf, "t_switch": cand.t_switch})

    def _deliver(self, queue: list[tuple[int, Action]], live: list[int],
                 cands: dict[int, Candidate], rnd: int) -> None:
        """Run the token protocol to quiescence over a perfect network: every relay reaches
        every other live robot at once (a bid: the live robots on its way to its holder, as in
        ``ringfence run``); a commit takes the author's candidate of the round."""
        while queue:
            r, a = queue.pop(0)
            if isinstance(a, SendBid):
                for o in live:
                    if o != r and (a.to is None or on_way(self.roster, r, a.to, o)):
                        queue += [(o, x) for x in self.tokens[o].on_bid(a.bid, r)]
            elif isinstance(a, SendWinner):
                for o in live:
                    if o != r:
                        queue += [(o, x) for x in self.tokens[o].on_winner(a.winner)]
            elif isinstance(a, Commit) and r in cands:
                self._commit(r, cands[r], rnd)
            elif isinstance(a, Event):
                self.events.append({"t": self.t, "kind": a.kind, "robot_from": r, **a.fields})

    def _failed(self, rid: int) -> None:
        """Robot ``rid`` is gone: the ring closes, the token is regenerated if it held it."""
        self.alive.remove(rid)
        if not self.team:
            return
        live = [r for r in self.alive if r in self.tokens]
        rnd = max(0, int(round(self.t / self.scen.planner.round)))
        for r in live:
            prev, _ = neighbours(self.roster, r, self.alive)
            self._deliver([(r, a) for a in self.tokens[r].check_ring(prev, rnd=rnd)], live, {},
                          rnd)

    # ---------- one tick ----------
    def step(self) -> None:
        scen, dt = self.scen, self.scen.world.dt
        while self.faults and self.faults[0].at <= self.t + 1e-9:
            f = self.faults.pop(0)
            if f.kill in self.alive and len(self.alive) > 1:
                self._failed(f.kill)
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
                      self.gains, n=len(ring))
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
            "winding": self.referee.last.winding if self.referee.last else None,
            "winding_ticks": int(self.referee.winding_ticks),
            "plan_cost": plan_cost,
            "lower_bound": lower_bound(self.scen),
            "first_plan_wall": self.first_plan_wall,
            "first_plan_iterations": self.first_plan_iterations,
            "improvements": self.improvements,
            "estops": 0,
            "plan_authors": sorted({e["author"] for e in self.events
                                    if e["kind"] == "plan_committed"
                                    and e.get("reason") == "improve"}),
            "token": token_summary(self.events, self.holder),
            "robots_alive": len(self.alive),
            "robots": robots,
            "events": self.events + self.referee.events,
        }
