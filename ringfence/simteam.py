"""The planning teams ``ringfence sim`` can fly with (:class:`ringfence.sim.Simulation`).

- :class:`RobotTeam` (``--planner team``, the default): the robots' own decision cores
  (:class:`core.team.robot.RobotCore`, as in ``ringfence run``) over the in-process ring
  :class:`core.team.memnet.MemNet`, on a virtual clock, scheduled like a lockstep world: each
  tick goes out, then the robots run until every live one answered it, holds the plans that
  switch before the next tick and has nothing left to do. Sensing, unknown obstacles, e-stops,
  the token and the convergecast are the robots'.
- :class:`SingleTree` (``--planner single``): the fast baseline, one tree planning for the
  whole team over a perfect network (it knows every obstacle), the controller run for all
  robots at once.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.model.config import Scenario
from core.model.mission import team_view
from core.model.trajectory import Plan
from core.planner.knowledge import Knowledge
from core.planner.planning import first_plan
from core.planner.rounds import RoundPlanner
from core.team.clock import RobotConfig, VirtualTime
from core.team.controller import control, gains_of
from core.team.memnet import MemNet
from core.team.robot import RobotCore
from core.wire import messages as msg
from core.wire.messages import PlanId, PlanLimits
from world.ledger import Ledger
from world.runfiles import PlanEntry

STALL_STEP = 0.01  # s of virtual time the clock moves on when every robot waits
STALL_LIMIT = 5.0  # s of virtual time a tick may stall before the world goes on (a deadline)
EPOCH = 100.0  # virtual clock at mission time 0 (the start-up happens before it)


@dataclass
class View:
    """What the world knows of one robot (the fields of ``world.server.RobotView`` it uses)."""

    live: bool = True
    w: np.ndarray = field(default_factory=lambda: np.zeros(2))  # held command
    cmd_k: int = -1
    cmd_plan: PlanId | None = None
    plan: PlanId | None = None


class RobotTeam:
    """Every robot's decision core over one :class:`MemNet`; see the module docstring."""

    def __init__(self, scen: Scenario, seed: int, planner_seed: int,
                 event: Callable[[dict[str, Any]], None], now: Callable[[], float],
                 cfg: RobotConfig | None = None) -> None:
        self.scen, self.record, self.mission_t = scen, event, now
        self.roster = list(range(scen.team.robots))
        self.limits = PlanLimits.of(scen.shape)
        self.time = VirtualTime()
        self.net = MemNet(self.roster, time=self.time.monotonic)
        view = team_view(scen)
        self.cores = {r: RobotCore(view, self.net.nodes[r], seed=seed, planner_seed=planner_seed,
                                   cfg=cfg or RobotConfig(), time=self.time)
                      for r in self.roster}
        self.views = {r: View() for r in self.roster}
        self.ledger = Ledger()
        self.k = -1
        self.no_plan = False  # the holder found no first plan

    @property
    def planner(self) -> Any:
        """The first token holder's tree (it plans the first τ)."""
        core = next(c for c in self.cores.values() if c.team.holder == c.me)
        return core.team.rounds.tree

    @property
    def plan(self) -> Plan | None:
        return self.ledger.plan

    def live(self) -> list[int]:
        return [r for r in self.roster if self.views[r].live]

    def start(self, progress: Callable[[int], None] | None) -> bool:
        """Send ``start``; run until every robot holds the first plan (False: none found)."""
        for core in self.cores.values():
            if progress is not None:
                serve = core.team.service
                core.team.service = lambda done, s=serve: (s(done), progress(done))
            self.net.to_robot(core.me, msg.START, msg.start_body(core.team.holder,
                                                                self.roster), 0)
        self._run(lambda: self._all_hold(self.ledger.newest) or self._no_plan())
        return self.ledger.newest is not None and self._all_hold(self.ledger.newest)

    def _no_plan(self) -> bool:
        return self.no_plan

    def tick(self, k: int, t: float, ring: list[int], est: np.ndarray,
             obs: list[Any]) -> None:
        """Tick ``k``: every live robot gets its position and obstacles; run to quiescence."""
        self.k = k
        self.time.advance_to(EPOCH + t)
        for i, r in enumerate(ring):
            self.net.to_robot(r, msg.TICK, msg.tick_body(k, t, est[i], obs[i], 0), k)
        # As in a run, where the world's ticks go out at once: every robot takes its tick
        # before the relays the others send while taking theirs reach it; and after a kill
        # (the world kills, then ticks) before the ring learns of the death.
        for r in ring:
            self.cores[r].step(self.net.nodes[r].poll_world())
            self._drain()
        if self.net.killed():
            self.net.rewire()
        self._run(self._answered)

    def commands(self, ring: list[int]) -> np.ndarray:
        return np.array([self.views[r].w for r in ring]).reshape(-1, 2)

    def kill(self, rid: int) -> None:
        self.views[rid].live = False
        self.views[rid].w = np.zeros(2)
        self.net.kill(rid, rewire=False)  # (the ring rewires once the tick is out)

    def stop(self, reason: str) -> None:
        """The mission is over: every robot is told (and takes its final state)."""
        for r in self.live():
            self.net.to_robot(r, msg.STOP, {"reason": reason}, self.k + 1)
            self.cores[r].step(self.net.nodes[r].poll())

    # ------------------------------------------------------------------ scheduling

    def _answered(self) -> bool:
        """Tick k is answered by every live robot, and the plan barrier of the world holds:
        no tick at or after τ_new's switch time until every live robot holds it."""
        live = self.live()
        if any(self.views[r].cmd_k < self.k for r in live):
            return False
        named = [self.views[r].cmd_plan for r in live if self.views[r].cmd_plan is not None]
        newest = max([*named, *([self.ledger.newest] if self.ledger.newest else [])],
                     default=None)
        if newest is None:
            return True
        rec = self.ledger.plans.get(newest)
        if rec is None:
            return False
        if rec.t_switch > self.mission_t() + self.scen.world.dt + 1e-9:
            return True
        return self._all_hold(newest)

    def _all_hold(self, pid: PlanId | None) -> bool:
        return pid is not None and all(
            self.views[r].plan is not None and self.views[r].plan >= pid for r in self.live())

    def _run(self, done: Callable[[], bool]) -> None:
        """Step the live robots in ring order until ``done`` and nothing is left to do;
        when every robot waits, the virtual clock moves on (its time-outs are real)."""
        stalled = 0.0
        while True:
            sent = self.net.sent
            busy = False
            for r in self.live():
                node, core = self.net.nodes[r], self.cores[r]
                if node.pending() or core.busy():
                    busy = True
                    core.step(node.poll())
                self._drain()
            quiet = not busy and not any(self.net.nodes[r].pending() for r in self.live())
            if quiet and done():
                return
            if self.net.sent == sent and not any(n.pending() for n in self.net.nodes.values()
                                                 if n.me in self.net.alive):
                for r in self.live():  # nothing moves: let the clock run (the time-outs)
                    self.cores[r].step(self.net.nodes[r].poll())
                self._drain()
                if done() and not any(self.net.nodes[r].pending() for r in self.live()):
                    return
                stalled += STALL_STEP
                self.time.advance_to(self.time.now + STALL_STEP)
                if stalled > STALL_LIMIT:
                    self.record({"kind": "tick_deadline", "robots": self.live()})
                    return

    def _drain(self) -> None:
        """The robots' messages to the world, as ``world.server.World`` takes them."""
        out, self.net.to_world = self.net.to_world, []
        for rid, m in out:
            v = self.views[rid]
            if m.kind == msg.CMD:
                cmd = msg.parse_cmd(m.body, self.roster)
                if v.live and self.k >= cmd.k >= v.cmd_k:
                    v.w, v.cmd_k, v.cmd_plan = cmd.w, cmd.k, cmd.plan
                    if cmd.plan is not None and (v.plan is None or cmd.plan > v.plan):
                        v.plan = cmd.plan
            elif m.kind == msg.PLAN_REPORT:
                rep = msg.parse_plan_report(m.body, self.roster, self.limits,
                                            self.ledger.known)
                rec = self.ledger.plan_report(rid, rep)
                if v.plan is None or rep.id > v.plan:
                    v.plan = rep.id
                if self.ledger.check_everywhere(rec, self.live(), self.time.now):
                    self.record({"kind": "plan_everywhere", "plan": rep.id.to_wire()})
            elif m.kind == msg.EVENT:
                ev = msg.parse_event(m.body)
                if ev["t"] < 0:
                    ev["t"] = self.mission_t()
                self.no_plan = self.no_plan or ev["kind"] == "no_plan"
                self.record({**ev, "robot_from": rid})

    def plan_entries(self) -> list[PlanEntry]:
        """Every committed plan, oldest first (plans.json)."""
        events = {tuple(e["plan"]): e for e in self.ledger.events
                  if e["kind"] == "plan_committed"}
        out = []
        for pid in sorted(self.ledger.plans):
            rec = self.ledger.plans[pid]
            reason = events.get(tuple(pid.to_wire()), {}).get("reason", "improve")
            out.append(PlanEntry(pid.to_wire(), rec.t_switch, rec.plan, reason))
        return out


class SingleTree:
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
        self.plan_id = PlanId(0, 0, holder)
        self.lead = 2 * scen.world.dt  # as a lockstep run
        self.gains = gains_of(scen)
        self.next_round = 0.0
        self.entries: list[PlanEntry] = []
        self._w: dict[int, np.ndarray] = {}

    def start(self, progress: Callable[[int], None] | None) -> bool:
        plan, iters, wall = first_plan(self.planner, self.scen, 0.0, progress)
        if plan is None:
            self.record({"t": 0.0, "kind": "no_plan", "iterations": iters})
            return False
        self.plan = plan
        self.entries.append(PlanEntry([0, 0, self.holder], 0.0, plan, "first"))
        self.record({"t": 0.0, "kind": "plan_committed", "cost": plan.cost(),
                     "author": self.holder, "reason": "first", "iterations": iters,
                     "wall": wall})
        return True

    def tick(self, k: int, t: float, ring: list[int], est: np.ndarray,
             obs: list[Any]) -> None:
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

    def _round(self, t: float) -> None:
        """End the round (commit τ* if cheaper), start the next on τ, grow it all at once."""
        rnd = int(round(t / self.scen.planner.round))
        rp = self.rounds
        assert self.plan is not None
        if rp.rnd >= 0:
            rp.grow_rest()
            cand = rp.finish(self.plan, t, self.lead)
            if cand is not None:
                old = self.plan.tf
                self.plan = cand.plan
                self.plan_id = PlanId(0, self.plan_id.seq + 1, self.holder)
                self.entries.append(PlanEntry(self.plan_id.to_wire(), cand.t_switch,
                                              cand.plan, "improve"))
                self.record({"t": t, "kind": "plan_committed", "author": self.holder,
                             "reason": "improve", "round": rnd, "cost": self.plan.tf,
                             "improvement": old - self.plan.tf, "t_switch": cand.t_switch})
        rp.start(self.plan, self.plan_id, t, rnd, self.lead)
        rp.grow_rest()

    def commands(self, ring: list[int]) -> np.ndarray:
        return np.array([self._w[r] for r in ring]).reshape(-1, 2)

    def kill(self, rid: int) -> None:
        self._w.pop(rid, None)

    def stop(self, reason: str) -> None:
        """(nothing to tell)"""

    def plan_entries(self) -> list[PlanEntry]:
        return self.entries
