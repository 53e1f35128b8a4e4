"""Identity end to end (issue 18 item 2) and the flood (item 3), against one real run of
``configs/small.toml`` (lockstep, ring topology, mutual TLS and signed relays).

A session holding robot 1's credentials hears the robots' relays (its identity may), takes a
real plan relay, gives the plan a newer id and robot 2 as its author, signs it with robot 1's
key and publishes it on robot 1's own relay key as a relay whose origin is robot 2: robot 1
forging robot 2's plan through the ring. Everything about it is valid but the signature. Then it
floods robot 1's relay key with a few thousand junk relays (that forgery again, unsigned ones,
garbage). Nothing is adopted, every copy is dropped by robot 1's two neighbours (counted by
reason: the signature, or over robot 1's rate before it is even read), none goes further round
the ring, and the outcome is the in-process sim's, every robot every tick.
"""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from core.model.config import load
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.keys import RunKeys
from core.wire.relay import RELAY_KIND, parse_relay, relay_body, signed_part
from runtime.credentials import Identity
from runtime.signing import load_signing_key
from tests.helpers.compare import ROSTER, assert_same_as_sim, sim_of
from tests.helpers.hostile import endpoint_of, robot_identity
from tests.helpers.hostile import session as _session
from tests.helpers.hostile import wait_for as _wait_for
from tests.helpers.runs import CONFIG, ROOT, Run, Runner

FLOOD = 2000  # junk relays on robot 1's key
SETTLE = 0.0  # (the attack takes a second or two, from the first plan on, of a 30 s mission)
FORGED_EPOCH = 2**40  # the forged plan's id: newer than any real one
CTX = msg.Ctx(ROSTER, msg.PlanLimits.of(load(CONFIG).shape))  # (how a robot reads a relay)


def _linked(endpoint: str, identity: Identity, proc: subprocess.Popen[str]) -> zenoh.Session:
    """A session linked to the run (the world may not listen yet: open again until it is)."""
    deadline = time.monotonic() + 60
    while True:
        z = _session(endpoint, identity)
        if list(z.info.routers_zid()) or list(z.info.peers_zid()):
            return z
        z.close()
        assert time.monotonic() < deadline and proc.poll() is None, "never linked to the run"
        time.sleep(0.2)


def _forged_plan(captured: tuple[int, bytes], key_path: str, run_id: str, seq: int) -> bytes:
    """A real plan relay (``(its sender, its payload)``) made robot 2's, with a newer id,
    signed with robot 1's key."""
    from runtime.signing import RelaySeal

    r = parse_relay(*captured, CTX, max_bytes=msg.PLAN_MAX_BYTES)
    body = {**r.msg.to_body(), "id": [FORGED_EPOCH, seq, 2]}
    signed = signed_part(2, "forged", seq, msg.PLAN, body)
    sig = RelaySeal(run_id, {}, load_signing_key(key_path)).sign(signed)
    return wire.encode(RELAY_KIND, relay_body(2, 0, signed, sig), sender=1, seq=10**6 + seq)


def _junk(i: int, forged: bytes) -> bytes:
    if i % 3 == 0:
        return forged
    if i % 3 == 1:  # robot 1's own, unsigned
        return wire.encode(RELAY_KIND, relay_body(1, 0, signed_part(
            1, "junk", i, msg.WINNER, {"epoch": 2**40, "round": 0, "winner": 1})),
            sender=1, seq=2 * 10**6 + i)
    return b"\xc1"


@pytest.fixture(scope="module")
def attacked(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Run, dict[str, Any]]]:
    tmp = tmp_path_factory.mktemp("signed")
    runner = Runner(tmp)
    run_id = runner.new_id()
    cmd, d = runner.command(run_id, "--topology", "ring")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    keys = RunKeys(run_id)
    seen: dict[str, Any] = {}
    try:
        _wait_for(d / "manifest.json", proc)
        endpoint = endpoint_of(d)
        robot1 = robot_identity(d, 1)
        plans: list[tuple[int, bytes]] = []

        def on_relay(rid: int, s: zenoh.Sample) -> None:
            payload = s.payload.to_bytes()
            if plans:
                return
            try:
                r = parse_relay(rid, payload, CTX, max_bytes=msg.PLAN_MAX_BYTES)
            except wire.WireError:
                return
            if r.kind == msg.PLAN and r.target is None:
                plans.append((rid, payload))

        with _linked(endpoint, robot1, proc) as listen, _linked(endpoint, robot1, proc) as z:
            for r in (0, 2):  # (one key each: the ring's routers pass on no wildcard)
                listen.declare_subscriber(keys.relay(r), lambda s, r=r: on_relay(r, s))
            deadline = time.monotonic() + 90
            while not plans:
                assert time.monotonic() < deadline, "no plan relay heard"
                assert proc.poll() is None, "the run ended before a plan was heard"
                time.sleep(0.05)
            key = str(d / "credentials" / "robot1.sign.key")
            forged = [_forged_plan(plans[0], key, run_id, s) for s in range(2)]
            pub = z.declare_publisher(keys.relay(1),
                                      congestion_control=zenoh.CongestionControl.BLOCK)
            pub.put(forged[0])  # the forgery, once
            time.sleep(0.5)
            for i in range(FLOOD):  # then the flood
                pub.put(_junk(i, forged[1]))
            seen["sent"] = 1 + FLOOD
            seen["alive after"] = proc.poll() is None
            time.sleep(0.5)
        _, err = proc.communicate(timeout=150)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    summary = json.loads((d / "summary.json").read_text())
    yield Run(proc.returncode, summary, d, d / "out.csv", err), seen
    assert not runner.leftovers()


@pytest.mark.slow
def test_robot1_cannot_forge_robot2s_plan_through_the_ring(
        attacked: tuple[Run, dict[str, Any]], tmp_path: Path) -> None:
    run, seen = attacked
    s = run.summary
    run.ok()
    assert seen["alive after"]  # (the attack met a live run)
    assert all(p["id"][0] < FORGED_EPOCH for p in s["plans"])  # 0 adopted
    for r in ROSTER:
        rep = s["agents"][str(r)]
        assert rep["plan"] == s["plans"][-1]["id"]
        assert rep["stats"]["rejected"] == {}  # nothing forged reached a robot's core
    for r in (0, 2):  # robot 1's neighbours counted it
        assert s["drops"][str(r)]["bad_signature"] >= 1, s["drops"]
    for r in (1, 3, 4):  # ... and it went no further
        assert s["drops"][str(r)] == {}, s["drops"]
    assert_same_as_sim(run, *sim_of(tmp_path, settle=SETTLE))
    assert not list((run.run_dir / "credentials").glob("*.key"))  # signing keys gone too


@pytest.mark.slow
def test_a_flood_of_junk_relays_is_dropped_and_counted_and_changes_nothing(
        attacked: tuple[Run, dict[str, Any]]) -> None:
    run, seen = attacked
    s = run.summary
    for r in (0, 2):
        drops = s["drops"][str(r)]
        # every copy heard, and dropped: over robot 1's rate, or read and refused
        assert sum(drops.values()) == seen["sent"], drops
        assert drops.get("rate_limited", 0) > 0, drops
        cls = s["agents"][str(r)]["class_drops"]
        assert set(cls) <= {"relay rate_limited"}, cls  # no tick, state or token lost
    assert not [e for e in s["events"] if e["kind"] in ("tick_deadline", "nb_timeout")]
