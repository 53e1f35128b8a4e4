"""The planning teams ``ringfence sim`` can fly with (:class:`ringfence.sim.Simulation`): each is
the sim's port of the world's tick pipeline (:class:`world.tick.TickPort`, the in-process half
both share in :class:`InProcess`: a fault kills at once).

- :class:`RobotTeam` (``--planner team``, the default): the robots' own decision cores
  (:class:`core.team.robot.RobotCore`, as in ``ringfence run``) over the in-process ring
  :class:`core.team.memnet.MemNet`, on a virtual clock; the world's intake
  (:class:`world.intake.Intake`) takes their messages and its lockstep tick gate
  (:class:`world.gate.LockstepGate`) says when a tick is complete: the robots run until every live
  one answered it, holds the plans that switch before the next tick and has nothing left to do.
  Sensing, unknown obstacles, e-stops, the token and the convergecast are the robots'.
- :class:`SingleTree` (``--planner single``): the fast baseline, one tree planning for the
  whole team over a perfect network (it knows every obstacle), the controller run for all
  robots at once. It answers a tick as it goes out, for every robot, and reports no plans (no
  intake: what it follows is its own plan).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from core.model.config import Scenario
from core.model.mission import team_view
from core.model.trajectory import Plan
from core.planner.knowledge import Knowledge
from core.planner.planning import first_plan
from core.planner.rounds import RoundPlanner
from core.team.clock import CPU_CLOCK, RobotConfig, VirtualTime
from core.team.controller import control, gains_of
from core.team.memnet import MemNet
from core.team.robot import Hooks, RobotCore
from core.team.stats import FAILSAFES
from core.wire import messages as msg
from core.wire.codec import WireError
from core.wire.events import EventKind
from core.wire.messages import PlanId
from runtime.faults import FaultSpec
from world.gate import LockstepGate
from world.intake import Intake
from world.runfiles import PlanEntry, plans_of
from world.tick import IntakeView

STALL_STEP = 0.01  # s of virtual time the clock moves on when every robot waits
# s of virtual time a tick may stall before the world goes on: the world's tick_deadline (a
# failsafe, counted), longer than any robot's failsafe wait (core.team.clock.RobotConfig)
STALL_LIMIT = 10.0
EPOCH = 100.0  # virtual clock at mission time 0 (the start-up happens before it)


class InProcess:
    """The sim's half of the tick port, the same for both teams: a fault kills the robot at
    once (event ``robot_failed``), one that cannot be applied is skipped without a word, and
    nothing stops a mission early."""

    record: Callable[[dict[str, Any]], None]

    def kill(self, rid: int) -> None:
        raise NotImplementedError

    def fault(self, f: FaultSpec) -> None:
        self.kill(f.robot)
        self.record({"kind": EventKind.ROBOT_FAILED, "robot": f.robot})

    def fault_skipped(self, f: FaultSpec, why: str) -> None:
        """(the sim says nothing)"""

    def stopped(self) -> bool:
        return False

    def failsafes(self) -> list[dict[str, int] | None]:
        """Each robot's lockstep failsafes that fired (none: the single tree waits for
        nothing)."""
        return []


class RobotTeam(IntakeView, InProcess):
    """Every robot's decision core over one :class:`MemNet`, the world's intake and lockstep
    tick gate taking their answers; see the module docstring."""

    def __init__(self, scen: Scenario, seed: int, planner_seed: int, holder: int,
                 event: Callable[[dict[str, Any]], None], now: Callable[[], float],
                 cfg: RobotConfig | None = None) -> None:
        self.scen, self.record, self.mission_t = scen, event, now
        self.roster = list(range(scen.team.robots))
        self.time = VirtualTime()
        view = team_view(scen)
        self.net = MemNet(self.roster, time=self.time.monotonic,
                          ctx=msg.Ctx(self.roster, msg.PlanLimits.of_scenario(view)))
        self._progress: Callable[[int], None] | None = None  # (while a first plan is searched)
        hooks = Hooks(planning=self._planning)
        self.cores = {r: RobotCore(view, self.net.nodes[r], seed=seed, planner_seed=planner_seed,
                                   cfg=cfg or RobotConfig(), time=self.time, hooks=hooks)
                      for r in self.roster}
        self.intake = Intake(scen, self.roster, holder)
        self.gate = LockstepGate(self.roster, scen.world.dt, tick_deadline=STALL_LIMIT)
        self.k = -1
        self._reasons: dict[tuple[int, ...], str | None] = {}  # plan id -> why committed

    @property
    def planner(self) -> Any:
        """The first token holder's tree (it plans the first τ)."""
        core = next(c for c in self.cores.values() if c.team.holder == c.me)
        return core.team.rounds.tree

    @property
    def plan(self) -> Plan | None:
        """The committed plan as the world's referee takes it (:meth:`Intake.committed`)."""
        rec = self.intake.committed()
        return None if rec is None else rec.plan

    def start(self, progress: Callable[[int], None] | None) -> bool:
        """Send ``start``; run until every robot holds the first plan (False: none found)."""
        self._progress = progress
        for core in self.cores.values():
            self.net.to_robot(core.me, msg.START, msg.Start(core.team.holder,
                                                             tuple(self.roster)).to_body(), 0)
        self._run(self._first_plan_everywhere)  # (the holder commits τ, or hold: searching)
        return self._first_plan_everywhere()

    def _planning(self, done: int) -> None:
        if self._progress is not None:
            self._progress(done)

    def _first_plan_everywhere(self) -> bool:
        return self.intake.committed() is not None  # (every live robot holds it)

    def send(self, k: int, t: float, ring: list[int], est: np.ndarray,
             obs: list[Any]) -> None:
        """Tick ``k``: every live robot gets its position and obstacles (at virtual time
        ``EPOCH + t``)."""
        self.k = k
        self.time.advance_to(EPOCH + t)
        self.gate.begin(k, t, self.time.now)
        for i, r in enumerate(ring):
            self.net.to_robot(r, msg.TICK, msg.Tick(k, t, est[i], obs[i],
                                                    self.gate.late_prev).to_body(), k)

    def collect(self, k: int, t: float, ring: list[int]) -> None:
        """Run the robots until the world's lockstep tick gate has all it waits for and nothing
        is left to do."""
        # As in a run, where the world's ticks go out at once: every robot takes its tick
        # before the relays the others send while taking theirs reach it; and after a kill
        # (the world kills, then ticks) before the ring learns of the death.
        for r in ring:
            self.cores[r].step(self.net.nodes[r].poll_world())
            self._drain()
        if self.net.killed():
            self.net.rewire()
        self._run(self._answered)

    def lose(self, delay: Callable[[int, int, str, int], float]) -> None:
        """Relay copies go through ``delay`` (``inf``: lost; :mod:`ringfence.simloss`)."""
        self.net.delay = delay

    def kill(self, rid: int) -> None:
        self.intake.fail(rid, "kill", self.mission_t(), None)
        self.net.kill(rid, rewire=False)  # (the ring rewires once the tick is out)

    def failsafes(self) -> list[dict[str, int] | None]:
        return [{name: c.stats.failsafes[name] for name in FAILSAFES}
                for c in self.cores.values()]

    def stop(self, reason: str) -> None:
        """The mission is over: every robot is told (and takes its final state)."""
        self.intake.ending = True
        for r in self.ring():
            self.net.to_robot(r, msg.STOP, {"reason": reason}, self.k + 1)
            self.cores[r].step(self.net.nodes[r].poll())
        self._drain()

    # ------------------------------------------------------------------ scheduling

    def _answered(self) -> bool:
        """The world's lockstep tick gate: every live robot answered tick k, knows every sensed
        obstacle and holds the newest plan."""
        ledger = self.intake.ledger
        wait = self.gate.next(self.ring(), self.intake.answers, ledger, self.time.now, False,
                               self.intake.sightings)
        for kind, fields in self.gate.take_events():
            self.record({"kind": kind, **fields})
        return wait is None

    def _pending(self) -> bool:
        return any(self.net.nodes[r].pending() for r in self.ring())

    def _run(self, done: Callable[[], bool]) -> None:
        """Step the live robots in ring order until ``done`` and nothing is left to do;
        when every robot waits, the virtual clock moves on (its time-outs are real)."""
        start = self.time.now
        while True:
            sent = self.net.sent
            busy = False
            for r in self.ring():
                node, core = self.net.nodes[r], self.cores[r]
                if node.pending() or core.busy():
                    busy = True
                    core.step(node.poll())
                self._drain()
            if not busy and not self._pending() and done():
                return
            if self.net.sent == sent and not self._pending():
                for r in self.ring():  # nothing moves: let the clock run (the time-outs)
                    self.cores[r].step(self.net.nodes[r].poll())
                self._drain()
                if not self._pending() and done():
                    return
                if self.time.now - start > STALL_LIMIT:
                    return  # (the gate said why: tick_deadline, plan_barrier_timeout)
                self.time.advance_to(self.time.now + STALL_STEP)

    def _drain(self) -> None:
        """The robots' messages to the world, taken by the world's intake."""
        out, self.net.to_world = self.net.to_world, []
        for rid, m in out:
            try:
                notes = self.intake.handle(rid, m, k=self.k, t=self.mission_t(),
                                           now=self.time.now)
            except WireError as err:
                self.intake.dropped(rid, err.reason.value)
                continue
            for n in notes:
                kind = n.ev["kind"]
                if kind == EventKind.PLAN_COMMITTED:
                    self._reasons[tuple(n.ev["plan"])] = n.ev.get("reason")
                self.record(n.ev)

    def plan_entries(self) -> list[PlanEntry]:
        """Every committed plan, oldest first (plans.json)."""
        return [dataclasses.replace(e, reason=self._reasons.get(tuple(e.id)))
                for e in plans_of(self.intake.ledger)]


class SingleTree(InProcess):
    """One tree for the team (``iterations`` per round), perfect network; see the module
    docstring."""

    def __init__(self, scen: Scenario, holder: int, planner_seed: int,
                 event: Callable[[dict[str, Any]], None], iterations: int | None = None,
                 plan: Plan | None = None) -> None:
        budget = iterations or scen.planner.iterations_per_round
        self.scen = dataclasses.replace(scen, planner=dataclasses.replace(
            scen.planner, iterations_per_round=budget))
        self.record, self.holder = event, holder
        self.rounds = RoundPlanner(self.scen, planner_seed, Knowledge(self.scen))
        self.planner = self.rounds.tree
        self.plan = plan
        self.reason = "first"  # of the plan followed ("hold": no plan yet, searching)
        self.plan_id = PlanId(0, 0, holder)
        self.lead = 2 * scen.world.dt  # as a lockstep run
        self.gains = gains_of(scen)
        self.next_round = 0.0
        self.entries: list[PlanEntry] = []
        self._w: dict[int, np.ndarray] = {}
        self.ledger = None  # (no plan reports: one tree, the whole team follows its plan)
        self.alive = list(range(scen.team.robots))

    def start(self, progress: Callable[[int], None] | None) -> bool:
        """The first plan, or (budget out) ``hold`` at x_0 and keep searching round by round."""
        plan, iters, wall = first_plan(self.planner, self.scen, 0.0, progress)
        reason = "first"
        if plan is None:
            self.record({"t": 0.0, "kind": EventKind.NO_PLAN, "iterations": iters})
            plan, reason = Plan.rest(0.0, self.scen.shape.start), "hold"
        self.plan, self.reason = plan, reason
        self.entries.append(PlanEntry([0, 0, self.holder], 0.0, plan, reason))
        self.record({"t": 0.0, "kind": EventKind.PLAN_COMMITTED, "cost": plan.cost(),
                     "author": self.holder, "reason": reason, "iterations": iters,
                     "wall": wall})
        return True

    def ring(self) -> list[int]:
        return list(self.alive)

    def holder_now(self) -> int:
        return self.holder

    def committed(self) -> tuple[PlanId, Plan]:
        assert self.plan is not None
        return self.plan_id, self.plan

    def send(self, k: int, t: float, ring: list[int], est: np.ndarray,
             obs: list[Any]) -> None:
        """The tick answered at once: the round if one ends now, every robot's command."""
        if t + 1e-9 >= self.next_round:
            self._round(t)
            self.next_round += self.scen.planner.round
        assert self.plan is not None
        q, qd, _ = self.plan.state(np.array(t))
        shape = self.scen.shape.shape
        _, phi = shape.to_body(est, q)
        cmd = control(shape, est, np.roll(phi, 1), np.roll(phi, -1), q, qd, self.gains,
                      n=len(ring))
        self._w = dict(zip(ring, np.asarray(cmd.w).reshape(-1, 2), strict=True))

    def collect(self, k: int, t: float, ring: list[int]) -> None:
        """(answered as it went out)"""

    def _round(self, t: float) -> None:
        """End the round (commit τ* if cheaper), start the next on τ, grow it all at once."""
        rnd = int(round(t / self.scen.planner.round))
        rp = self.rounds
        assert self.plan is not None
        if rp.rnd >= 0:
            if self.scen.planner.budget != "cpu":
                rp.grow_rest()
            cand = rp.finish(self.plan, t, self.lead)
            if cand is not None:
                old = math.inf if self.reason == "hold" else self.plan.tf
                self.reason = "first" if self.reason == "hold" else "improve"
                self.plan = cand.plan
                self.plan_id = PlanId(0, self.plan_id.seq + 1, self.holder)
                self.entries.append(PlanEntry(self.plan_id.to_wire(), cand.t_switch,
                                              cand.plan, self.reason))
                self.record({"t": t, "kind": EventKind.PLAN_COMMITTED, "author": self.holder,
                             "reason": self.reason, "round": rnd, "cost": self.plan.tf,
                             "improvement": None if math.isinf(old) else old - self.plan.tf,
                             "t_switch": cand.t_switch})
        rp.start(self.plan, self.plan_id, t, rnd, self.lead)
        if self.scen.planner.budget == "cpu":  # the round's CPU, all at once
            rp.grow_for(CPU_CLOCK() + self.scen.planner.round, clock=CPU_CLOCK)
        else:
            rp.grow_rest()
        if self.reason == "hold":
            tree = rp.tree
            self.record({"t": t, "kind": EventKind.PLANNING, "iterations": tree.stats.iterations,
                         "nodes": tree.tree.size, "elapsed": t})

    def rounds_from(self, t: float) -> None:
        """The next round ends at mission time ``t`` (inf: no planning, the plan as it is)."""
        self.next_round = t

    def commands(self, ring: list[int]) -> np.ndarray:
        return np.array([self._w[r] for r in ring]).reshape(-1, 2)

    def followed(self, ring: list[int], k: int) -> dict[int, tuple[PlanId, Plan]]:
        """Every robot follows the one plan."""
        assert self.plan is not None
        return {r: (self.plan_id, self.plan) for r in ring}

    def kill(self, rid: int) -> None:
        self.alive.remove(rid)
        self._w.pop(rid, None)

    def stop(self, reason: str) -> None:
        """(nothing to tell)"""

    def plan_entries(self) -> list[PlanEntry]:
        return self.entries
