"""Fuzz of every wire decoder: random bytes, random msgpack trees and struct-shaped bodies with
bad values never raise anything but WireError, and what they accept is in range."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.model.config import load
from core.model.geometry import Obstacle, circle, polygon
from core.model.trajectory import Plan
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire import relay as ring
from core.wire.codec import WireError
from core.wire.events import EventKind
from core.wire.fields import MAX_COUNT, MAX_ID, Ctx, PlanId, PlanLimits
from core.wire.keys import RunKeys

ROOT = Path(__file__).resolve().parents[2]
ROSTER = (0, 1, 2, 3, 4)
CTX = Ctx(ROSTER, PlanLimits.of(load(ROOT / "configs" / "small.toml").shape))
TABLES = {"to robot": msg.TO_ROBOT, "to world": msg.TO_WORLD, "relays": msg.RELAYS}
TYPES = sorted({tp for t in TABLES.values() for tp in t.values()} | {msg.State, msg.Bid},
               key=lambda tp: tp.__name__)
FUZZ = settings(max_examples=200, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# leaves near every edge a field has: ids, counters, the ±2**53 and 2**31 bounds, -1, 0
EDGE_INTS = st.sampled_from([-(2**63), -(2**53) - 1, -2, -1, 0, 1, 2, 4, 5, 9, 2**31,
                             2**31 + 1, MAX_COUNT, MAX_COUNT + 1, 2**64 - 1])
FLOATS = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [0.0, -0.0, 1.0, -1.0, 8 * math.pi, 8 * math.pi + 1e-9, 1e308, 2.0, 0.5])
LEAVES = (st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | EDGE_INTS | FLOATS
          | st.text(max_size=70) | st.binary(max_size=40)
          | st.sampled_from(["first", "improve", "estop", "delete", "x", "rewire"]))
TREES = st.recursive(LEAVES, lambda kids: st.lists(kids, max_size=5)
                     | st.dictionaries(st.text(max_size=8), kids, max_size=5), max_leaves=20)


def _ok_int(x: int, lo: int = -1, hi: int = MAX_COUNT) -> bool:
    return not isinstance(x, bool) and lo <= x <= hi


def _ok_id(pid: PlanId | None) -> bool:
    return pid is None or (_ok_int(pid.epoch, 0) and _ok_int(pid.seq, 0)
                           and pid.author in ROSTER)


def _finite(x: Any) -> bool:
    """Every float in ``x`` (a decoded value, arrays and nested values included) is finite."""
    if isinstance(x, float):
        return math.isfinite(x)
    if isinstance(x, np.ndarray):
        return bool(np.isfinite(x).all())
    if isinstance(x, list | tuple):
        return all(map(_finite, x))
    if isinstance(x, dict):
        return all(map(_finite, x.values()))
    if isinstance(x, Obstacle):
        return _finite([x.vertices, x.center, x.radius])
    if isinstance(x, Plan):
        return _finite([x.t, x.q, x.v, x.a])
    if isinstance(x, msg.Body):
        return all(_finite(getattr(x, f)) for f in x.__struct_fields__)
    return True


def in_range(b: msg.Body) -> bool:
    """An independent oracle of what a checked message may hold."""
    if not _finite(b):
        return False
    match b:
        case msg.State():
            return (_ok_int(b.k, -1) and (b.phi is None or abs(b.phi) <= 8 * math.pi)
                    and _ok_id(b.plan))
        case msg.Tick():
            return (_ok_int(b.k, 0) and _ok_int(b.late, 0) and b.p.shape == (2,)
                    and (b.obs is None or all(isinstance(o, Obstacle) for o in b.obs)))
        case msg.Cmd():
            return _ok_int(b.k, 0) and b.w.shape == (2,) and _ok_id(b.plan)
        case msg.Start():
            return list(b.roster) == list(ROSTER) and b.holder in ROSTER
        case msg.Hello():
            return 0 < len(b.inc) <= 64 and _ok_int(b.pid, 1, 2**31)
        case msg.Winner():
            return _ok_int(b.epoch, 0) and _ok_int(b.round, 0) and b.winner in ROSTER
        case msg.Bid():
            return (_ok_int(b.epoch, 0) and _ok_int(b.round, 0) and _ok_id(b.base)
                    and (b.bid is None or b.bid > 0) and (b.cost is None or b.cost > 0)
                    and (b.bid is None or b.cost is not None)
                    and (b.holder is None or b.holder.winner in ROSTER))
        case msg.BidBundle():
            robots = [r for r, _ in b.bids]
            return (b.to in ROSTER and 0 < len(robots) == len(set(robots)) <= len(ROSTER)
                    and set(robots) <= set(ROSTER) and all(in_range(x) for _, x in b.bids))
        case msg.Failure():
            return b.robot in ROSTER and b.cause in msg.FAILURE_CAUSES
        case msg.Event():
            return 0 < len(b.kind) <= 32 and len(b.f) <= msg.MAX_EVENT_FIELDS - 2 and all(
                type(v) is not int or _ok_int(v, -(2**53)) for v in b.f.values())
        case msg.Stop():
            return 0 < len(b.reason) <= 64
        case msg.PlanMsg() | msg.PlanReport():
            return _ok_id(b.id) and b.digest == b.plan.digest()
        case msg.ObstaclesMsg():
            return all(isinstance(o, Obstacle) and 0 <= o.id <= MAX_ID for o in b.obs)
    return isinstance(b, msg.Exit | msg.Bye)


def read_or_drop(tp: type[msg.Body], data: Any) -> None:
    """Read ``data`` as ``tp``: it raises WireError or gives a value in range."""
    try:
        got = msg.read(tp, data, CTX)
    except WireError:
        return
    assert isinstance(got, tp) and in_range(got), got


@FUZZ
@given(st.binary(max_size=200))
def test_random_bytes_are_dropped_or_read(data: bytes) -> None:
    for table in TABLES.values():
        try:
            msg.decode(data, table, CTX)
        except WireError:
            pass
    try:
        wire.decode(data)
    except WireError:
        pass
    for tp in TYPES:
        read_or_drop(tp, data)


@FUZZ
@given(kind=st.sampled_from(sorted({k for t in TABLES.values() for k in t}) + ["x", ""]),
       body=TREES, sender=TREES | EDGE_INTS, seq=TREES | EDGE_INTS)
def test_random_trees_in_an_envelope(kind: str, body: Any, sender: Any, seq: Any) -> None:
    payload = msgpack.packb({"v": wire.WIRE_VERSION, "k": kind, "s": sender, "n": seq,
                             "b": body}, use_bin_type=True)
    for table in TABLES.values():
        try:
            m = msg.decode(payload, table, CTX)
        except WireError:
            continue
        assert m.kind == kind and isinstance(m.body, table[kind]) and in_range(m.body)
    try:
        plain = wire.decode(payload)
    except WireError:
        return
    for tp in TYPES:
        read_or_drop(tp, plain.body)


def _baselines() -> dict[type[msg.Body], dict[str, Any]]:
    """A valid plain body of every message (msgpack-plain: lists, dicts, bytes)."""
    sc = load(ROOT / "configs" / "small.toml").shape
    acc = np.zeros((3, 4))
    acc[0, 1], acc[2, 1] = 0.5, -0.5
    plan = Plan.from_controls(0.0, sc.start, np.zeros(4), [2.0, 3.0, 2.0], acc)
    pid = PlanId(0, 3, 2)
    obs = (circle(3, 1.0, 2.0, 3.0), polygon(4, [[0, 0], [1, 0], [0, 1]]))
    bid = msg.Bid(1, 4, pid, 2.5, 40.0, msg.Winner(1, 3, 2))
    bodies = [
        msg.Start(2, ROSTER), msg.Tick(7, 0.35, np.array([1.0, 2.0]), obs, 1),
        msg.Stop("goal"), msg.Exit(), msg.Hello("abc", 42, True, False),
        msg.Cmd(7, np.array([0.5, -1.0]), pid),
        msg.PlanReport(pid, plan, 0.0, 12.5, 2, plan.digest()),
        msg.Event(EventKind.REWIRE, 1.0, {"robot": 2, "new": [1, None], "latency": 0.01}),
        msg.Bye(),
        msg.PlanMsg(pid, plan.digest(), PlanId(0, 2, 2), 1.5, plan.cost(), "improve", plan),
        msg.BidBundle(2, ((1, bid), (3, msg.Bid(1, 4, pid, None, None, None)))),
        msg.Winner(1, 4, 3), msg.ObstaclesMsg(obs), msg.Failure(3, "delete"),
        msg.State(5, 1.25, pid), bid,
    ]
    return {type(b): msgpack.unpackb(msgpack.packb(b.to_body())) for b in bodies}


BASELINES = _baselines()


def _paths(x: Any, pre: tuple = ()) -> list[tuple]:
    """Every place in a plain body (the body itself excluded)."""
    kids = x.items() if isinstance(x, dict) else enumerate(x) if isinstance(x, list) else ()
    return [p for k, v in kids for p in [(*pre, k), *_paths(v, (*pre, k))]]


def _replaced(x: Any, path: tuple, new: Any) -> Any:
    if not path:
        return new
    out = dict(x) if isinstance(x, dict) else list(x)
    out[path[0]] = _replaced(x[path[0]], path[1:], new)
    return out


def test_the_baselines_are_valid() -> None:
    assert set(BASELINES) == set(TYPES)
    for tp, body in BASELINES.items():
        assert in_range(msg.read(tp, body, CTX))
        assert in_range(msg.read(tp, msgpack.packb(body), CTX))


@st.composite
def mutated_bodies(draw: st.DrawFn) -> tuple[type[msg.Body], dict[str, Any]]:
    """A valid body with one place (a field, an id's entry, a nested bid's field, ...) set to
    a value near an edge (counters at their bounds, angles past 8π, ids off the roster, NaN),
    a random tree, or removed; or with one field too many."""
    tp = draw(st.sampled_from(TYPES))
    body = BASELINES[tp]
    places = _paths(body)
    if not places or draw(st.integers(0, 9)) == 0:
        return tp, {**body, draw(st.text(max_size=5)): draw(LEAVES)}
    path = draw(st.sampled_from(places))
    new = draw(EDGE_INTS | FLOATS | st.sampled_from(ROSTER) | TREES)
    if draw(st.integers(0, 9)) == 0 and isinstance(path[-1], str):  # a field removed
        parent = _at(body, path[:-1])
        return tp, _replaced(body, path[:-1], {k: v for k, v in parent.items() if k != path[-1]})
    return tp, _replaced(body, path, new)


def _at(x: Any, path: tuple) -> Any:
    for k in path:
        x = x[k]
    return x


@FUZZ
@given(mutated_bodies())
def test_valid_bodies_with_one_random_value(case: tuple[type[msg.Body], dict]) -> None:
    tp, body = case
    read_or_drop(tp, body)
    read_or_drop(tp, msgpack.packb(body, use_bin_type=True))


EDGES = [-(2**63), -(2**53) - 1, -2, -1, 0, 1, 2, 3, 4, 5, 9, 2**31, 2**31 + 1, MAX_COUNT,
         MAX_COUNT + 1, 2**64 - 1, True, False, None, math.nan, math.inf, -math.inf, 0.0, -0.0,
         1e308, 8 * math.pi + 1e-9, -8 * math.pi - 1e-9, 0.5, "", "x", "first", "vanished",
         b"", [], {}, [0, 0, 9], [0, -1, 2], [1.0], [1.0, 2.0, 3.0], [[0, 0], [1, 1], [2, 2]]]


@pytest.mark.parametrize("tp", TYPES, ids=lambda tp: tp.__name__)
def test_every_place_at_every_edge(tp: type[msg.Body]) -> None:
    """Each place of a valid body set to each edge value, or removed: dropped or in range."""
    body = BASELINES[tp]
    for path in _paths(body):
        for new in EDGES:
            read_or_drop(tp, _replaced(body, path, new))
        if isinstance(path[-1], str):
            parent = _at(body, path[:-1])
            read_or_drop(tp, _replaced(body, path[:-1],
                                       {k: v for k, v in parent.items() if k != path[-1]}))
    for path in _paths(body)[:1]:  # (through bytes too)
        read_or_drop(tp, msgpack.packb(_replaced(body, path, math.nan)))


@FUZZ
@given(k=EDGE_INTS, phi=FLOATS | st.none(), epoch=EDGE_INTS, seq=EDGE_INTS,
       author=EDGE_INTS)
def test_states_out_of_range_are_never_accepted(k: int, phi: float | None, epoch: int,
                                                seq: int, author: int) -> None:
    body = {"k": k, "phi": phi, "plan": [epoch, seq, author]}
    want = (_ok_int(k) and (phi is None or (math.isfinite(phi) and abs(phi) <= 8 * math.pi))
            and _ok_int(epoch, 0) and _ok_int(seq, 0) and author in ROSTER)
    for data in (body, msgpack.packb(body)):
        try:
            got = msg.read(msg.State, data, CTX)
        except WireError:
            assert not want, body
        else:
            assert want and (got.k, got.phi, tuple(got.plan)) == (k, phi, (epoch, seq, author))


# ------------------------------------------------------------- the ring's headers and keys

# signed parts: of every relayed kind (and a tick), from any origin, any target, any incarnation
SIGNED = st.builds(
    lambda origin, kind, target, inc, seq: msgpack.packb(
        {"v": wire.WIRE_VERSION, "k": kind, "s": origin, "n": seq,
         "b": {"i": inc, "b": BASELINES[msg.RELAYS.get(kind, msg.Tick)],
               **({} if target is None else {"t": target})}}, use_bin_type=True),
    st.sampled_from(ROSTER) | EDGE_INTS, st.sampled_from([*sorted(msg.RELAY_KINDS), "tick"]),
    st.none() | st.sampled_from(ROSTER) | EDGE_INTS, st.just("inc") | st.text(max_size=70)
    | TREES, st.just(0) | EDGE_INTS)
HEADS = st.fixed_dictionaries({}, optional={
    "nb": TREES | st.lists(EDGE_INTS, max_size=3), "i": TREES | st.text(max_size=70),
    "b": TREES | st.just(BASELINES[msg.State]), "o": EDGE_INTS | st.sampled_from(ROSTER),
    "h": EDGE_INTS | st.sampled_from(ROSTER), "m": SIGNED | st.binary(max_size=40) | TREES,
    "g": st.none() | st.binary(max_size=70) | TREES})


@FUZZ
@given(head=HEADS | TREES, kind=st.sampled_from([ring.STATE_KIND, ring.RELAY_KIND, "x"]),
       rid=st.sampled_from(ROSTER) | EDGE_INTS, sender=EDGE_INTS | st.sampled_from(ROSTER),
       seq=EDGE_INTS)
def test_state_and_relay_headers_are_dropped_or_in_range(head: Any, kind: str, rid: int,
                                                         sender: Any, seq: Any) -> None:
    """:func:`core.wire.relay.parse_state` and ``parse_relay`` on any header (the envelope's
    bytes): WireError, or what they give is in range; ``peek_kind`` (the rate limit's look)
    never raises, names a relay kind or none, and the kind parse_relay reads."""
    payload = msgpack.packb({"v": wire.WIRE_VERSION, "k": kind, "s": sender, "n": seq,
                             "b": head}, use_bin_type=True)
    peeked = ring.peek_kind(payload, msg.RELAY_KINDS)
    assert peeked is None or peeked in msg.RELAY_KINDS
    try:
        st_ = ring.parse_state(rid, payload, 0.0, CTX)
    except WireError:
        pass
    else:
        assert st_.robot == rid == sender and kind == ring.STATE_KIND
        assert len(st_.neighbours) <= 2 and 0 < len(st_.incarnation) <= 64
        assert isinstance(st_.state, msg.State) and in_range(st_.state)
    try:
        r = ring.parse_relay(rid, payload, CTX)
    except WireError:
        return
    assert r.via == rid == sender and kind == ring.RELAY_KIND and r.origin in ROSTER
    assert peeked == (r.kind if r.kind in msg.RELAY_KINDS else None)
    assert r.seq >= 0 and 1 <= r.hops <= len(ROSTER) + 1 and r.kind in msg.RELAYS
    assert isinstance(r.msg, msg.RELAYS[r.kind]) and in_range(r.msg)
    assert 0 < len(r.kind) <= wire.MAX_KIND_LEN and 0 < len(r.incarnation) <= 64
    assert r.target is None or (r.target in ROSTER and r.target != r.origin == rid)


KEYS = RunKeys("r1")
KEY_TEXT = st.text(alphabet=st.sampled_from("0123456789/*x_-²٣０ \x00"), max_size=12)


@FUZZ
@given(tail=KEY_TEXT, head=st.sampled_from(["alive/", "robot/", "world/from/", "", "world/to/"]))
def test_key_parsers_never_raise_and_read_only_canonical_ids(tail: str, head: str) -> None:
    """A key from the network (a sample's or a token's) is this run's and names a robot by its
    canonical decimal id, or it is None: never an exception (``"²".isdigit()``), never robot
    0 read from ``00``."""
    key = f"{KEYS.prefix}/{head}{tail}"
    for got in (KEYS.parse_alive(key), KEYS.parse_robot(key)):
        if got is not None:
            assert key.split("/")[3] == str(got[0])
    rid = KEYS.parse_world_from(key)
    assert rid is None or key == KEYS.world_from(rid)


@FUZZ
@given(st.binary(max_size=80))
def test_array_extension_is_dropped_or_read(data: bytes) -> None:
    """The numpy array extension (``ndim``, dims, float64 data): WireError or an array whose
    size matches its data."""
    try:
        a = wire.unpack_array(data)
    except WireError:
        return
    assert a.dtype == np.float64 and 1 + 4 * a.ndim + 8 * a.size == len(data)
