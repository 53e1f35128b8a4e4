"""A hostile peer against a real run: start ``ringfence run``, attack it while it runs, return
what it did and what the attackers saw.

Shared by the transport tests (``tests/system/test_tls.py``: forgeries without credentials
and on another robot's keys) and the hostile-peer tests (``tests/system/test_hostile.py``: a
list of attacks, each declared once as data, mostly from a session holding robot 1's
credentials, which may put robot 1's keys only: its own bad plans, bids and claims, relays it
says it forwards for robot 2, the world's messages on its own keys).

The attacker watches the run as robot 1 may (every robot's states and relays): the tick the
team is at, the plan it follows (with its trajectory), the token holder and epoch, robot 1's and
robot 2's incarnations; an attack is sent once the team reached its tick.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgpack
import zenoh

from core.model.config import load
from core.model.trajectory import Plan
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire import relay as ring
from core.wire.codec import WireError
from core.wire.fields import PlanId
from core.wire.keys import RunKeys
from core.wire.relay import RELAY_KIND, STATE_KIND
from runtime.credentials import Identity
from runtime.session import zenoh_config
from tests.helpers.runs import CONFIG, ROOT, Run, Runner

GARBAGE = b"\xc1"  # never a MessagePack value: a receiver counts it as malformed
INSIDER = 1  # the robot whose credentials the insider holds
FORGED_INC = "forged"  # the incarnation under which the insider sends what it makes up
BLOCK = zenoh.CongestionControl.BLOCK


def wait_for(path: Path, proc: subprocess.Popen[str], timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, "the run ended before it wrote its manifest"
        assert time.monotonic() < deadline, f"no {path}"
        time.sleep(0.05)


def session(endpoint: str, identity: Identity | None) -> zenoh.Session:
    return zenoh.open(zenoh_config(listen=[], connect=[endpoint], identity=identity))


def robot_identity(run_dir: Path, rid: int) -> Identity:
    """Robot ``rid``'s credentials, as the launcher made them for the run."""
    cred = run_dir / "credentials"
    return Identity(ca=str(cred / "ca.pem"), cert=str(cred / f"robot{rid}.pem"),
                    key=str(cred / f"robot{rid}.key"))


def endpoint_of(run_dir: Path) -> str:
    return json.loads((run_dir / "manifest.json").read_text())["world"]["listen"][0]


@dataclasses.dataclass(frozen=True)
class Script:
    """What the honest team decides, known ahead: a lockstep run decides as the in-process sim
    (``tests/system/test_run.py``), so the sim's commits and token passes say which plan the team
    follows, and who holds the token, at each time."""

    plans: list[tuple[float, PlanId, Plan]]  # (commit time, id, plan), oldest first
    winners: list[tuple[float, msg.Winner]]  # (time, the round's winner), oldest first


def stop(proc: subprocess.Popen[str]) -> None:
    """Kill the launcher if it is still running (a failed test must not leave it behind)."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def finished(proc: subprocess.Popen[str], run_dir: Path, stderr: str) -> Run:
    summary = json.loads((run_dir / "summary.json").read_text())
    return Run(proc.returncode, summary, run_dir, run_dir / "out.csv", stderr)


class Watch:
    """What robot 1's credentials let one hear of the run: the world's ticks to robot 1 and the
    robots' liveliness tokens (their incarnations); the rest the script says."""

    def __init__(self, z: zenoh.Session, keys: RunKeys, script: Script, dt: float) -> None:
        self.keys, self.script, self.dt = keys, script, dt
        self.lock = threading.Lock()
        self.k = -1  # the newest tick the world sent robot 1
        self.inc: dict[int, str] = {}  # real incarnation per robot
        self.heard = 0
        self.subs = [z.declare_subscriber(keys.world_to(INSIDER), self._on_world),
                     z.liveliness().declare_subscriber(keys.alive_all(), self._on_token,
                                                       history=True)]

    def _on_world(self, s: zenoh.Sample) -> None:
        try:
            m = wire.decode(s.payload.to_bytes())
        except WireError:
            return
        with self.lock:
            self.heard += 1
            k = m.body.get("k")
            if m.kind == msg.TICK and m.sender == msg.WORLD and wire.is_int(k) and k < 10**6:
                self.k = max(self.k, k)

    def _on_token(self, s: zenoh.Sample) -> None:
        parsed = self.keys.parse_alive(str(s.key_expr))
        if parsed is not None and s.kind == zenoh.SampleKind.PUT:
            with self.lock:
                self.inc[parsed[0]] = parsed[1]

    def tick(self) -> int:
        """The tick the team is at."""
        with self.lock:
            return self.k

    def _at(self, items: list[tuple[float, Any]]) -> Any:
        t = self.tick() * self.dt
        return [x for tc, *x in items if tc <= t + 1e-9][-1]

    @property
    def plan_id(self) -> PlanId:
        """The id of the plan the team follows now."""
        return self._at(self.script.plans)[0]

    @property
    def plan(self) -> Plan:
        return self._at(self.script.plans)[1]

    @property
    def holder(self) -> msg.Winner:
        """The newest winner (the token holder)."""
        return self._at([(0.0, msg.Winner(0, 0, self.script.plans[0][1].author)),
                         *self.script.winners])[0]


@dataclasses.dataclass
class Insider:
    """Robot 1's credentials, speaking on robot 1's keys (relays, states, reports to the world),
    and the foreign sessions of an outsider."""

    z: zenoh.Session
    keys: RunKeys
    watch: Watch
    endpoint: str
    run_dir: Path
    seq: int = 10**6
    attack: str = ""  # the attack being sent
    notes: dict[str, Any] = dataclasses.field(default_factory=dict)  # what attacks noted
    _seal: Any = None  # robot 1's relay seal, loaded once (False: an unsigned run)

    def put(self, key: str, payload: bytes) -> None:
        self.z.put(key, payload, congestion_control=BLOCK)

    def envelope(self, kind: str, body: dict[str, Any], *, sender: int = INSIDER,
                 seq: int | None = None) -> bytes:
        self.seq += 1
        return wire.encode(kind, body, sender=sender, seq=self.seq if seq is None else seq)

    def relay(self, kind: str, body: dict[str, Any], *, origin: int = INSIDER,
              inc: str = FORGED_INC, target: int | None = None) -> None:
        """A relay on robot 1's key: its own (``origin`` 1), or one it says it forwards; signed
        with robot 1's relay key where relays are signed (the insider holds that key too)."""
        self.put(self.keys.relay(INSIDER), self.relay_payload(kind, body, origin=origin,
                                                              inc=inc, target=target))

    def relay_payload(self, kind: str, body: dict[str, Any], *, origin: int = INSIDER,
                      inc: str = FORGED_INC, target: int | None = None) -> bytes:
        """The bytes of :meth:`relay` (built ahead, a flood goes out as one burst)."""
        self.seq += 1
        signed = ring.signed_part(origin, inc, self.seq, kind, body, target)
        head = ring.relay_body(origin, 0, signed, self._signature(signed))
        return self.envelope(RELAY_KIND, head)

    def _signature(self, signed: bytes) -> bytes | None:
        if self._seal is None:
            key = self.run_dir / "credentials" / f"robot{INSIDER}.sign.key"
            from runtime.signing import RelaySeal, load_signing_key

            self._seal = (RelaySeal(self.keys.run_id, {}, load_signing_key(key))
                          if key.exists() else False)
        return self._seal.sign(signed) if self._seal else None

    def state(self, body: dict[str, Any], *, inc: str, seq: int) -> None:
        """A state on robot 1's key, its envelope packed by hand (``seq`` may be one the
        codec would refuse to encode)."""
        env = {"v": wire.WIRE_VERSION, "k": STATE_KIND, "s": INSIDER, "n": seq,
               "b": {"nb": [], "i": inc, "b": body}}
        self.put(self.keys.state(INSIDER), msgpack.packb(env, use_bin_type=True))

    def to_world(self, body: msg.Body) -> None:
        self.put(self.keys.world_from(INSIDER), self.envelope(body.KIND, body.to_body()))


@dataclasses.dataclass(frozen=True)
class Attack:
    """One hostile case, declared once: who sends it, what, when, and what it must leave.

    ``counted``: the drops (by reason) each of robot 1's two ring neighbours must count for what
    robot 1's keys carried (nobody else: a bad relay is not forwarded); ``world``: the drops the
    world counts of robot 1's; ``None`` as a reason: any reason (the defence's reason is not on
    main yet). ``defence``: the branch whose defence has not landed (its test is a strict
    xfail)."""

    name: str
    side: str  # "outsider" | "insider" (robot 1, its own keys) | "as robot 2" | "as the world"
    at: int  # the team's tick when it is sent
    send: Callable[[Insider], None]  # what it sends
    counted: dict[str | None, int]
    world: dict[str | None, int] = dataclasses.field(default_factory=dict)
    defence: str | None = None


def attacked_run(runner: Runner, attacks: list[Attack], script: Script, *args: str,
                 config: Path = CONFIG, timeout: float = 150) -> tuple[Run, dict[str, Any]]:
    """A run attacked by ``attacks`` (each once the team reached its tick); what the attackers
    saw: ``sent`` (attack name -> the team's tick when it went out), ``heard`` (messages robot
    1's credentials heard)."""
    run_id = runner.new_id()
    cmd, d = runner.command(run_id, *args, config=config)
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    keys = RunKeys(run_id)
    seen: dict[str, Any] = {"sent": {}}
    try:
        wait_for(d / "manifest.json", proc)
        endpoint = endpoint_of(d)
        ident = robot_identity(d, INSIDER)
        with session(endpoint, ident) as zl, session(endpoint, ident) as zs:
            watch = Watch(zl, keys, script, load(config).world.dt)
            insider = Insider(zs, keys, watch, endpoint, d)
            for a in sorted(attacks, key=lambda a: a.at):
                deadline = time.monotonic() + 120
                while watch.tick() < a.at or not {INSIDER, 2} <= watch.inc.keys():
                    assert proc.poll() is None, f"the run ended before {a.name}"
                    assert time.monotonic() < deadline, f"the team never reached tick {a.at}"
                    time.sleep(0.005)
                seen["sent"][a.name] = watch.tick()
                insider.attack = a.name
                a.send(insider)
            time.sleep(0.2)
            seen["heard"], seen["notes"] = watch.heard, insider.notes
        _, err = proc.communicate(timeout=timeout)
    finally:
        stop(proc)
    return finished(proc, d, err), seen
