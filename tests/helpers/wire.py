"""What the transport tests share: payloads the codec must drop, a free port, the key check."""

from __future__ import annotations

import socket
from collections import Counter
from typing import Any

import msgpack

from core.wire import codec as wire
from core.wire.codec import DropReason
from core.wire.keys import RunKeys


def _env(**over: Any) -> dict[str, Any]:
    env: dict[str, Any] = {"v": wire.WIRE_VERSION, "k": "state", "s": 1, "n": 0, "b": {}}
    env.update(over)
    return env


BAD_PAYLOADS: list[tuple[str, bytes, DropReason]] = [
    ("garbage", b"\xc1garbage", DropReason.MALFORMED),
    ("truncated", wire.encode("state", {"x": 1}, sender=1, seq=0)[:-3], DropReason.MALFORMED),
    ("trailing", wire.encode("state", {}, sender=1, seq=0) + b"\x00", DropReason.MALFORMED),
    ("list", msgpack.packb([1, 2, 3]), DropReason.NOT_ENVELOPE),
    ("extra_key", msgpack.packb(_env(x=1)), DropReason.NOT_ENVELOPE),
    ("version", msgpack.packb(_env(v=99)), DropReason.BAD_VERSION),
    ("bool_seq", msgpack.packb(_env(n=True)), DropReason.BAD_FIELD),
    ("neg_seq", msgpack.packb(_env(n=-1)), DropReason.BAD_FIELD),
    ("body_list", msgpack.packb(_env(b=[1])), DropReason.BAD_FIELD),
    ("nan", msgpack.packb(_env(b={"x": float("nan")})), DropReason.NONFINITE),
    ("deep_inf", msgpack.packb(_env(b={"x": [{"y": float("-inf")}]})), DropReason.NONFINITE),
    ("ext", msgpack.packb(_env(b={"a": msgpack.ExtType(1, b"\x05")})), DropReason.BAD_ARRAY),
    ("ext_code", msgpack.packb(_env(b={"a": msgpack.ExtType(9, b"")})), DropReason.BAD_ARRAY),
    ("too_large", b"\x00" * (wire.DEFAULT_MAX_BYTES + 1), DropReason.TOO_LARGE),
]


def free_port() -> int:
    """A TCP port that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def check_keys(k: RunKeys, me: int, rep: dict[str, Any], n: int) -> None:
    """Robot ``me`` declared only its own keys, its (past) neighbours' and the world's."""
    history = {(me - 1) % n, (me + 1) % n}
    for ev in rep["rewires"]:
        history |= {r for r in ev["new"] if r is not None}
    allowed = {
        ("publisher", k.state(me)), ("publisher", k.relay(me)), ("publisher", k.world_from(me)),
        ("subscriber", k.world_to(me)), ("liveliness_token", k.alive(me, rep["inc"])),
    }
    for nbr in history:
        allowed |= {("subscriber", k.state(nbr)), ("subscriber", k.relay(nbr)),
                    ("liveliness_subscriber", k.alive_any(nbr))}
    active: Counter[tuple[str, str]] = Counter()
    for _t, op, role, key in rep["declared"]:
        assert (role, key) in allowed, (me, role, key)
        assert "**" not in key and ("*" not in key or key == k.alive_any(int(key.split("/")[3])))
        active[(role, key)] += 1 if op == "declare" else -1
    now = {rk for rk, v in active.items() if v > 0}
    assert all(v in (0, 1) for v in active.values())
    expected = {("subscriber", k.world_to(me))}
    for nbr in set(rep["nb"]):
        expected |= {("subscriber", k.state(nbr)), ("subscriber", k.relay(nbr)),
                     ("liveliness_subscriber", k.alive_any(nbr))}
    assert {rk for rk in now if rk[0] != "publisher" and rk[0] != "liveliness_token"} == expected
    for key in rep["queried"]:  # liveliness gets: one robot at a time, never all robots
        head, _, tail = key.rpartition("/")
        assert tail == "*" and head.startswith(f"{k.prefix}/alive/") and head[-1].isdigit()

