"""Relay signatures (issue 18 item 2), pure: the seal (:mod:`runtime.signing`), the keys the
credentials make, and a ring node's check before it delivers or forwards (no Zenoh: the node's
publisher is a recorder, its samples are put straight into its inbox)."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

import pytest

from agent.inbox import Bucket, Inbox, Rate, sender_rates
from agent.net import RingNode
from core.model.geometry import circle, polygon
from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.codec import DropCounter, DropReason, WireError
from core.wire.relay import RELAY_KIND, parse_relay, relay_body, signed_part
from core.wire.relay import peek_kind as ring_peek  # (the bucket a relay goes to)
from runtime.attestation import Attestations
from runtime.credentials import make_credentials, remove_private_keys
from runtime.signing import RelaySeal, load_signers, load_signing_key, load_world_key

ROSTER = (0, 1, 2, 3, 4)
RUN = "r-sign"
CTX = msg.Ctx(ROSTER)


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("cred")
    ids = make_credentials(d, ["world", *(f"robot{r}" for r in ROSTER)])
    return {"dir": d, "ids": ids, "signers": load_signers(d / "signers.json"),
            "seal": {r: RelaySeal(RUN, load_signers(d / "signers.json"),
                                  load_signing_key(ids[f"robot{r}"].sign_key or ""))
                     for r in ROSTER},
            "world": Attestations(RUN, None, load_signing_key(ids["world"].sign_key or "")),
            "world_key": load_world_key(d / "signers.json")}


def _relay(seal: RelaySeal | None, origin: int, inc: str = "inc", seq: int = 0,
           kind: str = msg.WINNER, body: dict[str, Any] | None = None, hops: int = 0,
           sender: int | None = None) -> bytes:
    body = {"epoch": 1, "round": 0, "winner": 3} if body is None else body
    signed = signed_part(origin, inc, seq, kind, body)
    sig = None if seal is None else seal.sign(signed)
    return wire.encode(RELAY_KIND, relay_body(origin, hops, signed, sig),
                       sender=origin if sender is None else sender, seq=7)


def _reason(seal: RelaySeal, payload: bytes, via: int) -> DropReason | None:
    try:
        parse_relay(via, payload, CTX, check=seal.check)
    except WireError as err:
        return err.reason
    return None


def test_the_credentials_make_one_private_signing_key_per_robot(keys: dict[str, Any]) -> None:
    d: Path = keys["dir"]
    assert sorted(keys["signers"]) == list(ROSTER)
    world = keys["ids"]["world"]  # the world relays nothing: its key attests sightings only
    assert world.signers is None and stat.S_IMODE(os.stat(world.sign_key).st_mode) == 0o600
    for r in ROSTER:
        ident = keys["ids"][f"robot{r}"]
        assert stat.S_IMODE(os.stat(ident.sign_key).st_mode) == 0o600
        assert keys["seal"][r].matches(r) and not keys["seal"][r].matches((r + 1) % 5)
    pub = json.loads((d / "signers.json").read_text())
    assert set(pub) == {"world", *(f"robot{r}" for r in ROSTER)}
    assert all(len(v) == 64 for v in pub.values())


def test_a_signed_relay_checks_everywhere_and_each_forgery_has_its_reason(
        keys: dict[str, Any]) -> None:
    seal = keys["seal"]
    good = _relay(seal[2], 2)
    assert _reason(seal[0], good, via=2) is None
    # forwarded by robot 3 with another hop count: the signature still holds
    r = parse_relay(2, good, CTX, check=seal[3].check)
    fwd = wire.encode(RELAY_KIND, relay_body(r.origin, r.hops, r.signed, r.signature),
                      sender=3, seq=1)
    assert _reason(seal[4], fwd, via=3) is None
    # robot 1 forging robot 2's relay: signed with its own key (a swapped origin)
    assert _reason(seal[0], _relay(seal[1], 2, sender=1), via=1) == DropReason.BAD_SIGNATURE
    # a missing signature, or one of the wrong length
    assert _reason(seal[0], _relay(None, 2), via=2) == DropReason.NO_SIGNATURE
    short = wire.encode(RELAY_KIND, relay_body(2, 0, r.signed, b"x" * 10), sender=2, seq=0)
    assert _reason(seal[0], short, via=2) == DropReason.NO_SIGNATURE


def test_a_changed_body_origin_or_incarnation_breaks_the_signature(keys: dict[str, Any]) -> None:
    seal = keys["seal"]
    body = {"epoch": 1, "round": 0, "winner": 3}
    signed = signed_part(2, "inc", 5, msg.WINNER, body)
    sig = seal[2].sign(signed)

    def forged(part: bytes, origin: int = 2) -> DropReason | None:
        payload = wire.encode(RELAY_KIND, relay_body(origin, 1, part, sig), sender=1, seq=0)
        return _reason(seal[0], payload, via=1)

    assert forged(signed) is None  # (the genuine one, forwarded by robot 1)
    tampered = signed_part(2, "inc", 5, msg.WINNER, {**body, "winner": 1})
    assert forged(tampered) == DropReason.BAD_SIGNATURE
    # replayed under another incarnation (robot 2 restarted: its seqs start over)
    assert forged(signed_part(2, "other", 5, msg.WINNER, body)) == DropReason.BAD_SIGNATURE
    assert forged(signed_part(2, "inc", 6, msg.WINNER, body)) == DropReason.BAD_SIGNATURE
    assert forged(signed, origin=3) == DropReason.BAD_SIGNATURE  # another origin claimed
    # the same bytes in another run
    other_run = RelaySeal("another-run", keys["signers"])
    with pytest.raises(WireError) as err:
        other_run.check(2, signed, sig)
    assert err.value.reason == DropReason.BAD_SIGNATURE
    # an origin without a key
    with pytest.raises(WireError) as err:
        RelaySeal(RUN, {}).check(2, signed, sig)
    assert err.value.reason == DropReason.UNKNOWN_SIGNER


def test_the_private_signing_keys_go_with_the_tls_keys(tmp_path: Path) -> None:
    make_credentials(tmp_path, ["robot0", "robot1"])
    remove_private_keys(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "ca.pem", "robot0.pem", "robot1.pem", "signers.json"]


# ------------------------------------------------------------------- the node, before forwarding


class _Recorder:
    def __init__(self) -> None:
        self.put_payloads: list[bytes] = []

    def put(self, payload: bytes) -> None:
        self.put_payloads.append(payload)


def _node(me: int, seal: RelaySeal | None, ctx: msg.Ctx | None) -> tuple[RingNode, _Recorder]:
    node = RingNode(None, run_id=RUN, roster=ROSTER, me=me, maintenance_s=None,  # type: ignore[arg-type]
                    seal=seal, ctx=ctx)
    pub = _Recorder()
    node._pubs = {"relay": pub}  # type: ignore[dict-item]
    return node, pub


def test_a_forged_or_invalid_relay_stops_at_the_first_honest_robot(
        keys: dict[str, Any], caplog: pytest.LogCaptureFixture) -> None:
    """Robot 0 hears from robot 1: the genuine relay is delivered and forwarded; a forged one
    (robot 1 signing as robot 2), an unsigned one and one whose body is no winner are
    dropped, counted by reason and never forwarded."""
    seal = keys["seal"]
    node, pub = _node(0, seal[0], msg.Ctx(ROSTER))
    bad_body = {"epoch": 1, "round": -5, "winner": 3}
    for payload in (_relay(seal[1], 2, sender=1), _relay(None, 1), _relay(seal[1], 1, seq=1,
                                                                          body=bad_body),
                    _relay(seal[1], 1, seq=2)):
        node._inbox._put("relay", 1, payload)
    res = node.poll()
    assert [(r.origin, r.seq) for r in res.relays] == [(1, 2)]
    assert node.drops.as_dict() == {"bad_signature": 1, "no_signature": 1, "bad_field": 1}
    assert len(pub.put_payloads) == 1  # only the genuine one went on
    node._inbox._put("relay", 1, _relay(seal[1], 2, seq=9, sender=1))  # again: counted only
    node.poll()
    assert node.drops["bad_signature"] == 2
    assert len([r for r in caplog.records if "dropped a relay from robot 1" in r.message]) == 3
    fwd = parse_relay(0, pub.put_payloads[0], CTX, check=seal[4].check)
    assert (fwd.origin, fwd.seq, fwd.hops) == (1, 2, 2)  # (the 2nd publication)


def test_an_unsigned_run_neither_signs_nor_checks() -> None:
    node, pub = _node(0, None, None)
    node._inbox._put("relay", 1, _relay(None, 1))
    assert [r.kind for r in node.poll().relays] == [msg.WINNER]
    node.relay(msg.Failure(3, "delete"))
    out = wire.decode(pub.put_payloads[-1])
    assert "g" not in out.body


# ------------------------------------------------------------------- queues and rate limits


def test_rates_follow_from_the_scenario() -> None:
    small = sender_rates(robots=5, dt=0.05, round_s=1.0, republish_s=0.03)
    big = sender_rates(robots=15, dt=0.05, round_s=1.0, republish_s=0.03)
    assert big["relay"].burst > small["relay"].burst  # more robots, more relays a round
    slow = sender_rates(robots=5, dt=0.05, round_s=4.0, republish_s=0.03)
    assert slow["relay"].per_tick < small["relay"].per_tick  # longer rounds, fewer per tick
    assert small["state"].per_tick >= 1  # a state a tick always gets through


def test_a_flood_from_one_sender_takes_neither_the_ticks_nor_others_states() -> None:
    t = [0.0]
    drops = DropCounter()
    rates = {"relay": Rate(per_s=10.0, per_tick=2.0, burst=20.0),
             "state": Rate(per_s=10.0, per_tick=1.0, burst=5.0)}
    inbox = Inbox(max_queue=100, drops=drops, clock=lambda: t[0], rates=rates)
    for i in range(10_000):
        inbox._put("relay", 1, b"junk%d" % i)
    inbox._put("world", -1, b"tick")
    inbox._put("state", 2, b"state of 2")
    taken = list(inbox.take(0.0, 1000))
    assert [x[2] for x in taken if x[0] != "relay"] == [b"tick", b"state of 2"]
    assert len([x for x in taken if x[0] == "relay"]) == 20  # the burst, no more
    assert inbox.class_drops == {"relay rate_limited": 9_980}
    assert drops.as_dict() == {"rate_limited": 9_980}
    for _ in range(2):  # two ticks (three world messages) later robot 1 may say a little more
        inbox._put("world", -1, b"tick")
    for _ in range(10):
        inbox._put("relay", 1, b"more")
    assert sum(1 for x in inbox.take(0.0, 100) if x[0] == "relay") == 6


def test_a_flood_of_one_kind_costs_the_flooder_none_of_its_other_kinds() -> None:
    """Robot 1 floods plan relays: its bids bundle of that moment still gets through (the
    relay buckets are per relayed kind, read from the headers); junk that names no relay
    kind shares one bucket of its own."""
    drops = DropCounter()
    kinds = frozenset(msg.RELAY_KINDS)
    inbox = Inbox(max_queue=100, drops=drops, clock=lambda: 0.0,
                  rates={"relay": Rate(per_s=0.0, per_tick=0.0, burst=20.0)},
                  bucket_of={"relay": lambda data: ring_peek(data, kinds)})

    def relay(kind: str, i: int) -> bytes:
        signed = signed_part(1, "inc", i, kind, {"junk": i}, None)
        return wire.encode(RELAY_KIND, relay_body(1, 0, signed), sender=1, seq=i)

    for i in range(1000):
        inbox._put("relay", 1, relay(msg.PLAN, i))
    for i in range(1000):
        inbox._put("relay", 1, b"junk%d" % i)
    inbox._put("relay", 1, relay(msg.BIDS, 5000))
    taken = [x[2] for x in inbox.take(0.0, 1000)]
    assert len(taken) == 20 + 20 + 1 and taken[-1] == relay(msg.BIDS, 5000)
    assert drops.as_dict() == {"rate_limited": 2 * 980}


def test_each_class_has_its_own_bounded_queue_and_order_is_kept() -> None:
    t = [0.0]

    def clock() -> float:
        t[0] += 1.0
        return t[0]

    inbox = Inbox(max_queue=3, drops=DropCounter(), clock=clock)
    for i in range(5):
        inbox._put("relay", 1, i)
    inbox._put("world", -1, "tick")
    assert inbox.class_drops == {"relay queue_full": 2}
    assert [x[2] for x in inbox.take(0.0, 10)] == [0, 1, 2, "tick"]


def test_a_bucket_refills_by_time_and_by_ticks() -> None:
    b = Bucket(Rate(per_s=1.0, per_tick=0.5, burst=2.0), now=0.0, ticks=0)
    assert [b.take(0.0, 0) for _ in range(3)] == [True, True, False]
    assert b.take(1.0, 0) and not b.take(1.0, 0)
    assert b.take(1.0, 2) and not b.take(1.0, 2)


def test_hand_started_robots_take_their_keys_as_flags(tmp_path: Path) -> None:
    """``python -m runtime.credentials`` makes a robot's signing key and collects the public
    keys; a robot with TLS files and no signing key is refused naming the flag."""
    from types import SimpleNamespace

    from runtime.credentials import main
    from runtime.flags import OptionError
    from runtime.signing import seal_for

    signers = tmp_path / "signers.json"
    assert main([str(tmp_path / "a"), "--name", "robot0", "--signers", str(signers)]) == 0
    assert main([str(tmp_path / "b"), "--name", "robot1", "--signers", str(signers),
                 "--ca-cert", str(tmp_path / "a" / "ca.pem"),
                 "--ca-key", str(tmp_path / "a" / "ca.key")]) == 0
    assert sorted(load_signers(signers)) == [0, 1]

    def st(**kw: Any) -> SimpleNamespace:
        base = {"id": 1, "run_id": RUN, "tls_ca": "ca.pem", "unsigned": False,
                "sign_key": str(tmp_path / "b" / "robot1.sign.key"), "signers": str(signers)}
        return SimpleNamespace(**{**base, **kw})

    assert seal_for(st()) is not None
    assert seal_for(st(tls_ca=None, sign_key=None, signers=None)) is None  # a plain run
    assert seal_for(st(unsigned=True)) is None  # the bench's
    for bad, flag in ((st(sign_key=None), "--sign-key"), (st(signers=None), "--signers"),
                      (st(id=0), "--sign-key"), (st(signers=str(tmp_path / "none")), "--signers"),
                      (st(sign_key=str(signers)), "--sign-key")):
        with pytest.raises(OptionError) as err:
            seal_for(bad)
        assert err.value.flag == flag, (bad, err.value)


# ------------------------------------------------------------------ sightings attested by the world

WALL = polygon(7, [[10.0, 0.0], [12.0, 0.0], [12.0, 5.0]], known=False)
ROCK = circle(8, 30.0, 4.0, 1.5, known=False)


def test_only_the_worlds_attestation_of_exactly_that_obstacle_in_this_run_checks(
        keys: dict[str, Any]) -> None:
    world, robot = keys["world"], Attestations(RUN, keys["world_key"])
    att = world.sign([WALL, ROCK])
    assert world.sign([ROCK]) == att[1:]  # (signed once per obstacle)
    assert robot.valid(WALL, att[0]) and robot.valid(ROCK, att[1])
    grown = circle(8, 30.0, 4.0, 3.0)  # a tampered circle under the real one's attestation
    moved = circle(8, 45.0, 20.0, 1.5)  # a real obstacle's attestation replayed elsewhere
    assert not robot.valid(grown, att[1]) and not robot.valid(moved, att[1])
    assert not robot.valid(circle(9, 30.0, 4.0, 1.5), att[1])  # another id
    assert not robot.valid(ROCK, att[0]) and not robot.valid(ROCK, b"") and not robot.valid(
        ROCK, None)
    assert not Attestations("another-run", keys["world_key"]).valid(ROCK, att[1])
    robot1 = Attestations(RUN, keys["world_key"], None)  # a robot's own key is not the world's
    assert not robot1.valid(ROCK, keys["seal"][1].sign(b"x"))
    for obs, atts in (([ROCK], []), ([ROCK, WALL], [att[1], att[1]]), ([moved], [att[1]])):
        with pytest.raises(WireError) as err:
            robot.check(1, obs, atts)
        assert err.value.reason == DropReason.BAD_ATTESTATION
    robot.check(1, [WALL, ROCK], list(att))


def test_an_unattested_o_new_stops_at_the_first_honest_robot(keys: dict[str, Any]) -> None:
    """Robot 1's shell keeps what the world's tick attests and adds it to its O_new; robot 0
    delivers and forwards that one, drops robot 1's O_new of an obstacle the world never
    showed (``bad_attestation``), counted, not forwarded; the core's body stays as it was."""
    seal, world = keys["seal"], keys["world"]
    n1, pub1 = _node(1, seal[1], msg.Ctx(ROSTER))
    n1.attest = Attestations(RUN, keys["world_key"])
    tick = msg.Tick(3, 0.3, [0.0, 0.0], (ROCK,), 0, world.sign([ROCK])).to_body()
    n1._inbox._put("world", 1, wire.encode(msg.TICK, tick, sender=msg.WORLD, seq=3))
    assert len(n1.poll().world) == 1
    fake = circle(99, 45.0, 22.0, 3.0)
    for o in (ROCK, fake):
        n1.relay(msg.ObstaclesMsg((o,), 3))
    n0, pub0 = _node(0, seal[0], msg.Ctx(ROSTER))
    n0.attest = Attestations(RUN, keys["world_key"])
    for p in pub1.put_payloads:
        n0._inbox._put("relay", 1, p)
    res = n0.poll()
    assert [r.msg.obs[0].id for r in res.relays] == [ROCK.id]
    assert n0.drops.as_dict() == {"bad_attestation": 1}
    assert len(pub0.put_payloads) == 1  # the attested one went on, the fake did not
