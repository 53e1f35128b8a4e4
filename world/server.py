"""The world process of a distributed run: simulator and referee (``python -m world``).

It owns the mission clock and the truth: true robot positions, every obstacle (known or not),
the committed plan ``τ``. Per tick ``k`` at ``t = k·dt`` it

1. applies the scripted faults due (SIGKILL / SIGSTOP of a robot's process);
2. sends each live robot its own noisy position (:class:`~world.noise.LocalizationNoise`, drawn
   in ring order as ``ringfence sim`` does) and the true obstacles within ``sensing_range`` of
   its true position;
3. measures the truth with the :class:`~core.model.referee.Referee` (``e_ρ, e_δρ, e_φ`` per robot
   in the live ring order, clearance of ``τ(t)`` to all true obstacles, collisions);
4. collects the velocity commands: ``lockstep`` waits until every live robot answered tick
   ``k`` (or ``tick_deadline`` passes, so a dead or frozen robot never stalls it) and, before a
   tick at or after a new plan's switch time, until every live robot holds that plan;
   ``realtime`` ticks every ``dt`` of wall time and counts robots that fall behind (it sleeps
   through the tick and takes the answers at its end, not one wake-up per answer);
5. integrates every live robot's held command (clamped to ``team.v_max``) with RK4.

Before tick 0 it waits for every robot's ``hello`` (both ring links confirmed), sends
``start``, and waits until every live robot holds the first plan. It learns plans only from
the robots (``plan`` reports, validated), and a robot's death from its liveliness token or
from the fault it applied itself. It never imports robot code.
"""

from __future__ import annotations

import json
import math
import os
import queue
import sys
import time
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from core.model.collision import CollisionChecker
from core.model.config import Scenario
from core.model.geometry import Obstacle
from core.model.mission import at_goal, mission_draws, token_holder
from core.model.referee import Referee
from core.ports import WorldViz
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.codec import DropCounter, DropReason, WireError
from core.wire.keys import RunKeys
from core.wire.messages import PlanId, PlanLimits
from world.faults import HOLDER, SIGNALS, FaultSpec
from world.ledger import Ledger, token_summary
from world.motion import step_robots
from world.noise import LocalizationNoise
from world.output import write_metrics, write_summary
from world.runfiles import plans_of, write_plans
from world.sensing import Sensor

MAX_EVENTS_PER_ROBOT = 5000
SENSE_REFRESH = 20  # ticks: the obstacles in range are re-sent at least this often
BEHIND_STREAK = 3  # realtime: consecutive late ticks before a robot is reported behind
_BLOCK = {"congestion_control": zenoh.CongestionControl.BLOCK, "express": True}


def refresh_due(k: int, rid: int, period: int = SENSE_REFRESH) -> bool:
    """Tick ``k`` re-sends robot ``rid`` its obstacle field: once every ``period`` ticks, at the
    robot's own phase, so at most ``⌈N / period⌉`` of ``N`` robots get it on any one tick."""
    return (k + rid) % period == 0


@dataclass
class ServerOptions:
    """Run-time knobs of the world (the scenario holds the rest)."""

    clock: str = "lockstep"
    settle: float = 0.0  # keep running this long after the goal (s of mission time)
    time_limit: float | None = None  # mission time limit (default: the scenario's)
    tick_deadline: float = 1.0  # lockstep: longest wait (wall s) for a tick's answers
    startup_timeout: float = 60.0  # wall s to wait for every robot's hello
    plan_timeout: float = 600.0  # wall s to wait for the first plan
    pids_file: Path | None = None  # {"robots": {"<id>": pid}} written by the launcher
    progress_period: float = 0.1  # wall s between progress lines
    parent_pid: int | None = None


@dataclass
class RobotView:
    """What the world knows of one robot."""

    rid: int
    inc: str | None = None
    pid: int | None = None
    linked: bool = False
    started: bool = False
    live: bool = True  # in the ring (not failed)
    tokens: set[str] = field(default_factory=set)
    w: np.ndarray = field(default_factory=lambda: np.zeros(2))  # held command
    cmd_k: int = -1
    cmd_plan: PlanId | None = None  # the plan it followed for tick cmd_k
    plan: PlanId | None = None
    late: int = 0
    streak: int = 0
    events: int = 0
    bye: bool = False
    seen: tuple[int, ...] | None = None  # obstacle ids last sent


class World:
    """One run's world; :meth:`run` plays the mission and returns the summary."""

    def __init__(self, scen: Scenario, session: zenoh.Session, *, run_id: str, seed: int,
                 faults: list[FaultSpec], opts: ServerOptions, out: Path,
                 emit: Callable[[dict[str, Any]], None] = lambda _m: None,
                 viz: WorldViz | None = None) -> None:
        self.viz = viz or WorldViz()  # Rerun logging of the truth (a no-op when off)
        self.scen = scen
        self.session = session
        self.keys = RunKeys(run_id)
        self.run_id = run_id
        self.seed = seed
        self.opts = opts
        self.out = out
        self.emit = emit
        self.roster = list(range(scen.team.robots))
        self.holder = token_holder(seed, self.roster)
        self.faults = sorted(f for f in faults if f.robot in self.roster or f.robot == HOLDER)
        self.token = (0, self.holder)  # (epoch, robot) the robots' events say holds the token
        self._unreported: set[PlanId] = set()  # named in commands, never reported: not waited
        sc = scen.shape
        self.shape = sc.shape
        self.limits = PlanLimits.of(sc)
        draws = mission_draws(scen, seed)
        self.p = draws.positions.copy()
        nz = scen.noise
        self.noise = LocalizationNoise(nz.mean_error, nz.max_error,
                                       np.random.default_rng(draws.noise_seed))
        truth = CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds, sc.margin,
                                 sc.q_min, sc.q_max)
        self.referee = Referee(sc.shape, truth)
        self.sensor = Sensor(scen.world.obstacles, scen.world.sensing_range)
        self.robots = {r: RobotView(r) for r in self.roster}
        self.ledger = Ledger()
        self.drops = DropCounter()
        self.robot_drops: dict[int, Counter[str]] = {r: Counter() for r in self.roster}
        self.rows: list[tuple] = []
        self.t = 0.0
        self.k = 0
        self.terminate = False
        self.overruns = 0
        self._late_prev = 0  # robots late with the previous tick (told to all with the next)
        self.late_by_tick: list[tuple[int, int]] = []  # (k, robots late) where any was
        self.divergence = {"ticks": 0, "effective_ticks": 0, "longest_ticks": 0, "run": 0}
        self.reached_at: float | None = None
        self._ending = False
        self._pids: dict[int, int] | None = None
        self._q: queue.SimpleQueue[tuple[str, str, Any]] = queue.SimpleQueue()
        self._wall0 = time.monotonic()
        self._mission_wall0: float | None = None
        self._mission_cpu0: float | None = None  # process CPU time when the mission started
        self._next_progress = 0.0
        self._next_watchdog = 0.0
        k = self.keys
        q = self._q
        self._sub = session.declare_subscriber(
            k.world_from_all(),
            lambda s: q.put(("data", str(s.key_expr), s.payload.to_bytes())))
        self._alive_sub = session.liveliness().declare_subscriber(
            k.alive_all(),
            lambda s: q.put(("alive", str(s.key_expr), s.kind == zenoh.SampleKind.DELETE)),
            history=True)
        self._pubs = {r: session.declare_publisher(k.world_to(r), **_BLOCK)
                      for r in self.roster}

    # ------------------------------------------------------------------------------- phases

    def run(self) -> dict[str, Any]:
        """Start-up, first plan, then tick to the goal (+ settle) or the time limit."""
        reason = self._startup()
        if reason is None:
            reason = self._mission()
        return self._finish(reason)

    def ring(self) -> list[int]:
        """Live robots in ring (roster) order."""
        return [r for r in self.roster if self.robots[r].live]

    def _startup(self) -> str | None:
        """Wait for hellos, send start, wait for the first plan; None when motion can start."""
        opts = self.opts
        deadline = time.monotonic() + opts.startup_timeout
        while not all(v.inc and v.linked for v in self.robots.values()):
            if self._stopped() or time.monotonic() > deadline:
                break
            self._pump(0.05)
        if self._stopped():
            return "terminated"
        for v in self.robots.values():
            if v.inc is None:
                self._fail(v.rid, "missing", None)
        if not self.ring():
            return "no_robots"
        self._event("team_ready", robots=self.ring())
        deadline = time.monotonic() + opts.plan_timeout
        next_start = 0.0
        while True:
            live = self.ring()
            rec = self.ledger.newest
            if rec is not None and all(self.robots[r].plan == rec for r in live):
                break
            if self._stopped():
                return "terminated"
            if not live:
                return "no_robots"
            if time.monotonic() > deadline:
                return "no_first_plan"
            if any(e["kind"] == "no_plan" for e in self.ledger.events):
                return "no_plan"
            if time.monotonic() >= next_start:
                next_start = time.monotonic() + 0.3
                for r in live:
                    if not self.robots[r].started:
                        self._send(r, msg.START, msg.start_body(self.holder, self.roster))
            self._pump(0.02)
            self._progress(phase="planning")
        self._settle()
        self._event("mission_started", plan=self.ledger.newest.to_wire() if self.ledger.newest
                    else None)
        return None

    def _settle(self) -> None:
        """Realtime: before tick 0, wait as long again as the first plan took to reach every
        robot (at least ``2·dt``, at most a round).

        When the last robot reports τ, copies of it are still going round the ring (relayed
        both ways, and reported by each robot that adopts them); tick 0 sent into that tail was
        answered late by the robots still busy with it (N = 30: ~90 late answers in the first
        10 ticks and 12–14 ``robot_behind`` events in the first 0.5 s, against 9–20 and none).
        """
        rec = self.ledger.newest_record
        if self.opts.clock != "realtime" or rec is None:
            return
        dt = self.scen.world.dt
        spread = rec.spread() or 0.0
        until = time.monotonic() + min(max(2 * dt, spread), self.scen.planner.round)
        while time.monotonic() < until and not self._stopped():
            self._pump(max(0.0, min(0.02, until - time.monotonic())))

    def _mission(self) -> str:
        sc, dt = self.scen.shape, self.scen.world.dt
        limit = self.opts.time_limit or self.scen.time_limit
        reached_at: float | None = None
        self._mission_wall0 = time.monotonic()
        self._mission_cpu0 = time.process_time()
        while True:
            self._apply_faults()
            ring = self.ring()
            if not ring:
                return "no_robots"
            plan = self.ledger.plan
            assert plan is not None
            est = self.p[ring] + self.noise.sample(len(ring))
            seen = self.sensor.in_range(self.p[ring])
            for i, r in enumerate(ring):
                obs = self._sensed(self.robots[r], seen[i])
                self._send(r, msg.TICK, msg.tick_body(self.k, self.t, est[i], obs,
                                                      self._late_prev))
            q, _, _ = plan.state(np.array(self.t))
            m = self.referee.measure(self.t, q, self.p, ring)
            self.rows.extend(m.rows())
            self.viz.tick(self.t, q, self.p, ring, m, plan, seen)
            self._collect(ring)
            self._divergence(ring)
            if self._stopped():
                return "terminated"
            ring = self.ring()
            w = np.array([self.robots[r].w for r in ring]).reshape(-1, 2)
            self.p[ring] = step_robots(self.p[ring], w, dt, self.scen.team.v_max)
            self.t = round(self.t + dt, 9)
            self.k += 1
            plan = self.ledger.plan
            assert plan is not None
            if reached_at is None and at_goal(plan, self.t, sc):
                reached_at = self.reached_at = self.t
                self._event("goal_reached")
            self._progress(phase="mission")
            if reached_at is not None and self.t >= reached_at + self.opts.settle - 1e-9:
                return "goal"
            if self.t >= limit:
                self._event("time_limit")
                return "time_limit"

    def _sensed(self, v: RobotView, seen: list[Obstacle]) -> list[Obstacle] | None:
        """The tick's obstacle field: the set when it changed, and again every
        ``SENSE_REFRESH`` ticks (at robot ``i``'s own phase ``k ≡ −i``: the robots' refreshes
        are spread over the period, not all encoded, sent and parsed on one tick), else None."""
        ids = tuple(o.id for o in seen)
        if ids != v.seen or refresh_due(self.k, v.rid):
            v.seen = ids
            return seen
        return None

    def _collect(self, ring: list[int]) -> None:
        """Gather the answers of tick k (see the module docstring for the two clocks)."""
        now = time.monotonic()
        if self.opts.clock == "lockstep":
            deadline = now + self.opts.tick_deadline
            while True:
                waiting = [r for r in self.ring() if self.robots[r].cmd_k < self.k]
                if not waiting:
                    self._note_late(0)
                    break
                if time.monotonic() >= deadline or self._stopped():
                    self._note_late(len(waiting))
                    for r in waiting:
                        self.robots[r].late += 1
                    self._event("tick_deadline", robots=waiting)
                    break
                self._pump(min(0.05, max(0.0, deadline - time.monotonic())))
            self._plan_barrier(deadline)
            return
        assert self._mission_wall0 is not None
        next_wall = self._mission_wall0 + (self.k + 1) * self.scen.world.dt
        if now > next_wall:
            self.overruns += 1
        while (left := next_wall - time.monotonic()) > 0 and not self._stopped():
            time.sleep(min(left, 0.05))  # (the answers wait in the queue)
        self._pump(0.0)
        late = 0
        for r in self.ring():
            v = self.robots[r]
            if v.cmd_k < self.k:
                late += 1
                v.late += 1
                v.streak += 1
                if v.streak == BEHIND_STREAK:
                    self._event("robot_behind", robot=r, ticks=v.streak)
            else:
                if v.streak >= BEHIND_STREAK:
                    self._event("robot_caught_up", robot=r, ticks=v.streak)
                v.streak = 0
        self._note_late(late)

    def _note_late(self, n: int) -> None:
        """``n`` robots answered tick k late: the next tick tells them all; kept if any."""
        self._late_prev = n
        if n:
            self.late_by_tick.append((self.k, n))

    def _plan_barrier(self, deadline: float) -> None:
        """Lockstep: no tick at or after τ_new's switch time until every live robot holds it.

        A plan a robot already follows (its command names it) but has not reported yet is
        waited for too: its switch time is not known.
        """
        while True:
            newest = self._newest_named()
            rec = self.ledger.plans.get(newest) if newest is not None else None
            if newest is None or rec is not None:
                break
            if time.monotonic() >= deadline:  # never reported (dropped as invalid?): once
                self._unreported.add(newest)
                self._event("plan_unreported", plan=newest.to_wire())
                break
            self._pump(min(0.05, max(0.0, deadline - time.monotonic())))
        if newest is None or rec is None:
            return
        if rec.t_switch > self.t + self.scen.world.dt + 1e-9:
            return
        while True:
            behind = [r for r in self.ring()
                      if self.robots[r].plan is None or self.robots[r].plan < newest]
            if not behind:
                return
            if time.monotonic() >= deadline or self._stopped():
                self._event("plan_barrier_timeout", plan=newest.to_wire(), robots=behind)
                return
            self._pump(min(0.05, max(0.0, deadline - time.monotonic())))

    def _track_token(self, ev: dict[str, Any]) -> None:
        """Follow the token through the robots' events (for ``--kill holder@T``)."""
        epoch = ev.get("epoch")
        if not isinstance(epoch, int):
            return
        if ev["kind"] in ("token_taken", "token_regenerated"):
            who = ev["robot_from"]
        elif ev["kind"] == "token_passed" and ev.get("to") in self.robots:
            who = ev["to"]
        else:
            return
        if epoch >= self.token[0]:
            self.token = (epoch, who)

    def _newest_named(self) -> PlanId | None:
        """The newest plan id reported, or named in a live robot's command."""
        ids = [v.cmd_plan for v in self.robots.values()
               if v.live and v.cmd_plan is not None and v.cmd_plan not in self._unreported]
        if self.ledger.newest is not None:
            ids.append(self.ledger.newest)
        return max(ids, default=None)

    def _divergence(self, ring: list[int]) -> None:
        """Referee of plan agreement: ticks in which live robots followed different plans.

        ``effective``: some robot still followed an older plan after the newest one's switch
        time (the trajectories really differ then; before it they coincide).
        """
        ids = [self.robots[r].cmd_plan for r in ring if self.robots[r].cmd_k == self.k]
        ids = [i for i in ids if i is not None]
        d = self.divergence
        if len(set(ids)) <= 1:
            d["run"] = 0
            return
        d["ticks"] += 1
        newest = max(ids)
        rec = self.ledger.plans.get(newest)
        if rec is not None and self.t >= rec.t_switch - 1e-9:
            d["effective_ticks"] += 1
            d["run"] += 1
            d["longest_ticks"] = max(d["longest_ticks"], d["run"])
        else:
            d["run"] = 0

    def _finish(self, reason: str) -> dict[str, Any]:
        """Tell every robot to stop, wait briefly for their byes, write the outputs."""
        self._event("mission_end", reason=reason)
        self._ending = True  # robots leaving from now on are not failures
        for r in self.roster:
            self._send(r, msg.STOP, {"reason": reason})
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            if all(v.bye for v in self.robots.values() if v.live and v.inc):
                break
            self._pump(0.05)
        for r in self.roster:  # nobody leaves before everyone took its final report
            self._send(r, msg.EXIT, {})
        summary = self.summary(reason)
        write_summary(self.out / "world-summary.json", summary)
        write_metrics(self.out / "metrics.csv", self.rows)
        write_plans(self.out / "plans.json", self.scen, plans_of(self.ledger))
        return summary

    # ------------------------------------------------------------------------------- inputs

    def _pump(self, timeout: float) -> None:
        """Handle queued samples, waiting up to ``timeout`` s for the first."""
        try:
            item = self._q.get(timeout=timeout) if timeout > 0 else self._q.get_nowait()
        except queue.Empty:
            item = None
        while item is not None:
            tag, key, data = item
            if tag == "alive":
                self._on_alive(key, data)
            else:
                self._on_data(key, data)
            try:
                item = self._q.get_nowait()
            except queue.Empty:
                item = None
        self._watchdog()

    def _on_alive(self, key: str, gone: bool) -> None:
        parsed = self.keys.parse_alive(key)
        if parsed is None or parsed[0] not in self.robots:
            return
        v = self.robots[parsed[0]]
        if gone:
            v.tokens.discard(parsed[1])
            if not v.tokens and v.live and v.inc is not None and not self._ending:
                self._fail(v.rid, "lost", None)
        else:
            v.tokens.add(parsed[1])

    def _on_data(self, key: str, payload: bytes) -> None:
        rid = self.keys.parse_world_from(key)
        if rid is None or rid not in self.robots:
            self.drops.add("unknown_robot")
            return
        try:
            m = wire.decode(payload, max_bytes=msg.PLAN_MAX_BYTES)
            if m.sender != rid:
                raise WireError(DropReason.WRONG_SENDER, f"{m.sender} on robot {rid}'s key")
            self._dispatch(self.robots[rid], m)
        except WireError as err:
            self.drops.add(err.reason)
            self.robot_drops[rid][err.reason.value] += 1
        except Exception:  # a bug must not take the referee down: count it and say where
            self.drops.add("handler_error")
            self.robot_drops[rid]["handler_error"] += 1
            traceback.print_exc(file=sys.stderr)

    def _dispatch(self, v: RobotView, m: wire.Message) -> None:
        if m.kind == msg.CMD:
            cmd = msg.parse_cmd(m.body, self.roster)
            if v.live and self.k >= cmd.k >= v.cmd_k:
                v.w, v.cmd_k, v.cmd_plan = cmd.w, cmd.k, cmd.plan
                if cmd.plan is not None and (v.plan is None or cmd.plan > v.plan):
                    v.plan = cmd.plan
        elif m.kind == msg.PLAN_REPORT:
            rep = msg.parse_plan_report(m.body, self.roster, self.limits, self.ledger.known)
            rec = self.ledger.plan_report(v.rid, rep)
            if v.plan is None or rep.id > v.plan:
                v.plan = rep.id
            if self.ledger.check_everywhere(rec, self.ring(), time.monotonic()):
                hops = max(h for _, h in rec.adopted.values())
                self._event("plan_everywhere", plan=rep.id.to_wire(), latency=rec.spread(),
                            hops=hops)
        elif m.kind == msg.EVENT:
            ev = msg.parse_event(m.body)
            v.events += 1
            if v.events > MAX_EVENTS_PER_ROBOT:
                raise WireError(DropReason.QUEUE_FULL, "too many events")
            if ev["t"] < 0:
                ev["t"] = self.t
            ev = {**ev, "robot_from": v.rid}
            if self._ending:
                ev["after_end"] = True  # e.g. rewires around robots that already left
            if ev["kind"] == "rewire" and not self._ending:  # (not robots leaving at the end)
                self.ledger.rewire(v.rid, msg.check_rewire(ev, self.roster))
            self._track_token(ev)
            self._record(ev)
        elif m.kind == msg.HELLO:
            h = msg.parse_hello(m.body)
            v.inc, v.pid, v.linked, v.started = h.inc, h.pid, h.linked, h.started
        elif m.kind == msg.BYE:
            v.bye = True
        else:
            raise WireError(DropReason.UNKNOWN_KIND, m.kind)

    # ------------------------------------------------------------------------------- faults

    def _apply_faults(self) -> None:
        while self.faults and self.faults[0].t <= self.t + 1e-9:
            f = self.faults.pop(0)
            if f.robot == HOLDER:
                f = FaultSpec(f.t, self.token[1], f.kind)
            v = self.robots[f.robot]
            if not v.live or len(self.ring()) <= 1:
                self._event("fault_skipped", robot=f.robot, fault=f.kind, why="not live")
                continue
            pid = self._pid_of(f.robot)
            if pid is None:
                self._event("fault_skipped", robot=f.robot, fault=f.kind, why="pid unknown")
                continue
            at = time.monotonic()
            try:
                os.kill(pid, SIGNALS[f.kind])
            except ProcessLookupError:
                pass
            self._fail(f.robot, f.kind, at)

    def _pid_of(self, rid: int) -> int | None:
        """The launcher's pid for ``rid`` if the robot reported the same pid in its hello."""
        if self._pids is None and self.opts.pids_file is not None:
            try:
                raw = json.loads(Path(self.opts.pids_file).read_text())
                self._pids = {int(k): int(p) for k, p in raw["robots"].items()}
            except (OSError, ValueError, KeyError, TypeError):
                self._pids = None
        pid = (self._pids or {}).get(rid)
        return pid if pid is not None and pid == self.robots[rid].pid else None

    def _fail(self, rid: int, kind: str, at: float | None) -> None:
        """Robot ``rid`` leaves the ring: no more ticks, its true position stays put."""
        v = self.robots[rid]
        if not v.live:
            return
        v.live = False
        v.w = np.zeros(2)
        self.ledger.failure(rid, kind, self.t, at)
        self._event({"kill": "robot_killed", "freeze": "robot_frozen", "lost": "robot_lost",
                     "missing": "robot_missing"}[kind], robot=rid)

    # ------------------------------------------------------------------------------- outputs

    def _send(self, rid: int, kind: str, body: dict[str, Any]) -> None:
        self._pubs[rid].put(wire.encode(kind, body, sender=msg.WORLD, seq=self.k))

    def _event(self, kind: str, **fields: Any) -> None:
        ev = {"t": self.t, "kind": kind, **fields}
        self.viz.event(ev)
        self._record(ev)

    def _record(self, ev: dict[str, Any]) -> None:
        self.ledger.events.append(ev)
        self.emit({"event": ev})

    def _progress(self, phase: str) -> None:
        now = time.monotonic()
        if now < self._next_progress:
            return
        self._next_progress = now + self.opts.progress_period
        plan = self.ledger.plan
        dist = cost = None
        if plan is not None:
            nc = self.shape.n_c
            q = plan.state(np.array(self.t))[0]
            dist = float(np.hypot(*(q - self.scen.shape.goal)[nc:nc + 2]))
            cost = plan.cost()
        self.emit({"progress": {"phase": phase, "t": self.t, "dist": dist, "cost": cost,
                                "alive": len(self.ring()), "robots": len(self.roster),
                                "min_clearance": _finite(self.referee.min_clearance),
                                "wall": now - self._wall0}})

    def _stopped(self) -> bool:
        return self.terminate

    def _watchdog(self) -> None:
        now = time.monotonic()
        if now < self._next_watchdog:
            return
        self._next_watchdog = now + 0.5
        if self.opts.parent_pid is not None and os.getppid() != self.opts.parent_pid:
            self.terminate = True

    def summary(self, reason: str) -> dict[str, Any]:
        """The summary of ``ringfence sim`` plus what only a distributed run has."""
        robots = self.referee.final_errors()
        evs = self.ledger.events
        commits = [e for e in evs if e["kind"] == "plan_committed"]
        first = next((e for e in commits if e.get("reason") == "first"), {})
        reached = self.reached_at is not None
        plan = self.ledger.plan
        wall = (time.monotonic() - self._mission_wall0) if self._mission_wall0 else None
        return {
            "scenario": self.scen.name,
            "mode": "run",
            "clock": self.opts.clock,
            "run_id": self.run_id,
            "seed": self.seed,
            "reached_goal": reached,
            "end_reason": reason,
            "mission_time": self.reached_at if self.reached_at is not None else self.t,
            "min_clearance": _finite(self.referee.min_clearance),
            "collisions": int(self.referee.collisions),
            "collision_ticks": int(self.referee.collision_ticks),
            "winding": self.referee.last.winding if self.referee.last else None,
            "winding_ticks": int(self.referee.winding_ticks),
            "plan_cost": None if plan is None else plan.cost(),
            "first_plan_wall": first.get("wall"),
            "first_plan_iterations": first.get("iterations"),
            "improvements": sum(1 for e in commits if e.get("reason") == "improve"),
            "estops": sum(1 for e in commits if e.get("reason") == "estop"),
            "plan_authors": sorted({e["robot_from"] for e in commits
                                    if e.get("reason") == "improve" and "robot_from" in e}),
            "rounds": sum(1 for e in evs if e["kind"] == "round"),
            "token": token_summary(evs, self.holder),
            "divergence": {"time_s": self.divergence["ticks"] * self.scen.world.dt,
                           "effective_s": self.divergence["effective_ticks"] * self.scen.world.dt,
                           "longest_s": self.divergence["longest_ticks"] * self.scen.world.dt},
            "robots_alive": len(self.ring()),
            "robots": robots,
            "token_holder": self.holder,
            "ticks": self.k,
            "mission_wall": wall,
            "realtime_factor": (self.t / wall) if wall else None,
            "world_overruns": self.overruns,
            "world_cpu_s": time.process_time(),
            "world_mission_cpu_s": (time.process_time() - self._mission_cpu0
                                    if self._mission_cpu0 is not None else None),
            "late_ticks": {str(r): v.late for r, v in self.robots.items()},
            "late_by_tick": [list(x) for x in self.late_by_tick],
            "failures": [f.summary() for f in self.ledger.failures.values()],
            "plans": self.ledger.plans_summary(),
            "plan_conflicts": self.ledger.conflicts,
            "world_drops": self.drops.as_dict(),
            "world_drops_by_robot": {str(r): dict(c) for r, c in self.robot_drops.items() if c},
            "events": evs + self.referee.events,
        }


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None
