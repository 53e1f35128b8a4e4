"""The world process of a distributed run: simulator and referee (``python -m world``).

A shell over pure parts: the tick pipeline it shares with ``ringfence sim``
(:class:`~world.tick.WorldTick`: the truth, the referee, the verdict), :mod:`world.gate` (how a
tick's answers are gathered) and :class:`~world.intake.Intake` (what the robots tell). This shell
is the pipeline's :class:`~world.tick.TickPort` over Zenoh: it holds the session, sends the
ticks, gathers their answers on the wall clock, signals the faults, and writes the outputs. It
never imports robot code. The protocol is told in docs/protocol.md.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import zenoh

from core.model.config import Scenario
from core.model.geometry import Obstacle
from core.model.mission import token_holder
from core.ports import WorldViz
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.codec import WireError
from core.wire.events import EventKind
from core.wire.keys import RunKeys
from runtime.faults import SIGNALS, FaultSpec
from world.answers import Divergence
from world.gate import gate_of
from world.inbox import WorldInbox
from world.intake import Intake, Note
from world.journal import Journal
from world.output import write_metrics, write_summary
from world.runfiles import plans_of, write_plans
from world.summary import RunFacts, progress, world_summary
from world.tick import IntakeView, WorldTick
from world.truth import WorldSim

if TYPE_CHECKING:
    from runtime.attestation import Attestations

log = logging.getLogger(__name__)

_BLOCK = {"congestion_control": zenoh.CongestionControl.BLOCK, "express": True}


@dataclass
class ServerOptions:
    """Run-time knobs of the world (the scenario holds the rest)."""

    clock: str = "lockstep"
    settle: float = 0.0  # keep running this long after the goal (s of mission time)
    time_limit: float | None = None  # mission time limit (default: the scenario's)
    tick_deadline: float = 10.0  # lockstep failsafe: longest wait (wall s) for a tick (counted)
    startup_timeout: float = 60.0  # wall s to wait for every robot's hello
    plan_timeout: float = 600.0  # wall s to wait for the first plan, from the last progress
    pids_file: Path | None = None  # {"robots": {"<id>": pid}} written by the launcher
    progress_period: float = 0.1  # wall s between progress lines
    parent_pid: int | None = None


class World(IntakeView):
    """One run's world over a Zenoh session; :meth:`run` plays the mission, returns the summary.
    It is the tick pipeline's port (:class:`~world.tick.TickPort`): what the robots answered is
    read from its intake (:class:`~world.tick.IntakeView`)."""

    def __init__(self, scen: Scenario, session: zenoh.Session, *, run_id: str, seed: int,
                 faults: list[FaultSpec], opts: ServerOptions, out: Path,
                 emit: Callable[[dict[str, Any]], None] = lambda _m: None,
                 viz: WorldViz | None = None, attest: Attestations | None = None) -> None:
        self.viz = viz or WorldViz()  # Rerun logging of the truth (a no-op when off)
        self.attest = attest  # signs what a tick shows (runtime.attestation; None: unsigned)
        self.scen = scen
        self.keys = RunKeys(run_id)
        self.run_id = run_id
        self.seed = seed
        self.opts = opts
        self.out = out
        self.journal = Journal(out)  # what the world records, appended as it happens
        self.emit = emit
        self.roster = list(range(scen.team.robots))
        self.holder = token_holder(seed, self.roster)
        self.truth = WorldSim.of(scen, seed, faults)
        self.intake = Intake(scen, self.roster, self.holder)  # its ledger: the run's record
        self.gate = gate_of(opts.clock, self.roster, scen.world.dt, opts.tick_deadline)
        self.divergence = Divergence()
        self.world_tick = WorldTick(scen, self.truth, self, self._own, viz=self.viz)
        self.terminate = False
        self._pids: dict[int, int] | None = None
        self._q = WorldInbox()  # (bounded per robot: one robot's flood is dropped, counted)
        self._wall0 = time.monotonic()
        self._mission_wall0: float | None = None
        self._mission_cpu0: float | None = None  # process CPU time when the mission started
        self._next_progress = 0.0
        self._next_watchdog = 0.0
        k, q = self.keys, self._q
        self._sub = session.declare_subscriber(
            k.world_from_all(),
            lambda s: q.put(("data", str(s.key_expr), s.payload.to_bytes())))
        self._alive_sub = session.liveliness().declare_subscriber(
            k.alive_all(),
            lambda s: q.put(("alive", str(s.key_expr), s.kind == zenoh.SampleKind.DELETE)),
            history=True)
        self._pubs = {r: session.declare_publisher(k.world_to(r), **_BLOCK)
                      for r in self.roster}

    @property
    def t(self) -> float:
        return self.truth.t

    @property
    def k(self) -> int:
        return self.truth.k

    # ------------------------------------------------------------------------------- phases

    def run(self) -> dict[str, Any]:
        """Start-up, first plan, then tick to the goal (+ settle) or the time limit."""
        reason = self._startup()
        if reason is None:
            reason = self._mission()
        return self._finish(reason)

    def _startup(self) -> str | None:
        """Wait for hellos, send start, wait for the first plan; None when motion can start."""
        opts, roll = self.opts, self.intake.roll
        deadline = time.monotonic() + opts.startup_timeout
        while not roll.ready():
            if self.terminate or time.monotonic() > deadline:
                break
            self._pump(0.05)
        if self.terminate:
            return "terminated"
        for r in roll.silent():
            self._fail(r, "missing", None)
        if not self.ring():
            return "no_robots"
        self._event(EventKind.TEAM_READY, robots=self.ring())
        deadline = time.monotonic() + opts.plan_timeout
        next_start, searched = 0.0, 0
        while True:
            live = self.ring()
            if self.intake.committed() is not None:  # every live robot holds a plan
                break
            if self.terminate:
                return "terminated"
            if not live:
                return "no_robots"
            progress = sum(e["kind"] == EventKind.PLANNING for e in self.ledger.events)
            if progress > searched:  # the holder is still searching: not a silent team
                searched, deadline = progress, time.monotonic() + opts.plan_timeout
            if time.monotonic() > deadline:
                return "no_first_plan"
            if time.monotonic() >= next_start:
                next_start = time.monotonic() + 0.3
                for r in roll.unstarted():
                    self._send(r, msg.START, msg.Start(self.holder, tuple(self.roster)).to_body())
            self._pump(0.02)
            self._progress(phase="planning")
        self._settle()
        first = self.intake.committed()
        self._event(EventKind.MISSION_STARTED, plan=first.id.to_wire() if first else None)
        return None

    def _settle(self) -> None:
        """Wait as the tick gate asks before tick 0 (realtime: while the first plan's copies are
        still going round the ring)."""
        until = time.monotonic() + self.gate.settle(self.ledger.newest_record,
                                                     self.scen.planner.round)
        while time.monotonic() < until and not self.terminate:
            self._pump(max(0.0, min(0.02, until - time.monotonic())))

    def _mission(self) -> str:
        """Tick (:class:`~world.tick.WorldTick`) to the goal (+ settle) or the time limit."""
        self._mission_wall0 = time.monotonic()
        self._mission_cpu0 = time.process_time()
        self.gate.start(self._mission_wall0)
        reason = self.world_tick.play(self.opts.time_limit or self.scen.time_limit,
                                      self.opts.settle, lambda: self._progress(phase="mission"))
        if reason == "time_limit":
            self._event(EventKind.TIME_LIMIT)
        return reason

    def _finish(self, reason: str) -> dict[str, Any]:
        """Tell every robot to stop, wait briefly for their byes, write the outputs."""
        self._event(EventKind.MISSION_END, reason=reason)
        self.intake.ending = True
        for r in self.roster:
            self._send(r, msg.STOP, {"reason": reason})
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            if self.intake.roll.all_left():
                break
            self._pump(0.05)
        for r in self.roster:  # nobody leaves before everyone took its final report
            self._send(r, msg.EXIT, {})
        self.journal.flush(self.world_tick.rows, self.ledger)
        self.journal.close()
        summary = self.summary(reason)
        write_summary(self.out / "world-summary.json", summary)
        write_metrics(self.out / "metrics.csv", self.world_tick.rows)
        write_plans(self.out / "plans.json", self.scen, plans_of(self.ledger))
        return summary

    # ------------------------------------------------------------ the tick port, over Zenoh

    def send(self, k: int, t: float, ring: list[int], est: np.ndarray,
             obs: list[list[Obstacle] | None]) -> None:
        """Tick ``k`` to each live robot, what it shows signed (``attest``)."""
        for i, r in enumerate(ring):
            if obs[i] is not None:
                self.intake.sightings.shown(r, (o.id for o in obs[i]))
            att = () if obs[i] is None or self.attest is None else self.attest.sign(obs[i])
            self._send(r, msg.TICK, msg.Tick(k, t, est[i], obs[i], self.gate.late_prev,
                                             att).to_body())

    def collect(self, k: int, t: float, ring: list[int]) -> None:
        """Gather the answers of tick k, waiting as the tick gate says (:mod:`world.gate`); then
        whether the robots that answered followed one plan (:class:`Divergence`)."""
        gate, answers = self.gate, self.intake.answers
        gate.begin(k, t, time.monotonic())
        while (w := gate.next(self.ring(), answers, self.ledger, time.monotonic(),
                              self.terminate, self.intake.sightings)) is not None:
            self._gate_events()
            if w.listen:
                self._pump(w.seconds)
            else:
                time.sleep(w.seconds)  # (the answers wait in the queue)
        self._gate_events()
        self.divergence.tick(t, answers.followed(ring, k), self.ledger.plans)

    def stopped(self) -> bool:
        return self.terminate

    def fault(self, f: FaultSpec) -> None:
        """The fault's signal to the robot's pid (SIGKILL, SIGSTOP); it leaves the ring now."""
        pid = self._pid_of(f.robot)
        if pid is None:
            self.fault_skipped(f, "pid unknown")
            return
        at = time.monotonic()
        try:
            os.kill(pid, SIGNALS[f.kind])
        except ProcessLookupError:
            pass
        self._fail(f.robot, f.kind, at)

    def fault_skipped(self, f: FaultSpec, why: str) -> None:
        self._event(EventKind.FAULT_SKIPPED, robot=f.robot, fault=f.kind, why=why)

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
        for key, n in self._q.take_dropped().items():
            self.intake.dropped(self.keys.parse_world_from(key), "queue_full", n)
        self._watchdog()

    def _on_alive(self, key: str, gone: bool) -> None:
        parsed = self.keys.parse_alive(key)
        if parsed is None or parsed[0] not in self.intake.roll:
            return
        self._notes(self.intake.alive(parsed[0], parsed[1], gone, self.t))

    def _on_data(self, key: str, payload: bytes) -> None:
        rid = self.keys.parse_world_from(key)
        try:
            self._notes(self.intake.receive(rid, payload, k=self.k, t=self.t,
                                            now=time.monotonic()))
        except WireError as err:
            self.intake.dropped(rid, err.reason.value)
        except Exception:  # a bug must not take the referee down: count it and say where
            self.intake.dropped(rid, "handler_error")
            log.exception("a message of robot %s", rid)

    # ------------------------------------------------------------------------------- faults

    def _pid_of(self, rid: int) -> int | None:
        """The launcher's pid for ``rid`` if the robot reported the same pid in its hello."""
        if self._pids is None and self.opts.pids_file is not None:
            try:
                raw = json.loads(Path(self.opts.pids_file).read_text())
                self._pids = {int(k): int(p) for k, p in raw["robots"].items()}
            except (OSError, ValueError, KeyError, TypeError):
                self._pids = None
        pid = (self._pids or {}).get(rid)
        return pid if pid is not None and pid == self.intake.roll[rid].pid else None

    def _fail(self, rid: int, kind: str, at: float | None) -> None:
        self._notes(self.intake.fail(rid, kind, self.t, at))

    # ------------------------------------------------------------------------------- outputs

    def _send(self, rid: int, kind: str, body: dict[str, Any]) -> None:
        self._pubs[rid].put(wire.encode(kind, body, sender=msg.WORLD, seq=self.k))

    def _event(self, kind: str, **fields: Any) -> None:
        self._own({"t": self.t, "kind": kind, **fields})

    def _own(self, ev: dict[str, Any]) -> None:
        """One of the world's own events."""
        self._notes([Note(ev)])

    def _gate_events(self) -> None:
        for kind, fields in self.gate.take_events():
            self._event(kind, **fields)

    def _notes(self, notes: list[Note]) -> None:
        """Record events: the world's own are shown with the truth too."""
        for n in notes:
            if n.own:
                self.viz.event(n.ev)
            self.ledger.events.append(n.ev)
            self.journal.event(n.ev)
            self.emit({"event": n.ev})

    def _progress(self, phase: str) -> None:
        now = time.monotonic()
        if now < self._next_progress:
            return
        self._next_progress = now + self.opts.progress_period
        self.journal.flush(self.world_tick.rows, self.ledger)
        rec = self.intake.committed()
        self.emit({"progress": progress(phase, self.scen, rec and rec.plan, self.t,
                                        self.truth.referee, alive=len(self.ring()),
                                        wall=now - self._wall0)})

    def _watchdog(self) -> None:
        now = time.monotonic()
        if now < self._next_watchdog:
            return
        self._next_watchdog = now + 0.5
        if self.opts.parent_pid is not None and os.getppid() != self.opts.parent_pid:
            self.terminate = True

    def summary(self, reason: str) -> dict[str, Any]:
        """The summary of ``ringfence sim`` plus what only a distributed run has."""
        wall = (time.monotonic() - self._mission_wall0) if self._mission_wall0 else None
        verdict = self.world_tick.verdict
        facts = RunFacts(
            run_id=self.run_id, seed=self.seed, clock=self.opts.clock, holder=self.holder,
            t=self.t, ticks=self.k, reached_at=verdict.reached_at, mission_wall=wall,
            cpu_s=time.process_time(),
            mission_cpu_s=(time.process_time() - self._mission_cpu0
                           if self._mission_cpu0 is not None else None))
        return world_summary(self.scen, reason, facts, self.truth.referee, self.intake,
                             self.gate, self.divergence, verdict)
