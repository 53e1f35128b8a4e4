"""Unit tests of core.wire.relay: the ring's state and relay envelopes (pure, no Zenoh)."""

from __future__ import annotations

from typing import Any

import pytest

from core.wire import codec as wire
from core.wire.codec import DropReason, WireError
from core.wire.relay import (
    RELAY_KIND,
    STATE_KIND,
    forward_body,
    parse_relay,
    parse_state,
    relay_body,
    signed_part,
    state_body,
)

ROSTER = (0, 1, 2, 3, 4)


def sent(kind: str, body: dict[str, Any], sender: int = 1, seq: int = 3) -> wire.Message:
    """``body`` as the receiver decodes it."""
    return wire.decode(wire.encode(kind, body, sender=sender, seq=seq))


def test_state_round_trip_lists_each_neighbour_once() -> None:
    body = state_body("inc1", (2, 2), {"x": 1.5})
    assert body == {"nb": [2], "i": "inc1", "b": {"x": 1.5}}
    assert state_body("inc1", (None, None), {})["nb"] == []
    st = parse_state(1, sent(STATE_KIND, state_body("inc1", (0, 2), {"x": 1.5})), 7.0)
    assert (st.robot, st.incarnation, st.seq, st.body, st.neighbours, st.received) == (
        1, "inc1", 3, {"x": 1.5}, (0, 2), 7.0)


@pytest.mark.parametrize(("body", "reason"), [
    ({"nb": "x", "i": "a", "b": {}}, DropReason.BAD_BODY),
    ({"nb": [0, 1, 2], "i": "a", "b": {}}, DropReason.BAD_BODY),
    ({"nb": [True], "i": "a", "b": {}}, DropReason.BAD_BODY),
    ({"nb": [], "i": "a", "b": [1]}, DropReason.BAD_BODY),
    ({"nb": [], "i": "", "b": {}}, DropReason.BAD_FIELD),
    ({"nb": [], "i": "a" * 65, "b": {}}, DropReason.BAD_FIELD),
    ({"nb": [], "b": {}}, DropReason.BAD_BODY),
])
def test_bad_states_are_refused_with_a_reason(body: dict[str, Any], reason: DropReason) -> None:
    with pytest.raises(WireError) as err:
        parse_state(1, sent(STATE_KIND, body), 0.0)
    assert err.value.reason == reason


def test_a_state_or_relay_on_another_robots_key_or_of_another_kind_is_refused() -> None:
    good_state = sent(STATE_KIND, state_body("a", (0,), {}), sender=3)
    with pytest.raises(WireError) as err:
        parse_state(1, good_state, 0.0)
    assert err.value.reason == DropReason.WRONG_SENDER
    with pytest.raises(WireError) as err:
        parse_relay(3, good_state, ROSTER)
    assert err.value.reason == DropReason.UNKNOWN_KIND


def relay(origin: int, inc: str, seq: int, kind: str, body: Any, target: int | None = None,
          hops: int = 0) -> dict[str, Any]:
    """An unsigned relay envelope body."""
    return relay_body(origin, hops, signed_part(origin, inc, seq, kind, body, target))


def test_relay_round_trip_counts_the_hop_that_brought_it() -> None:
    r = parse_relay(1, sent(RELAY_KIND, relay(1, "inc", 5, "bid", {"c": 2.0})), ROSTER)
    assert (r.origin, r.incarnation, r.seq, r.hops, r.kind, r.body, r.via, r.target) == (
        1, "inc", 5, 1, "bid", {"c": 2.0}, 1, None)
    fwd = forward_body(r)
    assert fwd == {"o": 1, "h": 1, "m": r.signed}  # the signed part as it came, byte for byte
    again = parse_relay(2, sent(RELAY_KIND, fwd, sender=2), ROSTER)
    assert (again.origin, again.hops, again.via, again.target) == (1, 2, 2, None)
    assert again.signed == r.signed


def test_a_told_relay_names_its_target() -> None:
    told = parse_relay(1, sent(RELAY_KIND, relay(1, "inc", 0, "w", {}, 2)), ROSTER)
    assert told.target == 2


def test_the_signature_check_sees_the_exact_signed_bytes_before_they_are_read() -> None:
    seen: list[tuple[int, bytes, Any]] = []
    body = relay_body(1, 0, signed_part(1, "inc", 0, "w", {}), b"s" * 64)

    def check(origin: int, signed: bytes, sig: Any) -> None:
        seen.append((origin, signed, sig))
        raise WireError(DropReason.BAD_SIGNATURE)

    with pytest.raises(WireError) as err:
        parse_relay(1, sent(RELAY_KIND, body), ROSTER, check=check)
    assert err.value.reason == DropReason.BAD_SIGNATURE
    assert seen == [(1, body["m"], b"s" * 64)]


def _signed(origin: int = 1, inc: str = "x", seq: int = 0, kind: str = "t", body: Any = None,
            target: int | None = None, sender: int | None = None) -> bytes:
    return wire.encode(kind, {"i": inc, "b": {} if body is None else body,
                              **({} if target is None else {"t": target})},
                       sender=origin if sender is None else sender, seq=seq)


@pytest.mark.parametrize(("body", "reason"), [
    ({"o": 1}, DropReason.BAD_BODY),
    ({"o": 1, "h": 99, "m": _signed()}, DropReason.BAD_FIELD),
    ({"o": 42, "h": 0, "m": _signed()}, DropReason.BAD_BODY),
    ({"o": 1, "h": 0, "m": "not bytes"}, DropReason.BAD_BODY),
    ({"o": 1, "h": 0, "m": b"\xc1"}, DropReason.MALFORMED),
    ({"o": 1, "h": 0, "m": _signed(sender=2)}, DropReason.BAD_BODY),
    ({"o": 1, "h": 0, "m": _signed(body=[1])}, DropReason.BAD_BODY),
    ({"o": 1, "h": 0, "m": _signed(inc="")}, DropReason.BAD_FIELD),
    ({"o": 1, "h": 0, "m": _signed(target=1)}, DropReason.BAD_BODY),
    ({"o": 1, "h": 0, "m": _signed(target=9)}, DropReason.BAD_BODY),
    ({"o": 1, "h": 0, "m": _signed(target="2")}, DropReason.BAD_BODY),
    ({"o": 0, "h": 1, "m": _signed(origin=0, target=2)}, DropReason.BAD_BODY),
])
def test_bad_relays_are_refused_with_a_reason(body: dict[str, Any], reason: DropReason) -> None:
    """Among them: a signed part of another origin, a target that is the origin, not on the
    roster, not an int, or set on a relay that the origin did not send itself (a told message
    is never forwarded)."""
    with pytest.raises(WireError) as err:
        parse_relay(1, sent(RELAY_KIND, body), ROSTER)
    assert err.value.reason == reason


def test_a_relay_of_a_bad_kind_is_refused_when_made() -> None:
    for kind in ("", "k" * (wire.MAX_KIND_LEN + 1)):
        with pytest.raises(WireError):
            signed_part(0, "inc", 0, kind, {})
