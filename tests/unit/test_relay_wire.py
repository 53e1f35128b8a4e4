"""Unit tests of core.wire.relay: the ring's state and relay envelopes (pure, no Zenoh)."""

from __future__ import annotations

from typing import Any

import msgpack
import pytest

from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.codec import DropReason, WireError
from core.wire.fields import Ctx
from core.wire.relay import (
    RELAY_KIND,
    STATE_KIND,
    RelayReader,
    forward_payload,
    parse_relay,
    parse_state,
    relay_body,
    relay_payload,
    signed_part,
    state_body,
    state_payload,
)

ROSTER = (0, 1, 2, 3, 4)
CTX = Ctx(ROSTER)
WIN = {"epoch": 1, "round": 0, "winner": 3}  # a relayed message the tests read: a winner


def sent(kind: str, body: dict[str, Any], sender: int = 1, seq: int = 3) -> bytes:
    """The envelope of ``body``, as the receiver gets it."""
    return wire.encode(kind, body, sender=sender, seq=seq)


def test_state_round_trip_lists_each_neighbour_once() -> None:
    body = state_body("inc1", (2, 2), {"k": 4})
    assert body == {"nb": [2], "i": "inc1", "b": {"k": 4}}
    assert state_body("inc1", (None, None), {})["nb"] == []
    state = {"k": 4, "phi": 1.5, "plan": [0, 2, 3]}
    st = parse_state(1, sent(STATE_KIND, state_body("inc1", (0, 2), state)), 7.0, CTX)
    assert (st.robot, st.incarnation, st.seq, st.state, st.neighbours, st.received) == (
        1, "inc1", 3, msg.State(4, 1.5, msg.PlanId(0, 2, 3)), (0, 2), 7.0)


def test_the_typed_envelopes_write_the_bytes_of_the_plain_maps() -> None:
    """The headers are structs now; their bytes are those of the maps of wire version 1, so
    every sender (a typed one, a test's or an attacker's plain maps) speaks one format."""
    st = msg.State(4, 1.5, msg.PlanId(0, 2, 3))
    plain = {"v": 1, "k": "state", "s": 1, "n": 3,
             "b": {"nb": [0, 2], "i": "inc1", "b": {"k": 4, "phi": 1.5, "plan": [0, 2, 3]}}}
    assert state_payload(1, 3, "inc1", (0, 2, None, 0), st) == msgpack.packb(plain)
    w = msg.Winner(1, 0, 3)
    part = signed_part(1, "inc", 5, w.KIND, w, 2)
    assert part == msgpack.packb({"v": 1, "k": "winner", "s": 1, "n": 5,
                                  "b": {"i": "inc", "b": WIN, "t": 2}})
    assert part == signed_part(1, "inc", 5, w.KIND, WIN, 2)  # (a struct or its plain map)
    for sig in (None, b"s" * 64):
        assert relay_payload(1, 9, 1, 0, part, sig) == sent(RELAY_KIND, relay_body(
            1, 0, part, sig), seq=9)


@pytest.mark.parametrize(("body", "reason"), [
    ({"nb": "x", "i": "a", "b": {}}, DropReason.BAD_BODY),
    ({"nb": [0, 1, 2], "i": "a", "b": {}}, DropReason.BAD_BODY),
    ({"nb": [True], "i": "a", "b": {}}, DropReason.BAD_FIELD),  # (an int field, a bool)
    ({"nb": [], "i": "a", "b": [1]}, DropReason.BAD_BODY),
    ({"nb": [], "i": "", "b": {}}, DropReason.BAD_FIELD),
    ({"nb": [], "i": "a" * 65, "b": {}}, DropReason.BAD_FIELD),
    ({"nb": [], "b": {}}, DropReason.BAD_BODY),
    ({"nb": [], "i": "a", "b": {"k": 1, "phi": 0.0, "plan": None}, "x": 1}, DropReason.BAD_BODY),
    ({"nb": [], "i": "a", "b": {"k": 1, "phi": 99.0, "plan": None}}, DropReason.BAD_BODY),
    ({"nb": [], "i": "a", "b": {"k": 1, "phi": 0.0, "plan": [0, 0, 9]}}, DropReason.BAD_BODY),
])
def test_bad_states_are_refused_with_a_reason(body: dict[str, Any], reason: DropReason) -> None:
    """The header and the state itself (an unknown key, φ out of range, a plan of a robot
    not on the roster)."""
    with pytest.raises(WireError) as err:
        parse_state(1, sent(STATE_KIND, body), 0.0, CTX)
    assert err.value.reason == reason


def test_a_state_or_relay_on_another_robots_key_or_of_another_kind_is_refused() -> None:
    good_state = sent(STATE_KIND, state_body("a", (0,), {"k": 1, "phi": 0.0, "plan": None}),
                      sender=3)
    with pytest.raises(WireError) as err:
        parse_state(1, good_state, 0.0, CTX)
    assert err.value.reason == DropReason.WRONG_SENDER
    with pytest.raises(WireError) as err:
        parse_relay(3, good_state, CTX)
    assert err.value.reason == DropReason.UNKNOWN_KIND


def relay(origin: int, inc: str, seq: int, kind: str, body: Any, target: int | None = None,
          hops: int = 0) -> dict[str, Any]:
    """An unsigned relay envelope body."""
    return relay_body(origin, hops, signed_part(origin, inc, seq, kind, body, target))


def test_relay_round_trip_counts_the_hop_that_brought_it() -> None:
    r = parse_relay(1, sent(RELAY_KIND, relay(1, "inc", 5, msg.WINNER, WIN)), CTX)
    assert (r.origin, r.incarnation, r.seq, r.hops, r.kind, r.msg, r.via, r.target) == (
        1, "inc", 5, 1, msg.WINNER, msg.Winner(1, 0, 3), 1, None)
    fwd = forward_payload(r, 2, 8)
    assert fwd == sent(RELAY_KIND, {"o": 1, "h": 1, "m": r.signed}, sender=2, seq=8)  # the
    again = parse_relay(2, fwd, CTX)  # signed part as it came, byte for byte
    assert (again.origin, again.hops, again.via, again.target) == (1, 2, 2, None)
    assert again.signed == r.signed and again.msg == r.msg


def test_a_told_relay_names_its_target_and_only_the_target_reads_it() -> None:
    payload = sent(RELAY_KIND, relay(1, "inc", 0, msg.WINNER, WIN, 2))
    told = parse_relay(1, payload, CTX)
    assert told.target == 2 and told.msg == msg.Winner(1, 0, 3)
    assert RelayReader(ROSTER, 2, CTX).read(1, payload) == told
    seen: list[int] = []
    other = RelayReader(ROSTER, 0, CTX, check=lambda o, s, g: seen.append(o))
    assert other.read(1, payload) is None and seen == []  # (neither checked nor read)


def test_a_relay_is_checked_and_read_once_whichever_way_its_copies_come() -> None:
    """The other way round's copy of a relay read already (the same signed part and
    signature) is neither checked nor read again: the message read then, with its own hops
    and neighbour; a copy whose signature differs is checked again."""
    checked: list[int] = []
    reader = RelayReader(ROSTER, 0, CTX, check=lambda o, s, g: checked.append(o))
    part = signed_part(2, "inc", 7, msg.WINNER, WIN)
    first = reader.read(1, relay_payload(1, 0, 2, 1, part))
    second = reader.read(4, relay_payload(4, 0, 2, 2, part))
    assert first is not None and second is not None
    assert (first.hops, first.via, second.hops, second.via) == (2, 1, 3, 4)
    assert second.msg is first.msg and checked == [2] and reader.reused == 1
    reader.read(4, relay_payload(4, 1, 2, 2, part, b"g" * 64))  # another signature
    assert checked == [2, 2]
    with pytest.raises(WireError) as err:  # the same bytes claimed as another origin's
        reader.read(3, relay_payload(3, 0, 3, 0, part))
    assert err.value.reason == DropReason.BAD_BODY


def test_the_signature_check_sees_the_exact_signed_bytes_before_they_are_read() -> None:
    seen: list[tuple[int, bytes, Any]] = []
    body = relay_body(1, 0, signed_part(1, "inc", 0, msg.WINNER, WIN), b"s" * 64)
    read: list[Any] = []

    def check(origin: int, signed: bytes, sig: Any) -> None:
        seen.append((origin, signed, sig))
        raise WireError(DropReason.BAD_SIGNATURE)

    reader = RelayReader(ROSTER, 0, CTX, check=check, vet=lambda o, b: read.append(b))
    with pytest.raises(WireError) as err:
        reader.read(1, sent(RELAY_KIND, body))
    assert err.value.reason == DropReason.BAD_SIGNATURE
    assert seen == [(1, body["m"], b"s" * 64)] and read == []


def _signed(origin: int = 1, inc: str = "x", seq: int = 0, kind: str = msg.WINNER,
            body: Any = None, target: int | None = None, sender: int | None = None) -> bytes:
    return wire.encode(kind, {"i": inc, "b": WIN if body is None else body,
                              **({} if target is None else {"t": target})},
                       sender=origin if sender is None else sender, seq=seq)


@pytest.mark.parametrize(("body", "reason"), [
    ({"o": 1}, DropReason.BAD_BODY),
    ({"o": 1, "h": 99, "m": _signed()}, DropReason.BAD_FIELD),
    ({"o": 42, "h": 0, "m": _signed()}, DropReason.BAD_BODY),
    ({"o": 1, "h": 0, "m": "not bytes"}, DropReason.BAD_FIELD),  # (a bytes field, a str)
    ({"o": 1, "h": 0, "m": b"\xc1"}, DropReason.MALFORMED),
    ({"o": 1, "h": 0, "m": _signed(), "x": 1}, DropReason.BAD_BODY),  # (an unknown key)
    ({"o": 1, "h": 0, "m": _signed(sender=2)}, DropReason.BAD_BODY),
    ({"o": 1, "h": 0, "m": _signed(body=[1])}, DropReason.BAD_BODY),
    ({"o": 1, "h": 0, "m": _signed(body={"epoch": 1, "round": -5, "winner": 3})},
     DropReason.BAD_FIELD),
    ({"o": 1, "h": 0, "m": _signed(kind="tick")}, DropReason.UNKNOWN_KIND),
    ({"o": 1, "h": 0, "m": _signed(inc="")}, DropReason.BAD_FIELD),
    ({"o": 1, "h": 0, "m": _signed(target=1)}, DropReason.BAD_BODY),
    ({"o": 1, "h": 0, "m": _signed(target=9)}, DropReason.BAD_BODY),
    ({"o": 1, "h": 0, "m": _signed(target="2")}, DropReason.BAD_FIELD),
    ({"o": 0, "h": 1, "m": _signed(origin=0, target=2)}, DropReason.BAD_BODY),
])
def test_bad_relays_are_refused_with_a_reason(body: dict[str, Any], reason: DropReason) -> None:
    """Among them: a signed part of another origin, a body that is not its kind's message (or
    a kind no relay is), a target that is the origin, not on the roster, not an int, or set on
    a relay that the origin did not send itself (a told message is never forwarded)."""
    with pytest.raises(WireError) as err:
        parse_relay(1, sent(RELAY_KIND, body), CTX)
    assert err.value.reason == reason


def test_a_relay_of_a_bad_kind_is_refused_when_made() -> None:
    for kind in ("", "k" * (wire.MAX_KIND_LEN + 1)):
        with pytest.raises(WireError):
            signed_part(0, "inc", 0, kind, {})
