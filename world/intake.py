"""What the world learns from the robots: their messages and liveliness, applied to the
roll (:mod:`world.roll`), the answers and the ledger.

Pure: the world process hands each sample here with the current tick; it is decoded, its
sender checked and applied, and what comes back are the events to record (the world's own, and
the robots' events as received). What does not pass is counted by reason and by robot. A
robot's death arrives as the fault the world applied, or as its last liveliness token
vanishing.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

from core.model.config import Scenario
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.codec import DropCounter, DropReason, WireError
from core.wire.events import EventKind
from core.wire.messages import PlanLimits
from world.answers import Answers
from world.ledger import Ledger, PlanRecord
from world.roll import Roll
from world.sightings import Sightings

MAX_EVENTS_PER_ROBOT = 5000
MAX_EVENT_BYTES = 4096  # an event's envelope (an honest one is well under 1 KB)
FAILED = {"kill": EventKind.ROBOT_KILLED, "freeze": EventKind.ROBOT_FROZEN,
          "lost": EventKind.ROBOT_LOST, "missing": EventKind.ROBOT_MISSING}


@dataclass(frozen=True)
class Note:
    """An event to record; ``own``: the world's (shown with the truth), else a robot's."""

    ev: dict[str, Any]
    own: bool = True


class Intake:
    """The team as the robots' messages tell it (plans from reports only, never guessed)."""

    def __init__(self, scen: Scenario, roster: list[int], holder: int) -> None:
        self.roster = list(roster)
        self.limits = PlanLimits.of_scenario(scen)
        self.roll = Roll(roster)  # who is in the team, as the world sees it
        self.ledger = Ledger()
        self.answers = Answers(roster, self.ledger.doubted)
        self.sightings = Sightings(o.id for o in scen.world.obstacles if not o.known)
        self.token = (0, holder)  # (epoch, robot) the robots' events say holds the token
        self.events_of = {r: 0 for r in roster}
        self.ending = False  # robots leaving from now on are not failures
        self.drops = DropCounter()
        self.robot_drops: dict[int, Counter[str]] = {r: Counter() for r in roster}

    def ring(self) -> list[int]:
        return self.roll.ring()

    def committed(self) -> PlanRecord | None:
        """The committed plan τ as the live robots show it: the newest plan, not doubted,
        that every live robot holds, or a newer one the commands of most live robots follow
        (a plan spreading in realtime). A plan one robot reports, or one robot's commands
        name, is never it (unless it is most of the ring)."""
        ring, ledger, answers = self.ring(), self.ledger, self.answers
        named = Counter(a.followed for r in ring if (a := answers.of[r]).followed in ledger.plans
                        and a.followed not in ledger.doubted)
        best = max((p for p, n in named.items() if 2 * n > len(ring)), default=None)
        for pid in sorted(ledger.plans, reverse=True):
            if best is not None and pid <= best:
                break
            if pid not in ledger.doubted and not answers.behind(ring, pid):
                best = pid
                break
        return None if best is None else ledger.plans[best]

    def receive(self, rid: int | None, payload: bytes, *, k: int, t: float,
                now: float) -> list[Note]:
        """A sample on robot ``rid``'s key (None: a key of no robot), decoded and applied as
        :meth:`handle` does. Raises :class:`WireError` as it does (count it with
        :meth:`dropped`)."""
        if rid is None or rid not in self.roll:
            self.drops.add("unknown_robot")
            return []
        # (the body stays raw: its kind's struct reads it once, straight from the bytes)
        kind, sender, seq, raw = wire.open_envelope(payload, max_bytes=msg.PLAN_MAX_BYTES)
        if kind == msg.EVENT and len(payload) > MAX_EVENT_BYTES:
            raise WireError(DropReason.TOO_LARGE, f"an event of {len(payload)} bytes")
        if sender != rid:
            raise WireError(DropReason.WRONG_SENDER, f"{sender} on robot {rid}'s key")
        return self.handle(rid, wire.Message(kind, sender, seq, raw), k=k, t=t, now=now)

    def dropped(self, rid: int | None, reason: str, n: int = 1) -> None:
        """``n`` samples of robot ``rid`` (None: a key of no robot) were dropped for
        ``reason``."""
        self.drops.add(reason, n)
        if rid in self.robot_drops:
            self.robot_drops[rid][reason] += n

    def handle(self, rid: int, m: wire.Message, *, k: int, t: float, now: float) -> list[Note]:
        """Apply robot ``rid``'s message at tick ``k`` (mission time ``t``, wall ``now``).
        Raises :class:`WireError` for a body that does not parse or a robot that talks too
        much."""
        if m.kind == msg.CMD:
            cmd = msg.read(msg.Cmd, m.body, msg.Ctx(self.roster))
            if self.roll[rid].live:
                self.answers.command(rid, cmd, k)
        elif m.kind == msg.PLAN_REPORT:
            return self._report(rid, m.body, t, now)
        elif m.kind == msg.EVENT:
            return self._robot_event(rid, m.body, t)
        elif m.kind == msg.HELLO:
            self.roll.hello(rid, msg.read(msg.Hello, m.body, msg.Ctx(self.roster)))
        elif m.kind == msg.BYE:
            self.roll.bye(rid)
        else:
            raise WireError(DropReason.UNKNOWN_KIND, m.kind)
        return []

    def alive(self, rid: int, token: str, gone: bool, t: float) -> list[Note]:
        """A liveliness token of ``rid`` appeared or vanished."""
        if self.roll.token(rid, token, gone, ending=self.ending):
            return self.fail(rid, "lost", t, None)
        return []

    def fail(self, rid: int, kind: str, t: float, at: float | None) -> list[Note]:
        """Robot ``rid`` leaves the ring (``kind`` as in :data:`FAILED`; ``at``: wall time of
        the world's signal): no more ticks, its true position stays put."""
        if not self.roll.leave(rid):
            return []
        self.answers.stop(rid)
        self.ledger.failure(rid, kind, t, at)
        return [Note({"t": t, "kind": FAILED[kind], "robot": rid})]

    def _report(self, rid: int, body: Any, t: float, now: float) -> list[Note]:
        rep = msg.read(msg.PlanReport, body, msg.Ctx(self.roster, self.limits, self.ledger.known))
        rec = self.ledger.plan_report(rid, rep, quorum=len(self.ring()) // 2 + 1)
        self.answers.holds(rid, rep.id)
        if rec is None or not self.ledger.check_everywhere(rec, self.ring(), now):
            return []
        hops = max(h for _, h in rec.adopted.values())
        return [Note({"t": t, "kind": EventKind.PLAN_EVERYWHERE, "plan": rep.id.to_wire(),
                      "latency": rec.spread(), "hops": hops})]

    def _robot_event(self, rid: int, body: Any, t: float) -> list[Note]:
        ev = msg.read(msg.Event, body, msg.Ctx(self.roster)).flat()
        self.events_of[rid] += 1
        if self.events_of[rid] > MAX_EVENTS_PER_ROBOT:
            raise WireError(DropReason.QUEUE_FULL, "too many events")
        if ev["t"] < 0:
            ev["t"] = t
        ev = {**ev, "robot_from": rid}
        if self.ending:
            ev["after_end"] = True  # e.g. rewires around robots that already left
        if ev["kind"] == EventKind.REWIRE and not self.ending:  # (not robots leaving at the end)
            msg.read(msg.Rewire, ev, msg.Ctx(self.roster))
            self.ledger.rewire(rid, ev)
        self._track_token(ev)
        self.sightings.event(rid, ev)
        return [Note(ev, own=False)]

    def _track_token(self, ev: dict[str, Any]) -> None:
        """Follow the token through the robots' events (for ``--kill holder@T``): a robot is
        believed only about itself (it took, regenerated, or kept the token: passed it to
        itself), never about another, so no robot can name the robot a fault kills."""
        epoch = ev.get("epoch")
        if not isinstance(epoch, int):
            return
        who = ev["robot_from"]
        if ev["kind"] in (EventKind.TOKEN_TAKEN, EventKind.TOKEN_REGENERATED):
            pass
        elif not (ev["kind"] == EventKind.TOKEN_PASSED and ev.get("to") == who):
            return
        if epoch >= self.token[0]:
            self.token = (epoch, who)
