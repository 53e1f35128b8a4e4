"""What identity costs per message.

At the transport: two Zenoh sessions (the world's and robot 1's identities) bounce a small
message back and forth over loopback, plain TCP, mutual TLS, and mutual TLS with the run's
access control in both sessions. End to end (``--only sign``): the Ed25519 signature of a relay
(:mod:`runtime.signing`) of a typical plan (``bench_wire.a_plan``: 40 segments) and of a
winner, made by its origin and checked by every robot, and a robot's whole reading of such a
relay (envelope, signature, body read as its message) signed and unsigned. ``--only attest``:
the world's attestation of a sighting (:mod:`runtime.attestation`), signed once per obstacle,
and a robot's check of an ``O_new``. By hand:

    python bench/bench_tls.py [--only transport|sign|attest] [--n 3000] [--bytes 200] [--rounds 3]

Transport: per mode the median round trip and the CPU of both sessions per message (process
CPU, every Zenoh thread included, over the messages sent and received: each round trip is two).
The modes run alternately, ``--rounds`` times each, the median of the rounds reported: the host
is noisy. Signing: this process's CPU time per call, the best of ``--rounds`` x 7 batches.
``bench/bench_run.py --only tls`` gives the lockstep real-time factor of whole runs: plain,
mTLS and ACL, and signed relays on top.
"""

from __future__ import annotations

import argparse
import socket
import statistics
import tempfile
import threading
import time
import timeit
from pathlib import Path

import zenoh

from core.model.config import load
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.keys import RunKeys
from core.wire.relay import RELAY_KIND, parse_relay, relay_body, signed_part
from runtime.acl import access_control
from runtime.credentials import make_credentials
from runtime.session import zenoh_config
from runtime.signing import RelaySeal, load_signers, load_signing_key

RUN = "benchtls"


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def bounce(mode: str, creds: dict, n: int, size: int) -> tuple[float, float]:
    """``(median round trip s, CPU s per message)`` of ``n`` round trips in ``mode``."""
    keys = RunKeys(RUN)
    port = _port()
    scheme = "tcp" if mode == "plain" else "tls"
    acl = access_control(RUN, 2) if mode == "mtls+acl" else None
    ident = (lambda name: None) if mode == "plain" else creds.get
    world = zenoh.open(zenoh_config(listen=[f"{scheme}/127.0.0.1:{port}"], connect=[],
                                    identity=ident("world"), acl=acl))
    robot = zenoh.open(zenoh_config(listen=[], connect=[f"{scheme}/127.0.0.1:{port}"],
                                    identity=ident("robot1"), acl=acl))
    try:
        got = threading.Event()
        to_robot = world.declare_publisher(keys.world_to(1))
        world.declare_subscriber(keys.world_from(1), lambda s: to_robot.put(s.payload))
        robot.declare_subscriber(keys.world_to(1), lambda s: got.set())
        to_world = robot.declare_publisher(keys.world_from(1))
        deadline = time.monotonic() + 10
        while not to_world.matching_status.matching:
            assert time.monotonic() < deadline, f"{mode}: never linked"
            time.sleep(0.01)
        time.sleep(0.2)
        payload = bytes(size)
        rtts = []
        cpu0 = time.process_time()
        for _ in range(n):
            got.clear()
            t0 = time.perf_counter()
            to_world.put(payload)
            if not got.wait(2.0):
                raise RuntimeError(f"{mode}: a message was lost")
            rtts.append(time.perf_counter() - t0)
        cpu = time.process_time() - cpu0
        return statistics.median(rtts), cpu / (2 * n)
    finally:
        robot.close()
        world.close()


def _cpu_us(fn: object, rounds: int) -> float:
    """The best CPU time per call (us) over ``rounds`` x 7 batches."""
    timer = timeit.Timer(fn, timer=time.process_time)  # type: ignore[arg-type]
    number, _ = timer.autorange()
    return 1e6 * min(timer.repeat(repeat=7 * rounds, number=number)) / number


def bench_sign(tmp: Path, rounds: int) -> None:
    """Sign, verify and read a relay of a typical plan and of a winner."""
    from bench_wire import a_plan  # (bench/ is on the path of a script run from it)

    ids = make_credentials(tmp, ["robot1", "robot2"])
    signers = load_signers(tmp / "signers.json")
    seal = RelaySeal(RUN, signers, load_signing_key(ids["robot2"].sign_key or ""))
    check = RelaySeal(RUN, signers).check
    plan = a_plan()
    roster = list(range(8))
    ctx = msg.Ctx(roster, msg.PlanLimits.of(load(Path(__file__).parents[1] / "configs"
                                                 / "small.toml").shape))
    bodies = {"plan": msg.PlanMsg(msg.PlanId(0, 3, 2), plan.digest(), None, 0.0, plan.cost(),
                                  "first", plan, 0),
              "winner": msg.Winner(1, 4, 3)}
    for name, m in bodies.items():
        signed = signed_part(2, "abcdef012345", 5, m.KIND, m.to_body())
        sig = seal.sign(signed)
        payloads = {s: wire.encode(RELAY_KIND, relay_body(2, 1, signed, g), sender=1, seq=9)
                    for s, g in (("signed", sig), ("unsigned", None))}

        def read(payload: bytes, signed_run: bool) -> object:
            return parse_relay(1, payload, ctx, check=check if signed_run else None,
                               max_bytes=msg.PLAN_MAX_BYTES).msg

        sign_us = _cpu_us(lambda b=signed: seal.sign(b), rounds)
        verify_us = _cpu_us(lambda b=signed, g=sig: check(2, b, g), rounds)
        read_s = _cpu_us(lambda p=payloads["signed"]: read(p, True), rounds)
        read_u = _cpu_us(lambda p=payloads["unsigned"]: read(p, False), rounds)
        print(f"sign {name:6s} relay of {len(payloads['signed'])} B: sign {sign_us:.1f} us, "
              f"verify {verify_us:.1f} us; a robot reads it (envelope, signature, body) in "
              f"{read_s:.1f} us signed vs {read_u:.1f} us unsigned (+{read_s - read_u:.1f} us)")


def bench_attest(tmp: Path, rounds: int) -> None:
    """The world's attestation of a sighting (:mod:`runtime.attestation`): signing one
    obstacle (once per id) and a tick's cached look-up, and a robot's check of an ``O_new``
    of it, for each unknown obstacle of ``configs/estop.toml``."""
    from runtime.attestation import Attestations
    from runtime.signing import load_world_key

    ids = make_credentials(tmp, ["world", "robot1"])
    key = load_signing_key(ids["world"].sign_key or "")
    robot = Attestations(RUN, load_world_key(tmp / "signers.json"))
    scen = load(Path(__file__).parents[1] / "configs" / "estop.toml")
    for o in (o for o in scen.world.obstacles if not o.known):
        world = Attestations(RUN, None, key)
        att = world.sign([o])
        first = _cpu_us(lambda o=o: Attestations(RUN, None, key).sign([o]), rounds)
        cached = _cpu_us(lambda o=o, w=world: w.sign([o]), rounds)
        verify = _cpu_us(lambda o=o, a=att: robot.check(1, [o], a), rounds)
        print(f"attest {o.kind} {o.id}: the world signs it {first:.1f} us (once per id; a "
              f"tick's cached look-up {cached:.1f} us), a robot checks an O_new of it "
              f"{verify:.1f} us")


def bench_transport(creds: dict, a: argparse.Namespace) -> None:
    modes = ("plain", "mtls", "mtls+acl")
    out: dict[str, list[tuple[float, float]]] = {m: [] for m in modes}
    for _ in range(a.rounds):
        for m in modes:
            out[m].append(bounce(m, creds, a.n, a.bytes))
    for m in modes:
        rtt = statistics.median(r for r, _ in out[m])
        cpu = statistics.median(c for _, c in out[m])
        print(f"{m:9s} {a.bytes} B: round trip median {rtt * 1e6:.0f} us, CPU {cpu * 1e6:.1f} us "
              f"per message (both ends; {a.rounds} rounds of {a.n})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", choices=("transport", "sign", "attest"), default=None)
    ap.add_argument("--n", type=int, default=3000, help="round trips per mode and round")
    ap.add_argument("--bytes", type=int, default=200, help="payload size")
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if a.only in (None, "sign"):
            bench_sign(Path(tmp) / "sign", a.rounds)
        if a.only in (None, "attest"):
            bench_attest(Path(tmp) / "attest", a.rounds)
        if a.only in (None, "transport"):
            bench_transport(make_credentials(Path(tmp), ["world", "robot1"]), a)


if __name__ == "__main__":
    main()
