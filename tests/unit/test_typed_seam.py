"""The typed seam between the core and its transports (issue 27): both transports build and read
the same envelopes with the same reader (:class:`core.wire.relay.RelayReader`), a relay is
checked and read once however many copies come, the core gets structs, and whatever is bad is
dropped and counted, never raised. Pure: the Zenoh node's publishers are recorders."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import msgpack
import msgspec
import numpy as np
import pytest

from agent.net import RingNode
from core.model.config import load
from core.model.geometry import circle
from core.model.trajectory import Plan
from core.team.memnet import MemNet
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.codec import DropReason, WireError
from core.wire.relay import RELAY_KIND, relay_payload, signed_part

ROOT = Path(__file__).resolve().parents[2]
SMALL = load(ROOT / "configs" / "small.toml")
ROSTER = list(range(5))
CTX = msg.Ctx(ROSTER, msg.PlanLimits.of(SMALL.shape))
PID = msg.PlanId(0, 3, 2)


class _Pub:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def put(self, payload: bytes) -> None:
        self.sent.append(payload)


def _node(me: int, seal: Any = None) -> tuple[RingNode, _Pub]:
    node = RingNode(None, run_id="r", roster=ROSTER, me=me, maintenance_s=None,  # type: ignore[arg-type]
                    ctx=CTX, seal=seal, max_bytes=msg.PLAN_MAX_BYTES)
    pub = _Pub()
    node._pubs = {"state": pub, "relay": pub, "world": pub}  # type: ignore[dict-item]
    return node, pub


def _same(a: msg.Body, b: msg.Body) -> bool:
    return type(a) is type(b) and msg.pack_body(a) == msg.pack_body(b)


def _plan() -> Plan:
    acc = np.zeros((3, 4))
    acc[0, 1], acc[2, 1] = 0.5, -0.5
    return Plan.from_controls(0.0, SMALL.shape.start, np.zeros(4), [2.0, 3.0, 2.0], acc)


def _messages() -> list[msg.Body]:
    plan = _plan()
    bid = msg.Bid(1, 4, PID, 2.5, 40.0, msg.Winner(1, 3, 2))
    return [msg.PlanMsg(PID, plan.digest(), None, 1.5, plan.cost(), "improve", plan, 7),
            msg.BidBundle(2, ((1, bid), (3, msg.Bid(1, 4, PID, None, None, None)))),
            msg.Winner(1, 4, 3), msg.ObstaclesMsg((circle(3, 1.0, 2.0, 3.0),), 4),
            msg.Failure(3, "delete"), msg.State(5, 1.25, PID),
            msg.Cmd(7, np.array([0.5, -1.0]), PID),
            msg.Tick(7, 0.35, np.array([1.0, 2.0]), None, 1),
            msg.Tick(8, 0.4, np.array([1.0, 2.0]), (circle(3, 1.0, 2.0, 3.0),), 0, (b"a" * 64,)),
            msg.Event("rewire", 1.0, {"robot": np.int64(2), "new": [1, None]})]


@pytest.mark.parametrize("body", _messages(), ids=lambda b: type(b).__name__)
def test_a_struct_goes_on_the_wire_as_its_plain_body_did(body: msg.Body) -> None:
    """What the transports encode of a struct is, byte for byte, what the codec made of its
    plain body before the seam was typed (numpy values included)."""
    assert msg.pack_body(body) == wire.encode_body(body.to_body())
    assert msg.encode(body, sender=1, seq=2) == wire.encode(body.KIND, body.to_body(), sender=1,
                                                            seq=2)


def test_the_sims_ring_and_the_zenoh_ring_speak_one_envelope() -> None:
    """A relay the in-process ring delivers is the bytes a Zenoh node reads as its message, and
    a relay of the Zenoh node is what the in-process ring's reader reads: one format, one
    reader (the sim runs core/wire/relay.py)."""
    net = MemNet(ROSTER, ctx=CTX)
    body = _messages()[0]
    net.nodes[2].relay(body)  # (a plan goes out from its author: core/wire/relay.py)
    (via, payload), = net.nodes[3].copies
    ring, _ = _node(3)
    ring._inbox._put("relay", via, payload)
    (got,) = ring.poll().relays
    (sim,) = net.nodes[3].poll().relays
    assert isinstance(got.msg, msg.PlanMsg) and _same(got.msg, sim.msg)  # (plans: by value)
    assert (got.origin, got.seq, got.hops, got.via) == (sim.origin, sim.seq, sim.hops, sim.via)
    assert got.msg.plan.digest() == body.plan.digest()
    node, pub = _node(2)
    node.relay(body)
    r = net.nodes[3].reader.read(2, pub.sent[-1])
    assert r is not None and _same(r.msg, got.msg)


def test_a_relay_is_checked_and_read_once_whichever_way_it_comes() -> None:
    """Robot 0 hears robot 2's relay from both sides (robot 1 and robot 4): the signature is
    checked once, the body read once; the second copy is not delivered again."""
    checked: list[int] = []

    class Seal:
        def check(self, origin: int, signed: bytes, sig: Any) -> None:
            checked.append(origin)

        def sign(self, signed: bytes) -> bytes:
            return b"s" * 64

    node, _ = _node(0, Seal())
    part = signed_part(2, "inc", 9, msg.WINNER, msg.Winner(1, 4, 3))
    node._inbox._put("relay", 1, relay_payload(1, 0, 2, 1, part, b"s" * 64))
    node._inbox._put("relay", 4, relay_payload(4, 0, 2, 2, part, b"s" * 64))
    res = node.poll()
    assert [(r.origin, r.hops, r.msg) for r in res.relays] == [(2, 2, msg.Winner(1, 4, 3))]
    assert checked == [2] and node.reader.reused == 1
    assert node.traffic["rx relay seen"] == 1


def test_what_is_bad_is_dropped_and_counted_never_raised_in_the_sim_too() -> None:
    """The in-process ring drops a bad relay copy, a bad state and a bad world message as a
    Zenoh node does: counted by reason, the rest delivered."""
    net = MemNet(ROSTER, ctx=CTX)
    n2 = net.nodes[2]
    good = signed_part(1, "memnet", 0, msg.FAILURE, msg.Failure(3, "delete"))
    bad = signed_part(1, "memnet", 1, msg.WINNER, {"epoch": 1, "round": -5, "winner": 3})
    n2.copies += [(1, relay_payload(1, 0, 1, 0, bad)), (1, b"\xc1"),
                  (1, relay_payload(1, 1, 1, 0, good))]
    assert [r.msg for r in n2.poll().relays] == [msg.Failure(3, "delete")]
    assert n2.drops.as_dict() == {"bad_field": 1, "malformed": 1}
    net.nodes[1].publish_state(msg.State(3, 99.0, None))  # (φ out of its range)
    assert 1 not in n2.poll().states and n2.drops["bad_body"] == 1
    assert net.nodes[0].drops["bad_body"] == 1  # (robot 1's other neighbour)
    net.to_robot(2, msg.TICK, {"k": 1, "t": 0.05, "p": [0.0, float("inf")], "obs": None}, 1)
    net.to_robot(2, msg.STOP, {"reason": "goal"}, 2)
    world = n2.poll().world
    assert [m.body for m in world] == [msg.Stop("goal")] and n2.drops["nonfinite"] == 1


def test_the_core_gets_structs_from_both_transports() -> None:
    """A state, a relay and a world message come as their structs (read once, with the
    transport's Ctx), from the in-process ring as from a Zenoh node."""
    net = MemNet(ROSTER, ctx=CTX)
    net.nodes[1].publish_state(msg.State(3, 0.5, PID))
    net.nodes[1].relay(msg.Winner(1, 4, 3))
    net.to_robot(2, msg.TICK, msg.Tick(1, 0.05, np.zeros(2), None).to_body(), 1)
    res = net.nodes[2].poll()
    assert res.states[1].state == msg.State(3, 0.5, PID)
    assert [r.msg for r in res.relays] == [msg.Winner(1, 4, 3)]
    assert [type(m.body) for m in res.world] == [msg.Tick]
    node, _ = _node(2)
    node._inbox._put("world", -1, msg.encode(msg.Tick(1, 0.05, np.zeros(2), None), sender=-1,
                                             seq=1))
    node._inbox._put("state", 1, net_state_payload(3))
    res = node.poll()
    assert [type(m.body) for m in res.world] == [msg.Tick]


def net_state_payload(seq: int) -> bytes:
    """Robot 1's state envelope, as it publishes it."""
    from core.wire.relay import state_payload

    return state_payload(1, seq, "inc1", (0, 2), msg.State(3, 0.5, PID))


def test_the_headers_refuse_what_is_not_theirs() -> None:
    """The ring's headers are structs: a key of an older format (or any other) is refused with
    a reason, as a body's is."""
    part = signed_part(1, "inc", 0, msg.FAILURE, msg.Failure(3, "delete"))
    for head, reason in (({"o": 1, "h": 0, "m": part, "q": 0}, DropReason.BAD_BODY),
                         ({"o": 1, "h": 0, "m": part, "g": "sig"}, DropReason.BAD_FIELD)):
        with pytest.raises(WireError) as err:
            _node(0)[0].reader.read(1, wire.encode(RELAY_KIND, head, sender=1, seq=0))
        assert err.value.reason == reason
    plain = msgpack.unpackb(part)
    assert plain == {"v": 1, "k": "failure", "s": 1, "n": 0,
                     "b": {"i": "inc", "b": msgspec.to_builtins(msg.Failure(3, "delete"))}}
