"""One robot of the team: Algorithms 2 and 3 over a :class:`~agent.net.RingNode`.

The robot knows the scenario as the team does (:func:`world.mission.team_view`: known obstacles
only), its own noisy position (from the world, every tick) and what its two ring neighbours
publish. Per tick ``k`` at mission time ``t``:

1. take the world's tick: the noisy position ``p̂_i`` and the obstacles in sensing range; an
   obstacle it did not know is learnt and relayed as ``O_new`` (Algorithm 2, line 7);
2. at a round boundary, end the round (the token holder commits its ``τ*`` if it is cheaper:
   line 10) and re-root the tree at ``τ.next_node()`` (line 21);
3. publish its state ``φ_i`` (its angle around ``τ(t)``) and its plan id to its neighbours;
4. read its neighbours' ``φ_{i−1}, φ_{i+1}`` (in ``lockstep`` it waits, bounded, for their
   state of the same tick, so the outcome does not depend on scheduling), run the controller
   (Eq. 8–10) and answer the world with the velocity command ``w_i``;
5. until the next tick, grow its DIMT-RRT tree (the round's iteration budget, spread over the
   round's ticks).

Team-wide messages arrive by relay (Algorithm 3): ``τ_new`` is adopted when its id is newer;
``O_new`` extends ``O``; ``failure`` updates the membership view; bids and winners are parsed
and kept for the planning loop of the next issue. Every message is validated; a bad one is
dropped and counted and never changes the plan.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agent.controller import control
from agent.knowledge import Knowledge
from agent.net import NeighbourState, PollResult, RelayMessage, RewireEvent, RingNode
from agent.planning import first_plan, gains_of, rrt_settings, start_round, take_improvement
from agent.rrt import DimtRRT
from viz.hooks import AgentViz
from world import messages as msg
from world.config import Scenario
from world.messages import PlanId, PlanLimits
from world.mission import robot_seed, token_holder
from world.perimeter import wrap_pos
from world.trajectory import Plan
from world.wire import DropReason, WireError

EXIT_WAIT = 5.0  # s to wait, after bye, for the world's exit (every robot has stopped)
HELLO_PERIOD = 0.2  # s, until the first tick
REPUBLISH_PERIOD = 0.03  # s, re-send this tick's state while a neighbour still waits for it
HEARTBEAT_PERIOD = 0.1  # s, state published before the first tick (links get confirmed)
RESEND_AFTER = 0.3  # s a neighbour must lag behind my plan before I relay it again
RESEND_PERIOD = 1.0  # s between two such re-relays


@dataclass
class RobotConfig:
    """Run-time knobs of one robot (the scenario holds the rest)."""

    clock: str = "lockstep"  # "lockstep" | "realtime"
    nb_wait: float = 0.5  # lockstep: longest wait (s) for a neighbour's state of this tick
    switch_lead: float = 0.0  # extra time (s) between a round's end and the splice of τ*
    grow_fraction: float = 0.4  # realtime: share of a tick the tree may grow for
    idle_timeout: float = 60.0  # s without any tick once the mission runs: the world is gone
    parent_pid: int | None = None  # exit when this process is gone


@dataclass
class RobotStats:
    ticks: int = 0
    skipped_ticks: int = 0
    nb_timeouts: int = 0
    plans_adopted: int = 0
    plans_late: int = 0
    commits: int = 0
    would_bid: int = 0  # rounds that ended with an improvement of a non-holder
    resends: int = 0
    obstacles_sensed: int = 0
    obstacles_learnt: int = 0
    iterations: int = 0
    rejected: Counter[str] = field(default_factory=Counter)  # relays dropped, by kind


class Robot:
    """The decision loop of robot ``node.me``; drive it with :meth:`run`."""

    def __init__(self, scen: Scenario, node: RingNode, *, seed: int, planner_seed: int,
                 cfg: RobotConfig | None = None, viz: AgentViz | None = None) -> None:
        self.viz = viz or AgentViz()  # Rerun logging of my view (a no-op when off)
        self.scen = scen
        self.node = node
        self.me = node.me
        self.roster = list(node.roster)
        self.cfg = cfg or RobotConfig()
        self.seed = seed
        self.holder = token_holder(seed, self.roster)
        self.has_token = self.holder == self.me
        sc = scen.shape
        self.shape = sc.shape
        self.limits = PlanLimits.of(sc)
        self.gains = gains_of(scen)
        self.knowledge = Knowledge(scen)
        seed_tree = planner_seed if self.has_token else robot_seed(seed, self.me)
        self.planner = DimtRRT(self.knowledge.checker, sc.v_max, sc.a_max, sc.goal,
                               rrt_settings(scen), seed=seed_tree)
        self.plan: Plan | None = None
        self.plan_id: PlanId | None = None
        self.epoch = 0
        self.failed: set[int] = set()
        self.bids: list[msg.Bid] = []
        self.winners: list[msg.Winner] = []
        self.stats = RobotStats()
        self.stop_reason: str | None = None
        self.final_report: dict[str, Any] | None = None  # taken when the mission stops
        self._exit = False
        self.terminate = False
        dt = scen.world.dt
        ticks_per_round = max(1, round(scen.planner.round / dt))
        self._quota_per_tick = math.ceil(scen.planner.iterations_per_round / ticks_per_round)
        self._plan_body: dict[str, Any] | None = None
        self._started = False
        self._ticking = False
        self._last_k = -1
        self._t: float | None = None
        self._tick: msg.Tick | None = None
        self._tick_q: np.ndarray | None = None
        self._tick_qd: np.ndarray | None = None
        self._phi = 0.0
        self._republish_at = 0.0
        self._nb_deadline = 0.0
        self._confirmed: set[int] = set()
        self._state: dict[str, Any] | None = None  # my latest state body
        self._stale: dict[int, int | None] = {}  # neighbour -> state seq when it timed out
        self._last_states: dict[int, NeighbourState] = {}
        self._states: dict[int, tuple[int, str, msg.State | None]] = {}
        self._behind_since: dict[int, float] = {}
        self._last_resend = -math.inf
        self._next_round = 0.0
        self._pending: float | None = None  # t_root of the round's tree
        self._grow_left = 0
        self._quota = 0
        self._grow_deadline = math.inf
        self._last_tick_wall = time.monotonic()
        self._next_hello = 0.0
        self._next_heartbeat = 0.0
        self._next_watchdog = 0.0
        self._backlog: list[PollResult] = []

    # ------------------------------------------------------------------------------- loop

    @property
    def lockstep(self) -> bool:
        return self.cfg.clock == "lockstep"

    def run(self) -> str:
        """Serve until the world says stop (or SIGTERM, or the world/launcher is gone)."""
        while self.stop_reason is None:
            if self.terminate:
                self.stop_reason = "terminated"
                break
            res = self.node.poll(self._poll_timeout())
            self._handle(res)
            self._confirm_links()
            self._housekeeping()
            if self._tick is not None:
                self._try_finish_tick()
            elif self._can_grow():
                self._grow(1)
        self.final_report = self.report()
        if self.stop_reason in ("orphaned", "terminated", "world_silent"):
            return self.stop_reason
        self.node.send_world(msg.BYE, {})
        deadline = time.monotonic() + EXIT_WAIT
        while not self._exit and not self.terminate and time.monotonic() < deadline:
            res = self.node.poll(0.05)
            self._exit = any(m.kind == msg.EXIT and m.sender == msg.WORLD for m in res.world)
        return self.stop_reason

    def _poll_timeout(self) -> float:
        """How long to wait for the next message: a message wakes the loop anyway."""
        if self._tick is not None:  # waiting for neighbours' states, until the deadline
            return min(0.05, max(0.0, self._nb_deadline - time.monotonic()))
        if self._can_grow():
            return 0.0
        return 0.05

    def _handle(self, res: PollResult) -> None:
        while self._backlog:
            self._handle_one(self._backlog.pop(0))
        self._last_states = res.states
        self._handle_one(res)

    def _handle_one(self, res: PollResult) -> None:
        for ev in res.rewires:
            self._on_rewire(ev)
        for r in res.relays:
            self._guarded(self._on_relay, r)
        ticks: list[msg.Tick] = []
        for m in res.world:
            if m.sender != msg.WORLD:
                self.node.drops.add(DropReason.WRONG_SENDER)
                continue
            self._guarded(self._on_world, m, ticks)
        if ticks:
            newest = max(ticks, key=lambda tk: tk.k)
            self.stats.skipped_ticks += len(ticks) - 1
            self._on_tick(newest)

    def _guarded(self, fn: Any, *args: Any) -> None:
        """Run a message handler: a bad message is dropped and counted, never raised."""
        try:
            fn(*args)
        except WireError as err:
            self.node.drops.add(err.reason)
            if isinstance(args[0], RelayMessage):
                self.stats.rejected[args[0].kind] += 1
        except Exception:  # a bug must not take the robot down: count it and say where
            self.node.drops.add("handler_error")
            traceback.print_exc(file=sys.stderr)

    def _confirm_links(self) -> None:
        """Publish my state again when a neighbour first shows it is wired to me.

        Its state lists me only after it subscribed to my keys, so a state I publish from now
        on reaches it; the one I published before (for this tick) may have been missed.
        """
        current = {r for r in self.node.neighbours if r is not None}
        self._confirmed &= current
        fresh = [r for r in current - self._confirmed if self.node.link_confirmed(r)]
        if fresh:
            self._confirmed.update(fresh)
            if self._state is not None:
                self.node.publish_state(self._state)

    def _publish_state(self, k: int, phi: float | None) -> None:
        self._state = msg.state_body(k, phi, self.plan_id)
        self.node.publish_state(self._state)

    def _housekeeping(self) -> None:
        now = time.monotonic()
        if not self._ticking:
            if now >= self._next_hello:
                self._next_hello = now + HELLO_PERIOD
                linked = self.node.ready() and self.node.confirmed()
                self.node.send_world(msg.HELLO, msg.hello_body(
                    self.node.incarnation, os.getpid(), linked=linked, started=self._started))
            if now >= self._next_heartbeat:
                self._next_heartbeat = now + HEARTBEAT_PERIOD
                self._publish_state(-1, None)
                self._sync_neighbours(self._neighbour_states())
        if now >= self._next_watchdog:
            self._next_watchdog = now + 0.5
            if self.cfg.parent_pid is not None and os.getppid() != self.cfg.parent_pid:
                self.stop_reason = "orphaned"
            if self._ticking and now - self._last_tick_wall > self.cfg.idle_timeout:
                self.stop_reason = "world_silent"

    # ------------------------------------------------------------------------------- world

    def _on_world(self, m: Any, ticks: list[msg.Tick]) -> None:
        if m.kind == msg.TICK:
            ticks.append(msg.parse_tick(m.body))
        elif m.kind == msg.START:
            start = msg.parse_start(m.body, self.roster)
            if start.holder != self.holder:
                raise WireError(DropReason.BAD_BODY, "start names another token holder")
            if not self._started:
                self._started = True
                if self.has_token and self.plan is None:
                    self._first_plan()
        elif m.kind == msg.STOP:
            self.stop_reason = msg.parse_stop(m.body)
        elif m.kind == msg.EXIT:  # (normally after stop; the world never sends it alone)
            self.stop_reason, self._exit = self.stop_reason or "exit", True
        else:
            raise WireError(DropReason.UNKNOWN_KIND, m.kind)

    def _first_plan(self) -> None:
        """The token holder plans τ from x_0 and relays it (motion starts once all hold it)."""
        last = [0.0]

        def progress(done: int) -> None:
            self._backlog.append(self.node.poll(0.0))  # keep the transport serviced
            if time.monotonic() - last[0] > 1.0:
                last[0] = time.monotonic()
                self._event("planning", iterations=done)

        plan, iters, wall = first_plan(self.planner, self.scen, 0.0, progress)
        self.stats.iterations += iters
        if plan is None:
            self._event("no_plan", iterations=iters, wall=wall)
            return
        self._commit(plan, "first", t_switch=plan.t0, iterations=iters, wall=wall)

    def _on_tick(self, tick: msg.Tick) -> None:
        if tick.k <= self._last_k:
            return
        if self._tick is not None:
            self.stats.skipped_ticks += 1
        self._ticking = True
        self._last_k, self._t = tick.k, tick.t
        self._last_tick_wall = time.monotonic()
        self.stats.ticks += 1
        self._sense(tick)
        if self.plan is None:  # the world only ticks once every robot holds τ; be safe
            self.node.send_world(msg.CMD, msg.cmd_body(tick.k, np.zeros(2), None))
            return
        self._round(tick.t)
        q, qd, _ = self.plan.state(np.array(tick.t))
        _, phi = self.shape.to_body(tick.p, q)
        self._phi = float(phi)
        self._publish_state(tick.k, self._phi)
        self._tick, self._tick_q, self._tick_qd = tick, q, qd
        self._nb_deadline = time.monotonic() + (self.cfg.nb_wait if self.lockstep else 0.0)
        self._republish_at = time.monotonic() + REPUBLISH_PERIOD
        self._try_finish_tick()

    def _sense(self, tick: msg.Tick) -> None:
        if tick.obs is None:
            return
        fresh = self.knowledge.learn(tick.obs)
        if not fresh:
            return
        self.planner.set_checker(self.knowledge.checker)
        self.node.relay(msg.OBSTACLES, msg.obstacles_body(fresh))
        for o in fresh:
            self.stats.obstacles_sensed += 1
            self._event("obstacle_sensed", obstacle=o.id)

    def _try_finish_tick(self) -> None:
        """Answer the pending tick once both neighbours' states of it are in (or time is up)."""
        tick = self._tick
        assert tick is not None and self.plan is not None
        nbs = [r for r in dict.fromkeys(self.node.neighbours) if r is not None]
        latest = {r: self._neighbour(r) for r in nbs}
        waiting = []
        for r in nbs:
            st = latest[r]
            if st is not None and st[1] is not None and st[1].k >= tick.k:
                self._stale.pop(r, None)  # fresh
            elif not (r in self._stale and self._stale[r] == (st[0] if st else None)):
                waiting.append(r)  # (a neighbour that timed out and stayed silent is not)
        now = time.monotonic()
        if waiting and now < self._nb_deadline:
            if now >= self._republish_at:
                # A neighbour wired in after this tick's state went out (a rewire races the
                # declaration of its subscriber) would otherwise never get it: say it again.
                self.node.publish_state(self._state)
                self._republish_at = now + REPUBLISH_PERIOD
            return
        for r in waiting:
            st = latest[r]
            self._stale[r] = st[0] if st else None
            self.stats.nb_timeouts += 1
        angle = {r: st[1].phi for r, st in latest.items()
                 if st is not None and st[1] is not None and st[1].phi is not None}
        prev, nxt = self.node.neighbours
        a_prev, a_next = neighbour_angles(self._phi, angle.get(prev), angle.get(nxt))
        cmd = control(self.shape, tick.p, a_prev, a_next, self._tick_q, self._tick_qd,
                      self.gains)
        self.node.send_world(msg.CMD, msg.cmd_body(tick.k, cmd.w, self.plan_id))
        self.viz.tick(tick.t, tick.p, self._tick_q, cmd.e_rho, cmd.e_drho, cmd.e_phi,
                      (a_prev, a_next), (prev, nxt), self.planner)
        self._tick = None
        self._sync_neighbours(self._neighbour_states())
        self._quota = self._quota_per_tick
        self._grow_deadline = (math.inf if self.lockstep else
                               time.monotonic() + self.cfg.grow_fraction * self.scen.world.dt)

    def _neighbour_states(self) -> dict[int, msg.State]:
        """The current neighbours' latest valid states."""
        out = {}
        for r in self.node.neighbours:
            got = None if r is None else self._neighbour(r)
            if got is not None and got[1] is not None:
                out[r] = got[1]
        return out

    def _neighbour(self, rid: int) -> tuple[int, msg.State | None] | None:
        """``(seq, parsed state or None if bad)`` of a neighbour's latest state, cached."""
        ns = self._last_states.get(rid)
        if ns is None:
            return None
        cached = self._states.get(rid)
        if cached is not None and cached[0] == ns.seq and cached[1] == ns.incarnation:
            return ns.seq, cached[2]
        try:
            st: msg.State | None = msg.parse_state(ns.body, self.roster)
        except WireError as err:
            self.node.drops.add(err.reason)
            st = None
        self._states[rid] = (ns.seq, ns.incarnation, st)
        return ns.seq, st

    # ------------------------------------------------------------------------------- planning

    def _round(self, t: float) -> None:
        """Algorithm 2 at a round boundary: end the round, then re-root at τ.next_node()."""
        cfg = self.scen.planner
        if t + 1e-9 < self._next_round:
            return
        assert self.plan is not None
        if self._pending is not None:
            if self.lockstep and self._grow_left > 0:
                self._grow(self._grow_left)  # the round's budget is fixed: outcomes repeat
            new = take_improvement(self.planner, self.plan, self._pending)
            if new is not None and self.has_token:
                self._commit(new, "improve", t_switch=self._pending)
            elif new is not None:
                self.stats.would_bid += 1  # the bid cost(τ) − cost(τ*) of the next issue
        lead = self.cfg.switch_lead
        self._pending = start_round(self.planner, self.plan, t, cfg.round, lead)
        self._grow_left = cfg.iterations_per_round if self._pending is not None else 0
        self._next_round += cfg.round

    def _can_grow(self) -> bool:
        return (self._pending is not None and self._grow_left > 0 and self._quota > 0
                and time.monotonic() < self._grow_deadline)

    def _grow(self, n: int) -> None:
        assert self.plan is not None and self._pending is not None
        self.planner.grow(n, bound=self.plan.tf - self._pending)
        self._grow_left -= n
        self._quota -= n
        self.stats.iterations += n

    def _commit(self, plan: Plan, reason: str, *, t_switch: float, **info: Any) -> None:
        """Relay τ_new around the ring and follow it (the token holder's move)."""
        seq = 0 if self.plan_id is None else self.plan_id.seq + 1
        pid = PlanId(self.epoch, seq, self.me)
        body = msg.plan_body(pid, plan, base=self.plan_id, t_switch=t_switch, reason=reason)
        improvement = None if self.plan is None else self.plan.cost() - plan.cost()
        self.node.relay(msg.PLAN, body)
        self.stats.commits += 1
        self._event("plan_committed", plan=pid.to_wire(), cost=plan.cost(), reason=reason,
                    improvement=improvement, t_switch=t_switch, **info)
        self._adopt(pid, plan, body, hops=0, t_switch=t_switch)

    def _adopt(self, pid: PlanId, plan: Plan, body: dict[str, Any], *, hops: int,
               t_switch: float) -> None:
        author_is_me = pid.author == self.me
        self.plan, self.plan_id, self._plan_body = plan, pid, body
        self.stats.plans_adopted += 1
        self.node.send_world(msg.PLAN_REPORT, msg.plan_report_body(
            pid, plan, t_switch=t_switch, at=time.monotonic(), hops=hops))
        if self._t is not None and t_switch < self._t - 1e-9:
            self.stats.plans_late += 1
            self._event("plan_late", plan=pid.to_wire(), late=self._t - t_switch)
        if not author_is_me:
            self._pending = None  # my tree was rooted on the old τ: start afresh next round
            self._grow_left = 0

    def _sync_neighbours(self, states: dict[int, msg.State]) -> None:
        """Re-relay my τ when a neighbour lags behind it for a while (it missed a relay)."""
        if self.plan_id is None or self._plan_body is None:
            return
        now = time.monotonic()
        for r, st in states.items():
            if st.plan is not None and st.plan >= self.plan_id:
                self._behind_since.pop(r, None)
                continue
            since = self._behind_since.setdefault(r, now)
            if now - since > RESEND_AFTER and now - self._last_resend > RESEND_PERIOD:
                self._last_resend = now
                self.stats.resends += 1
                self.node.relay(msg.PLAN, self._plan_body)

    # ------------------------------------------------------------------------------- relays

    def _on_relay(self, r: RelayMessage) -> None:
        if r.kind == msg.PLAN:
            pm = msg.parse_plan_msg(r.body, self.roster, self.limits)
            if self.plan_id is None or pm.id > self.plan_id:
                self._adopt(pm.id, pm.plan, r.body, hops=r.hops, t_switch=pm.t_switch)
        elif r.kind == msg.OBSTACLES:
            fresh = self.knowledge.learn(msg.parse_obstacles(r.body))
            if fresh:
                self.stats.obstacles_learnt += len(fresh)
                self.planner.set_checker(self.knowledge.checker)
        elif r.kind == msg.FAILURE:
            self.failed.add(msg.parse_failure(r.body, self.roster).robot)
        elif r.kind == msg.BID:
            self.bids.append(msg.parse_bid(r.body, self.roster))
            del self.bids[:-64]
        elif r.kind == msg.WINNER:
            self.winners.append(msg.parse_winner(r.body, self.roster))
            del self.winners[:-64]
        else:
            raise WireError(DropReason.UNKNOWN_KIND, r.kind)

    def _on_rewire(self, ev: RewireEvent) -> None:
        """A neighbour is gone (or back): report it, relay ``failure``, tell the new one.

        The new neighbour may have missed my state of this tick; publishing it again here,
        and once more when it shows it is wired to me (:meth:`_confirm_links`), gets it there.
        """
        if self._state is not None:
            self.node.publish_state(self._state)
        self._event("rewire", robot=ev.robot, cause=ev.cause, old=list(ev.old),
                    new=list(ev.new), seen_at=ev.seen_at, done_at=ev.done_at,
                    latency=ev.latency)
        if ev.cause in msg.FAILURE_CAUSES:
            self.failed.add(ev.robot)
            self.node.relay(msg.FAILURE, msg.failure_body(ev.robot, ev.cause))
        else:
            self.failed.discard(ev.robot)
        self._stale.pop(ev.robot, None)

    # ------------------------------------------------------------------------------- output

    def _event(self, kind: str, **fields: Any) -> None:
        t = -1.0 if self._t is None else self._t
        self.node.send_world(msg.EVENT, msg.event_body(kind, t, **fields))
        self.viz.event(kind, t, fields)

    def report(self) -> dict[str, Any]:
        """Everything worth keeping after the run (written to ``agent-<id>.json``)."""
        n = self.node
        return {
            "robot": self.me, "incarnation": n.incarnation, "pid": os.getpid(),
            "holder": self.has_token, "stop_reason": self.stop_reason,
            "cpu_s": time.process_time(),
            "plan": None if self.plan_id is None else self.plan_id.to_wire(),
            "plan_digest": None if self.plan is None else self.plan.digest(),
            "neighbours": list(n.neighbours), "failed": sorted(self.failed),
            "drops": n.drops.as_dict(),
            "stats": {**{k: v for k, v in vars(self.stats).items() if k != "rejected"},
                      "rejected": dict(self.stats.rejected)},
            "rewires": [{"cause": e.cause, "robot": e.robot, "old": list(e.old),
                         "new": list(e.new), "latency": e.latency} for e in n.rewires],
            "declared_keys": [[d.t, d.op, d.role, d.key] for d in n.declared_keys],
            "queried_keys": [k for _, k in n.queried_keys],
        }


def neighbour_angles(phi: float, a_prev: float | None,
                     a_next: float | None) -> tuple[float, float]:
    """Neighbour angles for Eq. 10; a missing one is mirrored so that it adds no error.

    With one neighbour missing, the other is mirrored through ``φ_i``; with both missing
    (alone) they sit at ``φ_i ± π``: ``e_φ = 0`` and the robot simply circulates at ω.
    """
    if a_prev is None and a_next is None:
        return phi - math.pi, phi + math.pi
    if a_prev is None:
        assert a_next is not None
        return phi - float(wrap_pos(a_next - phi)), a_next
    if a_next is None:
        return a_prev, phi + float(wrap_pos(phi - a_prev))
    return a_prev, a_next


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write atomically (temp file + rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, allow_nan=True))
    tmp.replace(path)
