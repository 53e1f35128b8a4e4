"""One robot of the team: Algorithms 2 and 3 over a :class:`~agent.net.RingNode`.

The robot knows the scenario as the team does (:func:`core.model.mission.team_view`: known obstacles
only), its own noisy position (from the world, every tick) and what its two ring neighbours
publish. Per tick ``k`` at mission time ``t``:

1. take the world's tick: the noisy position ``p̂_i`` and the obstacles in sensing range; an
   obstacle it did not know is learnt and relayed as ``O_new`` (Algorithm 2, line 7);
2. at a round boundary, end the round (the token holder commits its ``τ*`` if it is cheaper:
   line 10) and re-root the tree at ``τ.next_node()`` (line 21); in ``realtime`` only once the
   tick is answered, when the tree's window opens (step 5: the answer does not depend on it);
3. publish its state ``φ_i`` (its angle around ``τ(t)``) and its plan id to its neighbours;
4. read its neighbours' ``φ_{i−1}, φ_{i+1}`` (in ``lockstep`` it waits, bounded, for their
   state of the same tick, so the outcome does not depend on scheduling), run the controller
   (Eq. 8–10) and answer the world with the velocity command ``w_i``;
5. until the next tick, grow its DIMT-RRT tree: in ``lockstep`` one tick's share of the
   round's iteration budget; in ``realtime`` for ``min(grow_fraction, f · cores / N)`` of the
   tick (:func:`core.team.pacing.grow_share`: the N robots' trees together take at most a share
   ``f`` of the cores they share with the world), scaled down while robots answer late
   (:class:`core.team.pacing.Yield`), at the end of the tick period, before the next tick is due
   (:class:`core.team.pacing.TickPhase`).

Team-wide messages arrive by relay (Algorithm 3): ``τ_new`` is adopted when its id is newer;
``O_new`` extends ``O``; ``failure`` updates the membership view; bids and winners drive the
token (:class:`core.team.protocol.TokenState`). The tree and its rounds are an
:class:`core.planner.rounds.RoundPlanner`. A robot that senses an obstacle blocking ``τ`` commits
the
emergency stop (maximum braking from ``τ(t_s)``) itself. Every message is validated; a bad one
is dropped and counted and never changes the plan.

Switch times: a plan committed at mission time ``t`` takes effect at ``t_switch >= t + lead``.
In ``lockstep`` the world does not tick past a new plan's ``t_switch`` until every live robot
holds it, so ``lead = 2·dt``; in ``realtime`` ``lead`` is three times the longest of the last
round trips measured (my bid sent -> the round's winner received), at least ``2·dt``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sys
import time
import traceback
from collections import Counter, deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agent.net import NeighbourState, PollResult, RelayMessage, RewireEvent, RingNode
from core.model.config import Scenario
from core.model.mission import robot_seed, token_holder
from core.model.perimeter import wrap_pos
from core.model.trajectory import Plan, emergency_stop
from core.planner.knowledge import Knowledge
from core.planner.planning import first_plan
from core.planner.rounds import Candidate, RoundPlanner, blocked, estop_switch
from core.ports import AgentViz
from core.team.controller import command, gains_of
from core.team.pacing import (
    CPU_SHARE,
    GROW_FRACTION,
    TickPhase,
    Yield,
    grow_share,
    usable_cores,
)
from core.team.protocol import Action, Commit, Event, SendBid, SendWinner, TokenState
from core.team.ring import on_way
from core.wire import messages as msg
from core.wire.codec import DropReason, Message, WireError
from core.wire.messages import PlanId, PlanLimits

EXIT_WAIT = 5.0  # s to wait, after bye, for the world's exit (every robot has stopped)
HELLO_PERIOD = 0.2  # s, until the first tick
REPUBLISH_PERIOD = 0.03  # s, re-send this tick's state while a neighbour still waits for it
HEARTBEAT_PERIOD = 0.1  # s, state published before the first tick (links get confirmed)
RESEND_AFTER = 0.3  # s a neighbour must lag behind my plan before I relay it again (no ticks)
RESEND_PERIOD = 1.0  # s between two such re-relays (no ticks)
RESEND_AFTER_TICKS = 3  # of the neighbour's ticks it must lag behind my plan ...
RESEND_AFTER_MIN = 0.1  # ... and this many s (a plan takes ~30 ms to reach 5 robots)
RESEND_EVERY_TICKS = 5  # of mine between two re-relays
BID_WAIT_ROUNDS = 0.25  # realtime: the holder waits this many rounds for the bids
BUNDLE_WAIT = 0.5  # of that wait (lockstep: of --nb-wait): a robot's wait for the bids behind it


@dataclass
class _Bundle:
    """Bids of a round on their way to holder ``to``, held until ``deadline`` (monotonic):
    mine, waiting for the bundle of the neighbour ``behind`` me, or that bundle, come before
    my own bid."""

    to: int
    bids: dict[int, dict[str, Any]]  # robot -> its bid body
    behind: int
    deadline: float


@dataclass
class RobotConfig:
    """Run-time knobs of one robot (the scenario holds the rest)."""

    clock: str = "lockstep"  # "lockstep" | "realtime"
    nb_wait: float = 0.5  # lockstep: longest wait (s) for a neighbour's state of this tick
    switch_lead: float = 0.0  # extra time (s) added to the measured lead of a switch
    grow_fraction: float = GROW_FRACTION  # realtime: most of a tick the tree may grow for
    cpu_share: float = CPU_SHARE  # realtime: share f of the machine the team's trees may use
    cores: int | None = None  # realtime: cores the team shares (default: this process's)
    idle_timeout: float = 60.0  # s without any tick once the mission runs: the world is gone
    parent_pid: int | None = None  # exit when this process is gone
    die_on_win: bool = False  # fault injection: SIGKILL myself when announced a round's winner


@dataclass
class RobotStats:
    ticks: int = 0
    skipped_ticks: int = 0
    nb_timeouts: int = 0
    plans_adopted: int = 0
    plans_late: int = 0
    commits: int = 0
    estops: int = 0
    bids: int = 0  # rounds that ended with an improvement of mine
    rounds: int = 0
    resends: int = 0
    obstacles_sensed: int = 0
    obstacles_learnt: int = 0
    iterations: int = 0
    bundle_timeouts: int = 0  # bids that went on without the rest of their round's bundle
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
        sc = scen.shape
        self.shape = sc.shape
        self.limits = PlanLimits.of(sc)
        self.gains = gains_of(scen)
        self.knowledge = Knowledge(scen)
        seed_tree = planner_seed if self.holder == self.me else robot_seed(seed, self.me)
        self.rounds = RoundPlanner(scen, seed_tree, self.knowledge)
        self.proto = TokenState(self.me, self.roster, self.holder, retry=2 * scen.planner.round)
        self.plan: Plan | None = None
        self.plan_id: PlanId | None = None
        self.plan_reason: str | None = None
        self.failed: set[int] = set()
        self._candidates: dict[int, Candidate] = {}
        self._bid_wall: dict[int, float] = {}
        self._bundles: dict[int, _Bundle] = {}  # round -> bids waiting for the rest of theirs
        self._bid_round = -1  # the last round I bid in
        self._latency: deque[float] = deque(maxlen=8)  # s, bid sent -> winner received
        self._await: tuple[int, PlanId | None, float] | None = None  # (winner, base, deadline)
        self.stats = RobotStats()
        self.stop_reason: str | None = None
        self.final_report: dict[str, Any] | None = None  # taken when the mission stops
        self._exit = False
        self.terminate = False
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
        self._behind_since: dict[int, tuple[int, float]] = {}  # nb -> (its k, wall) lag began
        self._last_resend = -math.inf
        self._last_resend_k = -(10**9)
        self._next_round = 0.0
        self._quota = 0  # lockstep: chunks to grow before the next tick
        self._cores = self.cfg.cores or usable_cores()
        self._grow_start = self._grow_deadline = -math.inf  # realtime: grow from, until
        self._grow_credit = 0.0  # realtime: CPU s of growth left (< 0: overrun, paid back)
        self._yield = Yield(scen.world.dt / scen.planner.round)
        self._round_at: float | None = None  # realtime: mission time of a round still to do
        self._state_k: int | None = None  # realtime: the answered tick whose state is to go
        self._phase = TickPhase(scen.world.dt, fraction=self.cfg.grow_fraction)
        self._last_tick_wall = time.monotonic()
        self._cpu_first_tick: float | None = None  # process CPU time at the first tick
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
            self._do(self.proto.expire(time.monotonic()))
            if self._tick is not None:
                self._try_finish_tick()
            elif time.monotonic() >= self._grow_start and (
                    self._state_k is not None
                    or (self._round_at is not None and time.monotonic() < self._grow_deadline)):
                self._due_round()  # (realtime: the window is open)
            elif self._can_grow():
                self._grow_step()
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
            if self.lockstep and self._protocol_busy(time.monotonic()):
                return 0.01
            return min(0.05, max(0.0, self._nb_deadline - time.monotonic()))
        if self._can_grow():
            return 0.0
        wait = self._grow_start - time.monotonic()  # realtime: until my tree's window opens
        opens = self._round_at is not None or self._grow_start < self._grow_deadline
        return min(0.05, wait) if 0 < wait and opens else 0.05

    def _handle(self, res: PollResult) -> None:
        while self._backlog:
            self._handle_one(self._backlog.pop(0))
        self._last_states = res.states
        self._handle_one(res)

    def _handle_one(self, res: PollResult) -> None:
        """Rewires, then relays and the world's messages; in ``realtime`` the world's first.

        A tick's answer cannot wait, the relays that came with it can: the command of tick
        ``k`` follows ``τ(t_k)``, and a ``τ_new`` switches at ``t_k + dt`` at the earliest (an
        e-stop; an improvement ``lead >= 2·dt`` later). In ``lockstep`` the order stays as it
        was, relays first, so the outcome does not depend on how messages were batched.
        """
        for ev in res.rewires:
            self._on_rewire(ev)
        if self.lockstep:
            self._handle_relays(res.relays)
        self._handle_world(res.world)
        if not self.lockstep:
            self._handle_relays(res.relays)

    def _handle_relays(self, relays: list[RelayMessage]) -> None:
        if relays:
            with self._on_tree_credit():  # planning work too (bids, winner, τ_new)
                for r in relays:
                    self._guarded(self._on_relay, r)

    def _handle_world(self, world: list[Message]) -> None:
        ticks: list[msg.Tick] = []
        for m in world:
            if m.sender != msg.WORLD:
                self.node.drops.add(DropReason.WRONG_SENDER)
                continue
            self._guarded(self._on_world, m, ticks)
        if ticks:
            newest = max(ticks, key=lambda tk: tk.k)
            self.stats.skipped_ticks += len(ticks) - 1
            self._guarded(self._on_tick, newest)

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
        for rnd in [r for r, b in self._bundles.items() if now >= b.deadline]:
            b = self._bundles.pop(rnd)  # whoever is behind me is late: go on without them
            self.stats.bundle_timeouts += 1
            self._pass_bids(b.to, b.bids)
        if (self.lockstep and self._ticking and self._tick is None and self._state is not None
                and now >= self._republish_at):
            # States are sent with Zenoh's DROP policy (the newest supersedes a lost one); one
            # lost in a burst of relays would leave a neighbour waiting for it until its
            # --nb-wait: while the world waits for somebody, say it again. (In realtime nobody
            # waits for a state: the next tick's supersedes it within dt.)
            self.node.publish_state(self._state)
            self._republish_at = now + REPUBLISH_PERIOD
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
                self._maybe_first_plan()
        elif m.kind == msg.STOP:
            self.stop_reason = msg.parse_stop(m.body)
        elif m.kind == msg.EXIT:  # (normally after stop; the world never sends it alone)
            self.stop_reason, self._exit = self.stop_reason or "exit", True
        else:
            raise WireError(DropReason.UNKNOWN_KIND, m.kind)

    def _maybe_first_plan(self) -> None:
        if self._started and self.proto.has_token and self.plan is None:
            self._first_plan()

    def _first_plan(self) -> None:
        """The token holder plans τ from x_0 and relays it (motion starts once all hold it)."""
        last = [0.0]

        def progress(done: int) -> None:
            self._backlog.append(self.node.poll(0.0))  # keep the transport serviced
            if time.monotonic() - last[0] > 1.0:
                last[0] = time.monotonic()
                self._event("planning", iterations=done)

        plan, iters, wall = first_plan(self.rounds.tree, self.scen, 0.0, progress)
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
        self._due_round()  # (realtime: my state of the last tick, if its window did not open)
        if self._cpu_first_tick is None:
            self._cpu_first_tick = time.process_time()
        self._ticking = True
        self._last_k, self._t = tick.k, tick.t
        self._last_tick_wall = time.monotonic()
        self.stats.ticks += 1
        if not self.lockstep:
            self._yield.tick(tick.late)
            self._phase.observe(tick.k, self._last_tick_wall)
        after = not self.lockstep and self.plan is not None
        if not after:
            self._sense(tick)
        if self.plan is None:  # the world only ticks once every robot holds τ; be safe
            self.node.send_world(msg.CMD, msg.cmd_body(tick.k, np.zeros(2), None))
            return
        if self.lockstep:  # (realtime: once the tick is answered, see _try_finish_tick)
            self._round(tick.t)
        q, qd, _ = self.plan.state(np.array(tick.t))
        _, phi = self.shape.to_body(tick.p, q)
        self._phi = float(phi)
        if self.lockstep:  # (my neighbours wait for it before they answer; in realtime it
            self._publish_state(tick.k, self._phi)  # goes out in my tree's window: _due_round)
        self._tick, self._tick_q, self._tick_qd = tick, q, qd
        self._nb_deadline = time.monotonic() + (self.cfg.nb_wait if self.lockstep else 0.0)
        self._republish_at = time.monotonic() + REPUBLISH_PERIOD
        self._try_finish_tick()
        if after:  # realtime, once the tick is answered (an e-stop switches at t_k + dt at
            self._sense(tick)  # the earliest)

    def _sense(self, tick: msg.Tick) -> None:
        if tick.obs is None:
            return
        fresh = self.rounds.learn(tick.obs)
        if not fresh:
            return
        self._relay(msg.OBSTACLES, msg.obstacles_body(fresh))
        for o in fresh:
            self.stats.obstacles_sensed += 1
            self._event("obstacle_sensed", obstacle=o.id, relayed=True)
        if self.plan is not None:
            self._check_blocked("obstacle_sensed", obstacles=[o.id for o in fresh])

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
        if self.lockstep and self._protocol_busy(now):
            return  # the holder decides the round (and sees τ_new out) within the tick
        for r in waiting:
            st = latest[r]
            self._stale[r] = st[0] if st else None
            self.stats.nb_timeouts += 1
        if waiting and self.lockstep:  # (in realtime nobody waits: not worth an event)
            self._event("nb_timeout", robots=waiting, k=tick.k)
        angle = {r: st[1].phi for r, st in latest.items()
                 if st is not None and st[1] is not None and st[1].phi is not None}
        prev, nxt = self.node.neighbours
        a_prev, a_next = neighbour_angles(self._phi, angle.get(prev), angle.get(nxt))
        cmd = command(self.shape, tick.p, a_prev, a_next, self._tick_q, self._tick_qd,
                      self.gains, n=len(self.roster) - len(self.failed))
        self.node.send_world(msg.CMD, msg.cmd_body(tick.k, cmd.w, self.plan_id))
        self.viz.tick(tick.t, tick.p, self._tick_q, cmd.e_rho, cmd.e_drho, cmd.e_phi,
                      (a_prev, a_next), (prev, nxt), self.rounds.tree)
        self._tick = None
        if not self.lockstep:
            # The round's end and the next root (and the bids) wait for the tree's window:
            # every robot reaches a boundary on the same tick, and the answers of that tick
            # share the cores.
            self._round_at, self._state_k = tick.t, tick.k
        self._sync_neighbours(self._neighbour_states())
        if self.lockstep:
            self._quota = 1  # one chunk of the round's budget before the next tick
        else:
            # this tick's share, less the CPU time earlier growth overran it by (one iteration
            # can outlast a tick's share): on average the tree takes exactly its share
            share = self._grow_share * self._yield.scale * self.scen.world.dt
            self._grow_credit = min(share, self._grow_credit + share)
            self._grow_start, self._grow_deadline = self._phase.grow_window(tick.k,
                                                                            time.monotonic())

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

    @property
    def lead(self) -> float:
        """Time (s) from a commit to its switch that lets every robot hold the plan first."""
        dt = self.scen.world.dt
        if self.lockstep:
            measured = 2 * dt
        elif self._latency:
            measured = max(2 * dt, 3 * max(self._latency))
        else:
            measured = max(2 * dt, 0.5 * self.scen.planner.round)
        return min(measured, self.scen.planner.round) + self.cfg.switch_lead

    def _due_round(self) -> None:
        """Realtime: what the last answered tick left for the tree's window, if still to do.

        First my state of that tick: my neighbours use it at the next tick, and nobody waits
        for it; sent with the answer, it would only reach them in the burst of the whole team's
        answers, and wake them there. Then the round boundary work; its CPU time comes out of
        the tree's credit (it is planning work, in the tree's window), and it starts only
        before the window's end: else the answer to the next tick would wait for it, so it
        waits for the next tick's window instead (:meth:`_round` at that tick's time ends
        the same round)."""
        if self._state_k is not None:
            k, self._state_k = self._state_k, None
            self._publish_state(k, self._phi)
        if self._round_at is not None and time.monotonic() < self._grow_deadline:
            t, self._round_at = self._round_at, None
            with self._on_tree_credit():
                self._round(t)

    @contextlib.contextmanager
    def _on_tree_credit(self) -> Iterator[None]:
        """Realtime: the main thread's CPU time in the block is paid from the tree's credit
        (it is planning work, done outside the tree's own growth); lockstep: nothing."""
        cpu = time.thread_time()
        try:
            yield
        finally:
            if not self.lockstep:
                self._grow_credit -= time.thread_time() - cpu

    def _round(self, t: float) -> None:
        """Algorithm 2 at a round boundary: end the round (bid), then re-root the tree."""
        round_s = self.scen.planner.round
        if t + 1e-9 < self._next_round:
            return
        assert self.plan is not None
        rnd = int(round(t / round_s))
        self._next_round = (rnd + 1) * round_s
        cand = None
        if self.rounds.rnd >= 0:
            if self.lockstep:
                self.stats.iterations += self.rounds.grow_rest()
            cand = self.rounds.finish(self.plan, t, self.lead)
        self.stats.rounds += 1
        if cand is not None:
            self.stats.bids += 1
            self._candidates[rnd] = cand
        self._candidates = {r: c for r, c in self._candidates.items() if r >= rnd - 4}
        self.rounds.start(self.plan, self.plan_id, t, rnd, self.lead)
        now = time.monotonic()
        wait = self._bid_wait()
        alive = [r for r in self.roster if r not in self.failed]
        acts = self.proto.end_round(rnd, self.plan_id, None if cand is None else cand.cost,
                                    self.rounds.cost(self.plan), alive, t=t,
                                    deadline=now + wait)
        self._bid_wall[rnd] = now
        self._bid_wall = {r: w for r, w in self._bid_wall.items() if r >= rnd - 4}
        self._do(acts)

    def _do(self, actions: list[Action]) -> None:
        """Carry out what the token protocol asks."""
        for a in actions:
            if isinstance(a, SendBid):
                self._send_bid(a)
            elif isinstance(a, SendWinner):
                self._relay(msg.WINNER, a.winner.to_body())
                if a.winner.winner != self.me:
                    self.proto.arm_retry(self._t or 0.0)
                    self._await = (a.winner.winner, self.plan_id,
                                   time.monotonic() + self.cfg.nb_wait)
            elif isinstance(a, Commit):
                self._commit_candidate(a.round)
                self._maybe_first_plan()  # a regenerated token before the first plan
            elif isinstance(a, Event):
                self._event(a.kind, **a.fields)

    def _protocol_busy(self, now: float) -> bool:
        """Lockstep: the holder is deciding a round, or waits for its winner's τ_new."""
        if self.proto.collecting:
            return True
        if self._await is not None:
            winner, base, deadline = self._await
            if now < deadline and winner not in self.failed and self.plan_id == base:
                return True
            self._await = None
        return False

    def _commit_candidate(self, rnd: int) -> None:
        """Commit my τ* of round ``rnd`` (I won it) if it still applies."""
        cand = self._candidates.pop(rnd, None)
        why = None
        if cand is None:
            why = "none"
        elif cand.base != self.plan_id:
            why = "plan changed"
        elif self._t is not None and cand.t_switch < self._t + self.scen.world.dt:
            why = "too late"
        elif not self.knowledge.checker.plan_free(cand.plan, t_from=cand.t_switch):
            why = "blocked"
        if why is not None or cand is None or self.plan is None:
            if why != "none":
                self._event("candidate_dropped", round=rnd, why=why)
            return
        self._commit(cand.plan, "improve", t_switch=cand.t_switch, round=rnd)

    @property
    def _grow_share(self) -> float:
        """Realtime: the share of a tick my tree grows for, with the live team on the cores."""
        team = len(self.roster) - len(self.failed)
        return grow_share(self.cfg.grow_fraction, self.cfg.cpu_share, self._cores, team)

    def _can_grow(self) -> bool:
        if self.rounds.t_root is None or self.plan is None:
            return False
        if self.lockstep:
            return self._quota > 0
        return (self._grow_credit > 0
                and self._grow_start <= time.monotonic() < self._grow_deadline)

    def _grow_step(self) -> None:
        if self.lockstep:
            self.stats.iterations += self.rounds.grow_chunk()
            self._quota = 0
        else:
            # my CPU credit (time preempted is not the tree's), within my window of the tick
            cpu = time.thread_time()
            self.stats.iterations += self.rounds.grow_for(
                cpu + self._grow_credit, clock=time.thread_time, until=self._grow_deadline)
            self._grow_credit -= time.thread_time() - cpu
            self._grow_deadline = -math.inf

    def _check_blocked(self, why: str, **info: Any) -> None:
        """An e-stop if τ now hits a known obstacle (Section III-C): brake from τ(t_s)."""
        assert self.plan is not None
        t = self._t if self._t is not None else 0.0
        t_hit = blocked(self.knowledge, self.plan, t)
        if t_hit is None:
            return
        if self.plan_reason == "estop":  # already braking as hard as it can
            self._event("estop_blocked", plan=self.plan_id.to_wire() if self.plan_id else None,
                        collision_at=t_hit)
            return
        t_s = estop_switch(t, t_hit, self.lead, self.scen.world.dt)
        stop = emergency_stop(self.plan, t_s, self.scen.shape.a_max)
        self.stats.estops += 1
        self._event("estop", why=why, collision_at=t_hit, t_switch=t_s, **info)
        self._commit(stop, "estop", t_switch=t_s, why=why)

    def _commit(self, plan: Plan, reason: str, *, t_switch: float, **info: Any) -> None:
        """Relay τ_new around the ring and follow it."""
        epoch = max(self.proto.epoch, 0 if self.plan_id is None else self.plan_id.epoch)
        same = self.plan_id is not None and self.plan_id.epoch == epoch
        seq = self.plan_id.seq + 1 if same and self.plan_id is not None else 0
        pid = PlanId(epoch, seq, self.me)
        body = msg.plan_body(pid, plan, base=self.plan_id, t_switch=t_switch, reason=reason)
        try:  # what the others will check: a plan they would drop is never committed
            msg.parse_plan_msg(body, self.roster, self.limits)
        except WireError as err:
            self._event("plan_invalid", plan=pid.to_wire(), reason=reason, why=str(err)[:120])
            return
        old = None if self.plan is None else self.rounds.cost(self.plan)
        improvement = None if old is None or not math.isfinite(old) else old - plan.cost()
        self._relay(msg.PLAN, body)
        self.stats.commits += 1
        self._event("plan_committed", plan=pid.to_wire(), author=self.me, cost=plan.cost(),
                    reason=reason, improvement=improvement, t_switch=t_switch, **info)
        self._adopt(pid, plan, body, hops=0, t_switch=t_switch, reason=reason)

    def _adopt(self, pid: PlanId, plan: Plan, body: dict[str, Any], *, hops: int,
               t_switch: float, reason: str) -> None:
        self.plan, self.plan_id, self._plan_body = plan, pid, body
        self.plan_reason = reason
        self.stats.plans_adopted += 1
        self.node.send_world(msg.PLAN_REPORT, msg.plan_report_body(
            pid, plan, t_switch=t_switch, at=time.monotonic(), hops=hops))
        if self._t is not None and t_switch < self._t - 1e-9:
            self.stats.plans_late += 1
            self._event("plan_late", plan=pid.to_wire(), late=self._t - t_switch)
        if self.rounds.rnd >= 0:  # my tree was rooted on the old τ: restart the round on τ_new
            self.rounds.start(plan, pid, self.rounds.t_round, self.rounds.rnd, self.lead)
        if pid.author != self.me and self._t is not None:
            self._check_blocked("plan_adopted", plan=pid.to_wire())

    def _sync_neighbours(self, states: dict[int, msg.State]) -> None:
        """Anti-entropy: re-relay my τ when a neighbour's states show an older plan for
        ``RESEND_AFTER_TICKS`` of its ticks and ``RESEND_AFTER_MIN`` s (it missed a relay), at
        most once every ``RESEND_EVERY_TICKS`` of mine; before the mission by wall time."""
        if self.plan_id is None or self._plan_body is None:
            return
        now = time.monotonic()
        for r, st in states.items():
            if st.plan is not None and st.plan >= self.plan_id:
                self._behind_since.pop(r, None)
                continue
            k0, t0 = self._behind_since.setdefault(r, (st.k, now))
            lagging = (st.k - k0 >= RESEND_AFTER_TICKS and now - t0 > RESEND_AFTER_MIN
                       if st.k >= 0 else now - t0 > RESEND_AFTER)
            quiet = (self._last_k - self._last_resend_k >= RESEND_EVERY_TICKS
                     if st.k >= 0 else now - self._last_resend > RESEND_PERIOD)
            if lagging and quiet:
                self._last_resend, self._last_resend_k = now, self._last_k
                self._behind_since.pop(r, None)
                self.stats.resends += 1
                self._relay(msg.PLAN, self._plan_body)

    def _relay(self, kind: str, body: dict[str, Any]) -> None:
        self.node.relay(kind, body)

    # ------------------------------------------------------------------------------- bids

    def _send_bid(self, a: SendBid) -> None:
        """My bid goes to the holder I know by convergecast along the shorter way round: if a
        neighbour's bids come through me, one bundle goes on with theirs and mine (I wait for
        theirs, bounded, or they were here first and waited for mine)."""
        if a.to is None:
            return
        rnd = a.bid.round
        self._bid_round = max(self._bid_round, rnd)
        mine = {self.me: a.bid.to_body()}
        behind = self._behind(a.to)
        held = self._bundles.pop(rnd, None)
        if held is not None and held.to == a.to and held.behind == behind:
            self._pass_bids(a.to, {**held.bids, **mine})  # theirs came first
            return
        if held is not None:
            self._pass_bids(held.to, held.bids)
        if behind is None:  # nobody's bids come through me
            self._pass_bids(a.to, mine)
            return
        self._bundles[rnd] = _Bundle(a.to, mine, behind, time.monotonic() + self._bundle_wait())

    def _bid_wait(self) -> float:
        """How long the holder waits for a round's bids (s, wall)."""
        return self.cfg.nb_wait if self.lockstep else BID_WAIT_ROUNDS * self.scen.planner.round

    def _bundle_wait(self) -> float:
        return BUNDLE_WAIT * self._bid_wait()

    def _behind(self, to: int) -> int | None:
        """My neighbour whose way to robot ``to`` passes through me, if any."""
        for nb in self.node.neighbours:
            if nb is not None and nb != to and on_way(self.roster, nb, to, self.me):
                return nb
        return None

    def _pass_bids(self, to: int, bids: dict[int, dict[str, Any]]) -> None:
        """Tell ``bids`` to my neighbour toward holder ``to`` (the holder itself, at the end)."""
        for nb in self.node.neighbours:
            if nb is not None and (nb == to or on_way(self.roster, self.me, to, nb)):
                with contextlib.suppress(ValueError):  # (a rewire took it away just now)
                    self.node.tell(nb, msg.BIDS, msg.bids_body(to, list(bids.items())))
                return

    def _on_bids(self, r: RelayMessage) -> None:
        """A bundle from the neighbour behind me: every bid in it is for the holder and for
        the robots on the way (they learn the newest winner from it); then it goes on,
        with my own bids when I was waiting for it."""
        bundle = msg.parse_bids(r.body, self.roster)
        for sender, bid in bundle.bids:
            self._do(self.proto.on_bid(bid, sender))
        if bundle.to == self.me:
            return
        bodies = {int(rid): body for rid, body in r.body["bids"]}
        rounds = {bid.round for _, bid in bundle.bids}
        rnd = next(iter(rounds)) if len(rounds) == 1 else None
        held = None if rnd is None else self._bundles.get(rnd)
        if held is not None and held.behind == r.via and held.to == bundle.to:
            del self._bundles[rnd]  # I was waiting for it
            self._pass_bids(bundle.to, {**bodies, **held.bids})
        elif (held is None and rnd is not None and rnd > self._bid_round
              and r.via == self._behind(bundle.to)):
            # here before my own bid of that round (my tick is behind theirs): wait for it
            self._bundles[rnd] = _Bundle(bundle.to, bodies, r.via,
                                         time.monotonic() + self._bundle_wait())
        else:
            self._pass_bids(bundle.to, bodies)

    # ------------------------------------------------------------------------------- relays

    def _on_relay(self, r: RelayMessage) -> None:
        if r.kind == msg.PLAN:
            pm = msg.parse_plan_msg(r.body, self.roster, self.limits)
            if self.plan_id is None or pm.id > self.plan_id:
                self._adopt(pm.id, pm.plan, r.body, hops=r.hops, t_switch=pm.t_switch,
                            reason=pm.reason)
        elif r.kind == msg.OBSTACLES:
            fresh = self.rounds.learn(msg.parse_obstacles(r.body))
            if fresh:
                self.stats.obstacles_learnt += len(fresh)
                self._event("obstacle_learnt", obstacles=[o.id for o in fresh], via=r.origin)
        elif r.kind == msg.FAILURE:
            self.failed.add(msg.parse_failure(r.body, self.roster).robot)
        elif r.kind == msg.BIDS:
            self._on_bids(r)
        elif r.kind == msg.WINNER:
            w = msg.parse_winner(r.body, self.roster)
            if self.cfg.die_on_win and w.winner == self.me and not self.proto.has_token:
                os.kill(os.getpid(), signal.SIGKILL)  # before committing: the token dies with me
            sent = self._bid_wall.pop(w.round, None)
            if sent is not None and w.epoch == self.proto.epoch:
                self._latency.append(time.monotonic() - sent)
            self._do(self.proto.on_winner(w))  # (it re-checks my ring gap for a dead holder)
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
            # the robot that went, and any the walk skipped: the ring routes around them all
            for rid in dict.fromkeys([ev.robot, *self.node.gap()]):
                if rid not in self.failed:
                    self.failed.add(rid)
                    self._relay(msg.FAILURE, msg.failure_body(rid, ev.cause))
        else:
            self.failed.discard(ev.robot)
        self._stale.pop(ev.robot, None)
        self._do(self.proto.check_ring(self.node.prev, rnd=max(0, self.rounds.rnd)))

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
            "initial_holder": self.holder == self.me, "token": {"epoch": self.proto.epoch,
                                                 "holder": self.proto.holder,
                                                 "stale": self.proto.stale},
            "stop_reason": self.stop_reason,
            "cpu_s": time.process_time(),
            "mission_cpu_s": (None if self._cpu_first_tick is None
                              else time.process_time() - self._cpu_first_tick),
            "plan": None if self.plan_id is None else self.plan_id.to_wire(),
            "plan_digest": None if self.plan is None else self.plan.digest(),
            "neighbours": list(n.neighbours), "failed": sorted(self.failed),
            "drops": n.drops.as_dict(), "injected_drops": n.injected_drops,
            "traffic": dict(n.traffic),
            "relay_hops": n.flood.hops(),  # (relays by the hops of their first/fewest copy)
            "stats": {**{k: v for k, v in vars(self.stats).items() if k != "rejected"},
                      "rejected": dict(self.stats.rejected),
                      "tree_backoffs": self._yield.backoffs,  # (realtime: late ticks)
                      "tree_refills": self.rounds.tree.stats.refills,
                      "tree_refills_reused": self.rounds.tree.stats.refills_reused},
            "rewires": [{"cause": e.cause, "robot": e.robot, "old": list(e.old),
                         "new": list(e.new), "latency": e.latency} for e in n.rewires],
            "declared_keys": [[d.t, d.op, d.role, d.key] for d in n.declared_keys],
            "queried_keys": [k for _, k in n.queried_keys],
            "tree": self.rounds.tree.edge_sample().round(3).tolist(),  # (x, y) edges, for reports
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
