"""Transport tests: the wire format (pure) and the ring over REAL processes and REAL Zenoh.

Each multi-process test starts N ``tests/helpers/ring_peer.py`` processes. The test process
opens one Zenoh session listening on a free ``tcp/127.0.0.1`` port (the coordinator endpoint); every
peer connects to it and listens on ``tcp/127.0.0.1:0``; gossip then builds the full mesh.
Every test uses its own run id, so parallel runs never hear each other. After each test no
child process may be left.
"""

from __future__ import annotations

import json
import os
import queue
import random
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import psutil
import pytest
import zenoh

from agent.net import zenoh_config
from core.wire import codec as wire
from core.wire.codec import DropCounter, DropReason, WireError
from core.wire.events import EventKind
from core.wire.keys import RunKeys
from core.wire.messages import Failure, State
from runtime.session import CHORDS, ring_endpoints
from tests.helpers.wire import BAD_PAYLOADS, check_keys, free_port

PEER = Path(__file__).parents[1] / "helpers" / "ring_peer.py"
LEASE_MS = 1000


# ======================================================================================
# wire format (pure)


def test_wire_roundtrip_and_envelope() -> None:
    raw = wire.encode("state", {"x": 1.5, "l": [1, 2], "s": "a"}, sender=3, seq=7)
    env = msgpack.unpackb(raw)
    assert env == {"v": wire.WIRE_VERSION, "k": "state", "s": 3, "n": 7,
                   "b": {"x": 1.5, "l": [1, 2], "s": "a"}}
    msg = wire.decode(raw)
    assert (msg.kind, msg.sender, msg.seq, msg.body["x"]) == ("state", 3, 7, 1.5)


def test_wire_numpy_arrays_are_compact_float64() -> None:
    a = np.random.default_rng(0).normal(size=(100, 2))
    raw = wire.encode("plan", {"p": a, "i": np.int64(4), "f": np.float32(0.5)}, sender=0, seq=0)
    assert len(raw) < 100 * 2 * 8 + 64  # raw float64 plus a small header
    body = wire.decode(raw).body
    assert body["p"].dtype == np.float64 and np.array_equal(body["p"], a)
    assert body["i"] == 4 and body["f"] == 0.5
    assert np.array_equal(wire.float_array(body["p"], (None, 2)), a)


def test_float_array_accepts_list_bytes_ndarray() -> None:
    want = np.array([[1.0, 2.0], [3.0, 4.0]])
    assert np.array_equal(wire.float_array([[1, 2], [3, 4]], (2, 2)), want)
    assert np.array_equal(wire.float_array(want.astype("<f8").tobytes(), (None, 2)), want)
    assert np.array_equal(wire.float_array(want, (2, None)), want)
    assert wire.float_array(b"", (None, 2)).shape == (0, 2)
    bad: list[tuple[Any, tuple[int | None, ...]]] = [
        ([[1, 2]], (2, 2)), ([1, float("nan")], (2,)), (b"1234567", (None,)),
        ("abc", (None,)), ([[1, 2], [3]], (2, 2)), ([True, False], (2,)), (b"", (3,)),
    ]
    for obj, shape in bad:
        with pytest.raises(WireError):
            wire.float_array(obj, shape)


def test_validators() -> None:
    assert wire.finite_float(3) == 3.0
    for x in (float("inf"), float("nan"), True, "1", None):
        with pytest.raises(WireError):
            wire.finite_float(x)
    assert wire.int_field(5, lo=0, hi=5) == 5
    for x in (True, 1.0, -1):
        with pytest.raises(WireError):
            wire.int_field(x, lo=0)
    with pytest.raises(WireError):
        wire.require({}, "a")


def test_encode_refuses_what_decode_would_drop() -> None:
    for body in ({"x": float("nan")}, {"x": [float("inf")]}, {"a": np.array([np.nan])}, {1: 2}):
        with pytest.raises((ValueError, TypeError)):
            wire.encode("k", body, sender=0, seq=0)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        wire.encode("", {}, sender=0, seq=0)
    with pytest.raises(ValueError):
        wire.encode("k", {}, sender=0, seq=-1)






#: where a robot's state or relay key gives another reason than the plain decoder: the ring's
#: envelopes are read straight as their structs (``core.wire.relay``), the kind first (these
#: are ``state`` envelopes: on the relay key, the wrong kind), then the header, which holds no
#: unknown key (``x``, ``a``) and no body that is not a map: (on the state key, on the relay key)
RING_REASONS = {name: (DropReason.BAD_BODY, DropReason.UNKNOWN_KIND)
                for name in ("body_list", "nan", "deep_inf", "ext", "ext_code")}


@pytest.mark.parametrize(("name", "payload", "reason"), BAD_PAYLOADS,
                         ids=[b[0] for b in BAD_PAYLOADS])
def test_decode_drops_with_reason(name: str, payload: bytes, reason: DropReason) -> None:
    with pytest.raises(WireError) as err:
        wire.decode(payload)
    assert err.value.reason == reason, name
    drops = DropCounter()
    assert wire.try_decode(payload, drops=drops) is None
    assert drops.as_dict() == {reason.value: 1} and drops.total == 1


def test_decode_fuzz_never_raises_anything_else() -> None:
    rng = random.Random(5)
    good = wire.encode("relay", {"a": [1.0, 2.0], "p": np.ones((3, 2))}, sender=2, seq=9)
    drops = DropCounter()
    for _ in range(3000):
        buf = bytearray(good)
        for _ in range(rng.randint(1, 4)):
            buf[rng.randrange(len(buf))] = rng.randrange(256)
        if rng.random() < 0.2:
            buf = buf[: rng.randrange(len(buf))]
        wire.try_decode(bytes(buf), drops=drops)  # must not raise
    assert wire.try_decode("not bytes", drops=drops) is None
    assert drops["not_bytes"] == 1


# ======================================================================================
# multi-process harness


class Peer:
    """One ring_peer.py process and the JSON events it printed."""

    def __init__(self, rid: int, proc: subprocess.Popen[str], stderr: Path) -> None:
        self.rid = rid
        self.proc = proc
        self.stderr = stderr
        self.events: list[dict[str, Any]] = []
        self._cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                ev = json.loads(line)
            except json.JSONDecodeError:
                continue
            with self._cond:
                self.events.append(ev)
                self._cond.notify_all()

    def send(self, **cmd: Any) -> None:
        """Write one command line to the peer's stdin."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()

    def wait(self, pred: Callable[[dict[str, Any]], bool], timeout: float, what: str,
             start: int = 0) -> dict[str, Any]:
        """The first event from index ``start`` on that satisfies ``pred``."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for ev in self.events[start:]:
                    if pred(ev):
                        return ev
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    err = self.stderr.read_text()[-2000:]
                    raise AssertionError(f"robot {self.rid}: no {what} in {timeout}s;"
                                         f" events={self.events[-8:]} stderr={err}")
                self._cond.wait(left)

    def of(self, ev: str) -> list[dict[str, Any]]:
        """All events of one type so far."""
        with self._cond:
            return [e for e in self.events if e["ev"] == ev]

    def linked(self, nb: list[int | None], timeout: float) -> dict[str, Any]:
        """Wait until the peer reports both links confirmed with neighbours ``nb``."""
        return self.wait(lambda e: e["ev"] == "linked" and e["nb"] == nb, timeout,
                         f"linked {nb}")

    def report(self, timeout: float = 5.0) -> dict[str, Any]:
        """Ask for and return a fresh report."""
        with self._cond:
            start = len(self.events)
        self.send(cmd="report")
        return self.wait(lambda e: e["ev"] == "report", timeout, "report", start)




class Cluster:
    """A coordinator session in this process plus N peer processes of one run."""

    def __init__(self, n: int, tmp: Path) -> None:
        self.n = n
        self.run_id = "t" + uuid.uuid4().hex[:12]
        self.keys = RunKeys(self.run_id)
        self.roster = list(range(n))
        port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.session = zenoh.open(zenoh_config(listen=[self.endpoint], connect=[],
                                               lease_ms=LEASE_MS))
        self.tmp = tmp
        self.retired: list[Peer] = []  # replaced by a restart; still to be reaped
        self.peers = [self.spawn(i) for i in self.roster]
        for p in self.peers:
            p.linked([(p.rid - 1) % n, (p.rid + 1) % n], timeout=15)

    def spawn(self, rid: int) -> Peer:
        """Start (or restart, with a new incarnation) robot ``rid``."""
        err = self.tmp / f"peer{rid}.{len(self.retired)}.err"
        cmd = [sys.executable, str(PEER), "--run-id", self.run_id, "--id", str(rid),
               "--roster", ",".join(map(str, self.roster)), "--connect", self.endpoint,
               "--lease-ms", str(LEASE_MS)]
        with err.open("w") as f:
            proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                    stderr=f, text=True, bufsize=1)
        return Peer(rid, proc, err)

    def kill(self, rid: int, sig: int = signal.SIGKILL) -> float:
        """Send ``sig`` to robot ``rid``; returns the monotonic time just before."""
        t = time.monotonic()
        os.kill(self.peers[rid].proc.pid, sig)
        return t

    def relay_once(self, origin: int, receivers: list[int], tag: str,
                   timeout: float = 5.0) -> dict[int, dict[str, Any]]:
        """Originate a relay and return each receiver's (single) delivery of it."""
        self.peers[origin].send(cmd="relay", kind="test", body={"tag": tag})
        got = {}
        for r in receivers:
            got[r] = self.peers[r].wait(
                lambda e: e["ev"] == "relay" and e["body"].get("tag") == tag, timeout,
                f"relay {tag}")
        return got

    def close(self) -> None:
        """Stop every peer (quit, then SIGKILL stragglers) and close the session."""
        everyone = self.peers + self.retired
        for p in everyone:
            if p.proc.poll() is None:
                try:
                    p.send(cmd="quit")
                except (BrokenPipeError, OSError):
                    pass
        for p in everyone:
            try:
                p.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.proc.kill()
                p.proc.wait(timeout=5)
            for f in (p.proc.stdin, p.proc.stdout):
                if f is not None:
                    try:
                        f.close()
                    except OSError:
                        pass
        self.session.close()


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Callable[[int], Cluster]]:
    """Factory of clusters, all torn down after the test; then no child may be left."""
    made: list[Cluster] = []

    def make(n: int) -> Cluster:
        c = Cluster(n, tmp_path)
        made.append(c)
        return c

    try:
        yield make
    finally:
        for c in made:
            c.close()
        left = psutil.Process().children(recursive=True)
        assert not left, f"child processes left: {left}"


def count_relays(peer: Peer, settle: float = 0.3) -> Counter[tuple[int, str, int]]:
    """Deliveries per (origin, incarnation, seq), after a settle time for late duplicates."""
    time.sleep(settle)
    return Counter((e["origin"], e["inc"], e["seq"]) for e in peer.of("relay"))


def wait_drops(peer: Peer, want: dict[str, int], timeout: float) -> dict[str, int]:
    """Ask for reports until the drop counts equal ``want`` (or time is up); the last counts."""
    deadline = time.monotonic() + timeout
    while True:
        drops = dict(peer.report()["drops"])
        if drops == want or time.monotonic() > deadline:
            return drops
        time.sleep(0.1)


def rewire_of(peer: Peer, failed: int, timeout: float) -> dict[str, Any]:
    """The rewire event of ``peer`` for the failed robot."""
    return peer.wait(lambda e: e["ev"] == EventKind.REWIRE and e["robot"] == failed, timeout,
                     f"rewire around {failed}")


# ======================================================================================
# multi-process tests


@pytest.mark.slow
@pytest.mark.timeout(40)
def test_a_relay_reaches_everyone_exactly_once(cluster: Callable[[int], Cluster]) -> None:
    """Every relay is delivered exactly once to every other robot, and each robot hears a copy
    of it within floor(N/2) <= ceil(N/2) hops (the ring's diameter).

    Flooding delivers the first copy to arrive; under heavy CPU contention the copy going the
    long way round can win (measured: 0/400 deliveries idle, ~2/400 with 4 CPU burners on 2
    cores, ~12/600 with 6). The short way's copy is then forwarded once more
    (:class:`core.team.ring.RelayFlood`), so the bound holds for the fewest-hops copy whatever the
    load; a one-way relay would fail it.
    """
    c = cluster(5)
    bound = c.n // 2
    sent = 0
    for origin in c.roster:
        others = [r for r in c.roster if r != origin]
        for attempt in range(3):
            got = c.relay_once(origin, others, f"a{origin}.{attempt}")
            sent += 1
            assert all(ev["origin"] == origin for ev in got.values())
            assert max(ev["hops"] for ev in got.values()) <= c.n - 1
    counts = {p.rid: count_relays(p, settle=0.3 if p.rid == 0 else 0.0) for p in c.peers}
    assert sum(len(v) for v in counts.values()) == sent * (c.n - 1)
    for rid, cnt in counts.items():
        assert set(cnt.values()) == {1}, (rid, cnt)
    for p in c.peers:
        hops = p.report()["hops"]
        fewest = {int(h): k for h, k in hops["fewest"].items()}
        assert sum(fewest.values()) == sent - 3, (p.rid, hops)  # (all but its own 3)
        assert max(fewest) <= bound, (p.rid, hops)
        assert fewest.get(1) == 6, (p.rid, hops)  # its two neighbours' relays, straight


@pytest.mark.slow
@pytest.mark.timeout(40)
def test_a_message_told_to_a_neighbour_reaches_it_only(cluster: Callable[[int], Cluster]) -> None:
    """``tell`` (a bids bundle on its way to the holder) is delivered by that neighbour only:
    the other neighbour hears it on the same key and drops it, nobody forwards it."""
    c = cluster(5)
    for origin, to in ((0, 1), (0, 4), (3, 2)):
        tag = f"t{origin}.{to}"
        c.peers[origin].send(cmd="relay", kind="test", body={"tag": tag}, to=to)
        got = c.peers[to].wait(lambda e, tag=tag: e["ev"] == "relay"
                               and e["body"].get("tag") == tag, 5.0, f"told {tag}")
        assert got["hops"] == 1 and got["origin"] == origin
        time.sleep(0.3)  # a forwarded copy would have arrived by now
        for p in c.peers:
            n = sum(1 for e in p.of("relay") if e["body"].get("tag") == tag)
            assert n == (1 if p.rid == to else 0), (tag, p.rid, n)
    assert all(p.report()["drops"] == {} for p in c.peers)


@pytest.mark.slow
@pytest.mark.timeout(40)
def test_b_sigkill_one_neighbours_rewire(cluster: Callable[[int], Cluster]) -> None:
    c = cluster(5)
    t_kill = c.kill(2)
    ev1, ev3 = rewire_of(c.peers[1], 2, 3), rewire_of(c.peers[3], 2, 3)
    assert ev1["new"] == [0, 3] and ev3["new"] == [1, 4]
    for ev in (ev1, ev3):
        assert ev["cause"] == "delete"
        assert 0 <= ev["latency"] < 0.5
        assert ev["seen_at"] - t_kill < 1.0
    print(f"\nSIGKILL: detect {ev1['seen_at'] - t_kill:.4f}/{ev3['seen_at'] - t_kill:.4f} s,"
          f" rewire latency {ev1['latency'] * 1e3:.2f}/{ev3['latency'] * 1e3:.2f} ms")
    c.peers[1].linked([0, 3], 3)
    c.peers[3].linked([1, 4], 3)
    assert c.peers[1].wait(lambda e: e["ev"] == "new_neighbour", 1, "hook")["robot"] == 3
    survivors = [0, 1, 3, 4]
    for origin in (0, 1, 3):
        got = c.relay_once(origin, [r for r in survivors if r != origin], f"b{origin}")
        assert max(e["hops"] for e in got.values()) <= len(survivors) - 1
    for r in survivors:
        counts = count_relays(c.peers[r], settle=0.3 if r == 0 else 0.0)
        assert set(counts.values()) == {1}


@pytest.mark.slow
@pytest.mark.timeout(40)
def test_c_sigkill_two_adjacent(cluster: Callable[[int], Cluster]) -> None:
    c = cluster(5)
    t_kill = c.kill(1)
    c.kill(2)
    c.peers[0].linked([4, 3], 3)
    c.peers[3].linked([0, 4], 3)
    for r in (0, 3):
        evs = c.peers[r].of(EventKind.REWIRE)
        assert evs and evs[-1]["new"] == ([4, 3] if r == 0 else [0, 4])
        assert all(e["latency"] < 0.5 for e in evs)
        print(f"\ndouble SIGKILL robot {r}: "
              + ", ".join(f"{e['robot']} seen +{e['seen_at'] - t_kill:.4f}s"
                          f" lat {e['latency'] * 1e3:.2f}ms" for e in evs))
    assert c.peers[4].of(EventKind.REWIRE) == []  # robot 4's neighbours (3, 0) did not change
    survivors = [0, 3, 4]
    for origin in survivors:
        c.relay_once(origin, [r for r in survivors if r != origin], f"c{origin}")
    for r in survivors:
        assert set(count_relays(c.peers[r], settle=0.3 if r == 0 else 0.0).values()) == {1}


@pytest.mark.slow
@pytest.mark.timeout(40)
def test_d_sigstop_detected_by_lease(cluster: Callable[[int], Cluster]) -> None:
    c = cluster(5)
    t_stop = c.kill(2, signal.SIGSTOP)
    try:
        ev1, ev3 = rewire_of(c.peers[1], 2, 3), rewire_of(c.peers[3], 2, 3)
        detect = [ev1["seen_at"] - t_stop, ev3["seen_at"] - t_stop]
        print(f"\nSIGSTOP (lease {LEASE_MS} ms): detect {detect[0]:.3f}/{detect[1]:.3f} s,"
              f" rewire latency {ev1['latency'] * 1e3:.2f}/{ev3['latency'] * 1e3:.2f} ms")
        assert all(0.3 < d < 3.0 for d in detect)
        assert ev1["new"] == [0, 3] and ev3["new"] == [1, 4]
        c.peers[1].linked([0, 3], 3)
        c.peers[3].linked([1, 4], 3)
        c.relay_once(4, [0, 1, 3], "d4")
        time.sleep(1.3)  # > maintenance period: the frozen robot must not be wired back in
        rewires = c.peers[1].of(EventKind.REWIRE) + c.peers[3].of(EventKind.REWIRE)
        assert [e["cause"] for e in rewires] == ["delete", "delete"]
    finally:
        c.kill(2, signal.SIGKILL)


@pytest.mark.slow
@pytest.mark.timeout(40)
def test_e_declared_keys_name_only_me_neighbours_world(
    cluster: Callable[[int], Cluster],
) -> None:
    c = cluster(5)
    k = c.keys
    # World side: one subscriber on world/from/*, and a publisher to one robot.
    inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    sub = c.session.declare_subscriber(
        k.world_from_all(), lambda s: inbox.put((str(s.key_expr), s.payload.to_bytes())))
    to3 = c.session.declare_publisher(k.world_to(3))
    deadline = time.monotonic() + 3
    while not to3.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.2)  # the subscriber declaration above also needs to reach the robots
    to3.put(wire.encode("stop", {"reason": "go"}, sender=-1, seq=0))
    w = c.peers[3].wait(lambda e: e["ev"] == "world", 3, "world message")
    assert (w["kind"], w["sender"], w["body"]) == ("stop", -1, {"reason": "go"})
    for p in c.peers:
        p.send(cmd="world", body={"tag": f"robot {p.rid}"})
    heard = {}
    while len(heard) < c.n:
        key, raw = inbox.get(timeout=3)
        msg = wire.decode(raw)
        heard[k.parse_world_from(key)] = msg.sender
    assert heard == {i: i for i in c.roster}
    sub.undeclare()
    to3.undeclare()

    c.kill(2)
    c.peers[1].linked([0, 3], 3)
    c.peers[3].linked([1, 4], 3)
    for p in c.peers:
        if p.rid != 2:
            check_keys(k, p.rid, p.report(), c.n)




@pytest.mark.slow
@pytest.mark.timeout(40)
def test_f_malformed_payloads_are_dropped_and_counted(
    cluster: Callable[[int], Cluster],
) -> None:
    c = cluster(5)
    k = c.keys
    block = zenoh.CongestionControl.BLOCK  # the default DROP may lose some under load
    pubs = {name: c.session.declare_publisher(key, congestion_control=block)
            for name, key in (("state", k.state(1)), ("relay", k.relay(1)),
                              ("world", k.world_to(0)))}
    deadline = time.monotonic() + 3
    while not all(p.matching_status.matching for p in pubs.values()):
        assert time.monotonic() < deadline
        time.sleep(0.01)
    time.sleep(0.2)
    injected = [(name, payload, *RING_REASONS.get(name, (reason, reason)))
                for name, payload, reason in BAD_PAYLOADS]
    injected += [
        ("wrong_sender", wire.encode("state", {"nb": [], "b": {}}, sender=3, seq=0),
         DropReason.WRONG_SENDER, DropReason.WRONG_SENDER),
        ("wrong_kind", wire.encode("hello", {}, sender=1, seq=0), DropReason.UNKNOWN_KIND,
         DropReason.UNKNOWN_KIND),
    ]
    expect: Counter[str] = Counter()
    for _name, payload, on_state, on_relay in injected:
        pubs["state"].put(payload)
        pubs["relay"].put(payload)
        expect[on_state.value] += 1
        expect[on_relay.value] += 1
    signed = wire.encode("failure", {"i": "x", "b": {"robot": 3, "cause": "delete"}},
                         sender=1, seq=0)
    bad_relays = [
        ({"o": 1}, DropReason.BAD_BODY),
        ({"o": 1, "h": 99, "m": signed}, DropReason.BAD_FIELD),
        ({"o": 42, "h": 0, "m": signed}, DropReason.BAD_BODY),
        ({"o": 1, "h": 0, "m": wire.encode("failure", {"i": "x", "b": [1]}, sender=1, seq=0)},
         DropReason.BAD_BODY),
        ({"o": 1, "i": "x", "h": 0, "m": signed}, DropReason.BAD_BODY),  # (an unknown key)
    ]
    for body, reason in bad_relays:
        pubs["relay"].put(wire.encode("relay", body, sender=1, seq=0))
        expect[reason.value] += 1
    pubs["state"].put(wire.encode("state", {"nb": "x", "b": {}}, sender=1, seq=10**6))
    expect[DropReason.BAD_BODY.value] += 1
    pubs["world"].put(b"\xc1")
    for r in (0, 2):  # robot 1's two neighbours; robot 0 also got the world garbage
        want = dict(expect)
        if r == 0:
            want[DropReason.MALFORMED.value] += 1
        drops = wait_drops(c.peers[r], want, timeout=5)
        assert drops == want, r
    for r in (3, 4):
        assert c.peers[r].report()["drops"] == {}
    assert all(p.proc.poll() is None for p in c.peers)
    for p in pubs.values():
        p.undeclare()
    c.relay_once(1, [0, 2, 3, 4], "f1")  # the ring still works, from and through robot 1
    c.relay_once(0, [1, 2, 3, 4], "f0")


@pytest.mark.slow
@pytest.mark.timeout(40)
def test_g_restarted_robot_is_wired_back_in(cluster: Callable[[int], Cluster]) -> None:
    c = cluster(5)
    c.kill(2)
    c.peers[1].linked([0, 3], 3)
    c.peers[3].linked([1, 4], 3)
    c.relay_once(0, [1, 3, 4], "g-missed")  # robot 2 misses this one
    c.retired.append(c.peers[2])
    c.peers[2] = c.spawn(2)  # same id, new incarnation
    c.peers[2].linked([1, 3], 10)
    for r, nb in ((1, [0, 2]), (3, [2, 4])):
        c.peers[r].linked(nb, 3)  # found by the periodic gap probe (maintenance_s = 1)
        ev = c.peers[r].of(EventKind.REWIRE)[-1]
        assert (ev["cause"], ev["robot"], ev["added"]) == ("rejoin", 2, [2])
        hook = c.peers[r].wait(lambda e: e["ev"] == "new_neighbour" and e["robot"] == 2, 1,
                               "new_neighbour hook")
        assert hook["robot"] == 2
    c.relay_once(0, [1, 2, 3, 4], "g-after")
    c.relay_once(2, [0, 1, 3, 4], "g-from-new")
    assert [e["body"]["tag"] for e in c.peers[2].of("relay")] == ["g-after"]  # not its own
    for r in c.roster:
        assert set(count_relays(c.peers[r], settle=0.3 if r == 0 else 0.0).values()) == {1}


def test_lone_robot_drops_missing_neighbours_in_process() -> None:
    """A real session with nobody else: missing neighbours are dropped; alone -> no links."""
    from agent.net import RingNode

    conf = zenoh_config(listen=["tcp/127.0.0.1:0"], connect=[])
    with zenoh.open(conf) as session:
        node = RingNode(session, run_id="t" + uuid.uuid4().hex[:12], roster=[0, 1, 2], me=0)
        with node:
            assert node.neighbours == (2, 1)
            assert not node.wait_ready(0.2)
            assert node.wait_ready(0.2, drop_missing=True)
            assert node.neighbours == (None, None)
            assert [e.cause for e in node.rewires] == ["missing"]
            assert node.rewires[0].new == (None, None)
            node.relay(Failure(1, "delete"))  # nobody listens; must not fail
            res = node.poll()
            assert res.relays == [] and res.states == {}
            active = {d.key for d in node.declared_keys if d.op == "declare"} - {
                d.key for d in node.declared_keys if d.op == "undeclare"}
            assert all("/robot/0/" in k or "/world/" in k or "/alive/0/" in k for k in active)
        assert node.declared_keys[-1].op == "undeclare"


def test_states_aside_wake_no_poll_but_reach_the_next() -> None:
    """``state_wakes`` off (realtime): a neighbour's state waits aside, taken by the next poll
    that ends; on (lockstep, the default), the state itself ends a waiting poll."""
    from agent.net import RingNode

    port, run = free_port(), "t" + uuid.uuid4().hex[:12]
    quiet_conf = zenoh_config(listen=[f"tcp/127.0.0.1:{port}"], connect=[])
    loud_conf = zenoh_config(listen=["tcp/127.0.0.1:0"], connect=[f"tcp/127.0.0.1:{port}"])
    with zenoh.open(quiet_conf) as sq, zenoh.open(loud_conf) as sl:
        quiet = RingNode(sq, run_id=run, roster=[0, 1], me=0, state_wakes=False,
                         maintenance_s=None)
        loud = RingNode(sl, run_id=run, roster=[0, 1], me=1, maintenance_s=None)
        with quiet, loud:
            assert quiet.wait_ready(10) and loud.wait_ready(10)
            quiet.poll(0.2)  # (whatever else was pending)
            quiet.publish_state(State(1, 0.0, None))
            t0 = time.monotonic()
            got = loud.poll(10.0)
            assert time.monotonic() - t0 < 8 and got.states[0].state == State(1, 0.0, None)
            loud.publish_state(State(2, 0.0, None))
            t0 = time.monotonic()
            got = quiet.poll(0.5)
            assert time.monotonic() - t0 >= 0.45  # not woken by the state ...
            assert got.states[1].state == State(2, 0.0, None)  # ... but it was taken


def test_a_token_seen_gone_is_not_wired_back_in() -> None:
    """A robot whose token I saw go stays out of the ring even if a liveliness get still
    answers for that incarnation (a router that has not heard of the death yet: here the token
    is simply still declared); a new incarnation of it (a restart) is wired back in."""
    from agent.net import RingNode

    port, run = free_port(), "t" + uuid.uuid4().hex[:12]
    keys = RunKeys(run)
    node_conf = zenoh_config(listen=[f"tcp/127.0.0.1:{port}"], connect=[])
    others_conf = zenoh_config(listen=["tcp/127.0.0.1:0"], connect=[f"tcp/127.0.0.1:{port}"])
    with zenoh.open(node_conf) as sn, zenoh.open(others_conf) as so:
        tokens = [so.liveliness().declare_token(keys.alive(r, f"i{r}")) for r in (1, 2)]
        node = RingNode(sn, run_id=run, roster=[0, 1, 2], me=0, maintenance_s=None)
        with node:
            assert node.wait_ready(10) and node.neighbours == (2, 1)
            node._on_alive(2, keys.alive(2, "i2"), True, node.clock())  # its DELETE
            assert node.neighbours == (1, 1) and node.rewires[-1].cause == "delete"
            node.membership.maintain()  # probes the gap: robot 2's "i2" still answers
            assert node.neighbours == (1, 1), "wired back to a token it saw go"
            tokens.append(so.liveliness().declare_token(keys.alive(2, "i2-restarted")))
            deadline = time.monotonic() + 10
            while node.neighbours != (2, 1) and time.monotonic() < deadline:
                node.membership.maintain()
                node.poll(0.1)
            assert node.neighbours == (2, 1) and node.rewires[-1].cause == "rejoin"
        for tok in tokens:
            tok.undeclare()


def test_large_messages_map_no_shared_memory() -> None:
    """A plan (over Zenoh's 3 KB shared-memory threshold) crosses a real session pair from
    :func:`zenoh_config` as plain bytes: no shared-memory pool is mapped (by default Zenoh made
    a 16 MiB one at the first such put, ~30 ms of CPU mid-mission; a SIGKILLed robot left it in
    ``/dev/shm``)."""
    shm = Path("/dev/shm")
    if not shm.is_dir():
        pytest.skip("no /dev/shm here")
    port, key = free_port(), "t" + uuid.uuid4().hex[:12] + "/plan"
    before = {p.name for p in shm.glob("*.zenoh")}
    got: list[int] = []
    with (zenoh.open(zenoh_config(listen=[f"tcp/127.0.0.1:{port}"], connect=[])) as a,
          zenoh.open(zenoh_config(listen=["tcp/127.0.0.1:0"],
                                  connect=[f"tcp/127.0.0.1:{port}"])) as b):
        sub = b.declare_subscriber(key, lambda s: got.append(len(s.payload.to_bytes())))
        pub = a.declare_publisher(key)
        deadline = time.monotonic() + 10
        while not got and time.monotonic() < deadline:
            pub.put(b"p" * 6000)
            time.sleep(0.05)
        made = {p.name for p in shm.glob("*.zenoh")} - before
        sub.undeclare()
        pub.undeclare()
    assert got and got[0] == 6000
    assert not made, f"Zenoh mapped shared memory: {sorted(made)}"


# ======================================================================================
# topology (pure)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 8, 30])
def test_ring_topology_links_near_robots_once_and_grows_no_links(n: int) -> None:
    roster = [7 * k for k in range(n)]
    world, robots = ring_endpoints("/tmp/rf-x", roster)
    assert world.connect == [] and len(world.listen) == 1
    listens = [e.listen[0] for e in robots.values()] + world.listen
    assert len(set(listens)) == n + 1  # one socket per process
    sock = {e.listen[0]: rid for rid, e in robots.items()}
    links: Counter[frozenset[int]] = Counter()
    for rid, e in robots.items():
        assert e.connect[0] == world.listen[0]  # everyone links to the world
        for ep in e.connect[1:]:
            links[frozenset((rid, sock[ep]))] += 1
    assert set(links.values()) <= {1}  # each link opened from one side only
    for j in range(n):  # robots up to CHORDS apart on the roster are linked, nobody else
        for d in range(1, n):
            pair = frozenset((roster[j], roster[(j + d) % n]))
            assert (pair in links) == (min(d, n - d) <= CHORDS), (j, d)
    degree = Counter(r for pair in links for r in pair)
    assert max(degree.values(), default=0) <= 2 * CHORDS


def test_ring_topology_refuses_socket_paths_too_long() -> None:
    with pytest.raises(ValueError, match="too long"):
        ring_endpoints("/tmp/" + "d" * 120, [0, 1, 2])
