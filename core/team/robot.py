"""One robot's decision loop, pure of I/O: a loop body over what a poll of its transport brings.

Per tick it takes the world's tick (sensing), ends a round at a boundary, publishes its state,
answers with its command once its neighbours' states are in, and grows its tree until the next
tick (docs/protocol.md, "A tick"); when to wait is the clock's (:mod:`core.team.clock`), the
team's planning the :class:`~core.team.member.Member`'s.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.model.config import Scenario
from core.model.perimeter import wrap_pos
from core.team.clock import RobotConfig, TimeSource, make_clock
from core.team.controller import command, gains_of
from core.team.member import Member
from core.team.neighbourhood import Neighbourhood, angles
from core.team.report import robot_report
from core.team.stats import RobotStats
from core.team.transport import Transport
from core.wire import messages as msg
from core.wire.codec import DropReason, Message, WireError
from core.wire.events import EventKind

log = logging.getLogger(__name__)

HELLO_PERIOD = 0.2  # s, until the first tick
REPUBLISH_PERIOD = 0.03  # s, re-send this tick's state while a neighbour still waits for it
HEARTBEAT_PERIOD = 0.1  # s, state published before the first tick (links get confirmed)


@dataclass(frozen=True)
class Hooks:
    """What a shell adds to a robot's decisions, given at construction."""

    on_announced: Callable[[], None] | None = None  # announced a round's winner (fault injection)
    planning: Callable[[int], None] | None = None  # iterations done, during a long first plan


class RobotCore:
    """The decision loop of robot ``net.me``: call :meth:`step` with each poll's batch."""

    def __init__(self, scen: Scenario, net: Transport, *, seed: int, planner_seed: int,
                 cfg: RobotConfig | None = None, time: TimeSource | None = None,
                 viz: Any = None, pid: int = 0, hooks: Hooks | None = None) -> None:
        self.viz = viz  # Rerun logging of my view (None: off)
        self.scen, self.net, self.pid = scen, net, pid
        self.me = net.me
        self.roster = list(net.roster)
        self.cfg = cfg or RobotConfig()
        self.clock = make_clock(scen, self.cfg, time)
        self.shape = scen.shape.shape
        self.gains = gains_of(scen)
        self.stats = RobotStats()
        hooks = hooks or Hooks()
        self._planning = hooks.planning
        self.team = Member(scen, net, self.clock, seed=seed, planner_seed=planner_seed,
                           stats=self.stats, event=self.event, service=self._service,
                           on_announced=hooks.on_announced)
        self.nbh = Neighbourhood(self.roster)
        self.stop_reason: str | None = None
        self.exit = False  # the world said exit
        self.ticking = False
        self.last_tick_wall = self.clock.now()
        self._tick: tuple[msg.Tick, np.ndarray, np.ndarray] | None = None  # (tick, τ(t), τ'(t))
        self._phi = 0.0
        self._state: msg.State | None = None  # my latest state
        self._republish_at = 0.0
        self._nb_deadline = 0.0
        self._next_hello = 0.0
        self._next_heartbeat = 0.0
        self._backlog: list[Any] = []

    # ------------------------------------------------------------------------------- loop

    def step(self, res: Any) -> None:
        """One turn of the loop: what the poll brought, then what is due."""
        while self._backlog:
            self._handle(self._backlog.pop(0))
        self.nbh.update(res.states)
        self._handle(res)
        if self.nbh.newly_confirmed(self.net.neighbours, self.net.link_confirmed):
            self._republish()
        self._housekeeping()
        now = self.clock.now()
        self.team.relink()
        self.team.expire(now)
        if self._tick is not None:
            self._try_finish_tick()
        elif self.clock.window_work(now):
            self._due_round()  # (realtime: the window is open)
        elif self._can_grow():
            self.stats.iterations += self.clock.grow(self.team.rounds)

    def stop(self, reason: str) -> None:
        """The shell stops the loop (``terminated``, ``orphaned``, ``world_silent``)."""
        self.stop_reason = reason

    def _service(self, done: int) -> None:
        """During a long first plan (``done`` iterations): keep the transport serviced."""
        self._backlog.append(self.net.poll(0.0))
        if self._planning is not None:
            self._planning(done)

    def poll_timeout(self) -> float:
        """How long to wait for the next message: a message wakes the loop anyway."""
        c = self.clock
        now = c.now()
        if self._tick is not None:  # waiting for neighbours' states, until the deadline
            if c.lockstep and self.team.protocol_busy(now):
                return 0.01
            return min(0.05, max(0.0, self._nb_deadline - now))
        if self._can_grow():
            return 0.0
        wait = c.grow_start - now  # realtime: until my tree's window opens
        opens = c.round_at is not None or c.grow_start < c.grow_deadline
        return min(0.05, wait) if 0 < wait and opens else 0.05

    def _handle(self, res: Any) -> None:
        """Rewires, then relays and the world's messages (the clock says which first).

        In ``realtime`` a tick's answer cannot wait, the relays that came with it can: the
        command of tick ``k`` follows ``τ(t_k)``, and a ``τ_new`` switches at ``t_k + dt`` at
        the earliest. In ``lockstep`` relays come first, so the outcome does not depend on how
        messages were batched.
        """
        for ev in res.rewires:
            self._on_rewire(ev)
        if self.clock.relays_first:
            self._handle_relays(res.relays)
        self._handle_world(res.world)
        if not self.clock.relays_first:
            self._handle_relays(res.relays)

    def _handle_relays(self, relays: list[Any]) -> None:
        if relays:
            with self.clock.on_tree_credit():  # planning work too (bids, winner, τ_new)
                for r in relays:
                    self._guarded(self.team.on_relay, r)

    def _handle_world(self, world: list[Message]) -> None:
        ticks: list[msg.Tick] = []
        for m in world:
            if m.sender != msg.WORLD:
                self.net.drops.add(DropReason.WRONG_SENDER)
                continue
            self._guarded(self._on_world, m, ticks)
        if ticks:
            newest = max(ticks, key=lambda tk: tk.k)
            self.stats.skipped_ticks += len(ticks) - 1
            self._guarded(self._on_tick, newest)
            self._guarded(self.team.took_tick)  # (lockstep: the relays that waited for it)

    def _guarded(self, fn: Any, *args: Any) -> None:
        """Run a message handler: a bad message is dropped and counted, never raised."""
        try:
            fn(*args)
        except WireError as err:
            self.net.drops.add(err.reason)
            if fn == self.team.on_relay:
                self.stats.rejected[args[0].kind] += 1
        except Exception:  # a bug must not take the robot down: count it and say where
            self.net.drops.add("handler_error")
            log.exception("a handler failed (%s)", getattr(fn, "__name__", fn))

    def _republish(self) -> None:
        if self._state is not None:
            self.net.publish_state(self._state)

    def _publish_state(self, k: int, phi: float | None) -> None:
        self._state = msg.State(k, None if phi is None else float(phi), self.team.book.id)
        self.net.publish_state(self._state)

    def _housekeeping(self) -> None:
        now = self.clock.now()
        if (self.clock.lockstep and self.ticking and self._tick is None
                and self._state is not None and now >= self._republish_at):
            # States are sent with Zenoh's DROP policy (the newest supersedes a lost one); one
            # lost in a burst of relays would leave a neighbour waiting for it until its
            # --nb-wait: while the world waits for somebody, say it again. (In realtime nobody
            # waits for a state: the next tick's supersedes it within dt.)
            self.net.publish_state(self._state)
            self._republish_at = now + REPUBLISH_PERIOD
        if self.ticking:
            return
        if now >= self._next_hello:
            self._next_hello = now + HELLO_PERIOD
            linked = self.net.ready() and self.net.confirmed()
            self.net.send_world(msg.Hello(self.net.incarnation, self.pid, linked,
                                          self.team.started))
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + HEARTBEAT_PERIOD
            self._publish_state(-1, None)
            self.team.sync(self.nbh.states(self.net.neighbours), self.team.k)

    # ------------------------------------------------------------------------------- world

    def _on_world(self, m: Any, ticks: list[msg.Tick]) -> None:
        if m.kind == msg.TICK:
            ticks.append(m.body)
        elif m.kind == msg.START:
            start = m.body
            if start.holder != self.team.holder:
                raise WireError(DropReason.BAD_BODY, "start names another token holder")
            self.team.start()
        elif m.kind == msg.STOP:
            self.stop_reason = m.body.reason
        elif m.kind == msg.EXIT:  # (normally after stop; the world never sends it alone)
            self.stop_reason, self.exit = self.stop_reason or "exit", True
        else:
            raise WireError(DropReason.UNKNOWN_KIND, m.kind)

    def _on_tick(self, tick: msg.Tick) -> None:
        if tick.k <= self.team.k:
            return
        if abs(tick.t - tick.k * self.scen.world.dt) > self.scen.world.dt / 2:
            raise WireError(DropReason.BAD_BODY, f"tick {tick.k} at t={tick.t}: not k·dt")
        if self._tick is not None:
            self.stats.skipped_ticks += 1
        self._due_round()  # (realtime: my state of the last tick, if its window did not open)
        c, team = self.clock, self.team
        self.ticking = True
        team.take_tick(tick.k, tick.t)
        self.last_tick_wall = c.now()
        self.stats.ticks += 1
        c.observe(tick.k, tick.late, self.last_tick_wall)
        after = not c.lockstep and team.plan is not None
        if not after:
            team.sense(tick.obs, tick.p)
        if team.plan is None:  # the world only ticks once every robot holds τ; be safe
            self.net.hold_losses(False)
            self.net.send_world(msg.Cmd(tick.k, np.zeros(2), None))
            return
        if c.lockstep:  # (realtime: once the tick is answered, in the tree's window)
            team.round(tick.t)
        q, qd, _ = team.plan.state(np.array(tick.t))
        _, phi = self.shape.to_body(tick.p, q)
        self._phi = float(phi)
        if c.lockstep:  # (my neighbours wait for it before they answer; in realtime it
            self._publish_state(tick.k, self._phi)  # goes out in my tree's window)
            self.net.hold_losses(False)  # a death seen before this tick: after it, now
        self._tick = (tick, q, qd)
        self._nb_deadline = c.now() + c.state_wait()
        self._republish_at = c.now() + REPUBLISH_PERIOD
        self._try_finish_tick()
        if after:  # realtime, once the tick is answered (an e-stop switches at t_k + dt at
            team.sense(tick.obs, tick.p)  # the earliest)

    def _try_finish_tick(self) -> None:
        """Answer the pending tick once both neighbours' states of it are in (or time is up)."""
        assert self._tick is not None and self.team.plan is not None
        (tick, q, qd), team, c = self._tick, self.team, self.clock
        nbs = [r for r in dict.fromkeys(self.net.neighbours) if r is not None]
        waiting, latest = self.nbh.waiting(nbs, tick.k)
        now = c.now()
        if waiting and now < self._nb_deadline:
            if now >= self._republish_at:
                # A neighbour wired in after this tick's state went out (a rewire races the
                # declaration of its subscriber) would otherwise never get it: say it again.
                self._republish()
                self._republish_at = now + REPUBLISH_PERIOD
            return
        if c.lockstep and team.protocol_busy(now):
            return  # the holder decides the round (and sees τ_new out) within the tick
        self.nbh.timed_out(waiting, latest)
        self.stats.nb_timeouts += len(waiting)
        if waiting and c.lockstep:  # (in realtime nobody waits: not worth an event)
            self.stats.failsafes["state_wait"] += 1  # (a death rewires: a frozen neighbour)
            self.event(EventKind.NB_TIMEOUT, robots=waiting, k=tick.k)
        angle = angles(latest)
        prev, nxt = self.net.neighbours
        a_prev, a_next = neighbour_angles(self._phi, angle.get(prev), angle.get(nxt))
        cmd = command(self.shape, tick.p, a_prev, a_next, q, qd, self.gains,
                      n=len(self.roster) - len(team.failed))
        self.net.send_world(msg.Cmd(tick.k, cmd.w, team.book.id))
        if self.viz is not None:
            self.viz.tick(tick.t, tick.p, q, cmd.e_rho, cmd.e_drho, cmd.e_phi,
                          (a_prev, a_next), (prev, nxt), team.rounds.tree)
        self._tick = None
        # (realtime: the round's end, the next root and the bids wait for the tree's window:
        # every robot reaches a boundary on the same tick, and that tick's answers share the
        # cores)
        c.defer(tick.t, tick.k)
        team.sync(self.nbh.states(self.net.neighbours), team.k)
        c.answered(tick.k, c.now(), len(self.roster) - len(team.failed))
        if c.lockstep:  # (the world kills between ticks: the death counts from the next one)
            self.net.hold_losses(True)

    def _due_round(self) -> None:
        """Realtime: what the last answered tick left for the tree's window, if still to do.

        First my state of that tick: my neighbours use it at the next tick, and nobody waits
        for it. Then the round boundary work, paid from the tree's credit, started only before
        the window's end (else the next tick's answer would wait for it: the next tick's
        window ends the same round)."""
        c = self.clock
        k = c.take_state()
        if k is not None:
            self._publish_state(k, self._phi)
        t = c.take_round()
        if t is not None:
            with c.on_tree_credit():
                self.team.round(t)

    def busy(self) -> bool:
        """Whether a step would do something without a new message or time passing (a chunk
        to grow, a batch taken while planning)."""
        return bool(self._backlog) or (self._tick is None and self._can_grow())

    def _can_grow(self) -> bool:
        rounds = self.team.rounds
        if rounds.t_root is None or self.team.plan is None:
            return False
        return self.clock.can_grow(self.clock.now())

    def _on_rewire(self, ev: Any) -> None:
        """A neighbour is gone (or back): report it, relay ``failure``, tell the new one.

        The new neighbour may have missed my state of this tick; publishing it again here,
        and once more when it shows it is wired to me, gets it there.
        """
        self._republish()
        self.event(EventKind.REWIRE, robot=ev.robot, cause=ev.cause, old=list(ev.old),
                   new=list(ev.new), seen_at=ev.seen_at, done_at=ev.done_at,
                   latency=ev.latency)
        self.nbh.forget(ev.robot)
        self.team.on_failure(ev)

    # ------------------------------------------------------------------------------- output

    def event(self, kind: str, **fields: Any) -> None:
        t = -1.0 if self.team.t is None else self.team.t
        self.net.send_world(msg.Event(kind, float(t), fields))
        if self.viz is not None:
            self.viz.event(kind, t, fields)

    def report(self) -> dict[str, Any]:
        """The robot's side of its report (the shell adds the process and the network)."""
        return robot_report(self)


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
