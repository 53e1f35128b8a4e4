"""Unit tests of core.wire.relay: the ring's state and relay envelopes (pure, no Zenoh)."""

from __future__ import annotations

from typing import Any

import pytest

from core.wire import codec as wire
from core.wire.codec import DropReason, WireError
from core.wire.relay import (
    RELAY_KIND,
    STATE_KIND,
    RelayMessage,
    forward_body,
    parse_relay,
    parse_state,
    relay_body,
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


def test_relay_round_trip_counts_the_hop_that_brought_it() -> None:
    r = parse_relay(1, sent(RELAY_KIND, relay_body(1, "inc", 5, 0, "bid", {"c": 2.0})), ROSTER)
    assert r == RelayMessage(1, "inc", 5, 1, "bid", {"c": 2.0}, 1, None)
    fwd = forward_body(r)
    assert fwd == {"o": 1, "i": "inc", "q": 5, "h": 1, "k": "bid", "b": {"c": 2.0}}
    again = parse_relay(2, sent(RELAY_KIND, fwd, sender=2), ROSTER)
    assert (again.origin, again.hops, again.via, again.target) == (1, 2, 2, None)


def test_a_told_relay_names_its_target_and_is_never_forwarded_with_it() -> None:
    told = parse_relay(1, sent(RELAY_KIND, relay_body(1, "inc", 0, 0, "w", {}, 2)), ROSTER)
    assert told.target == 2
    assert "t" not in forward_body(told)


@pytest.mark.parametrize(("body", "reason"), [
    ({"o": 1}, DropReason.BAD_BODY),
    ({"o": 1, "i": "x", "q": 0, "h": 99, "k": "t", "b": {}}, DropReason.BAD_FIELD),
    ({"o": 1, "i": "x", "q": -1, "h": 0, "k": "t", "b": {}}, DropReason.BAD_FIELD),
    ({"o": 42, "i": "x", "q": 0, "h": 0, "k": "t", "b": {}}, DropReason.BAD_BODY),
    ({"o": 1, "i": "x", "q": 0, "h": 0, "k": "t", "b": [1]}, DropReason.BAD_BODY),
    ({"o": 1, "i": "x", "q": 0, "h": 0, "k": "", "b": {}}, DropReason.BAD_FIELD),
    ({"o": 1, "i": "x", "q": 0, "h": 0, "k": "t", "b": {}, "t": 1}, DropReason.BAD_BODY),
    ({"o": 1, "i": "x", "q": 0, "h": 0, "k": "t", "b": {}, "t": 9}, DropReason.BAD_BODY),
    ({"o": 1, "i": "x", "q": 0, "h": 0, "k": "t", "b": {}, "t": "2"}, DropReason.BAD_BODY),
    ({"o": 0, "i": "x", "q": 0, "h": 1, "k": "t", "b": {}, "t": 2}, DropReason.BAD_BODY),
])
def test_bad_relays_are_refused_with_a_reason(body: dict[str, Any], reason: DropReason) -> None:
    """Among them: a target that is the origin, not on the roster, not an int, or set on a
    relay that the origin did not send itself (a told message is never forwarded)."""
    with pytest.raises(WireError) as err:
        parse_relay(1, sent(RELAY_KIND, body), ROSTER)
    assert err.value.reason == reason


def test_relay_body_refuses_a_bad_kind() -> None:
    for kind in ("", "k" * (wire.MAX_KIND_LEN + 1)):
        with pytest.raises(WireError):
            relay_body(0, "inc", 0, 0, kind, {})
