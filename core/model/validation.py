"""What a msgspec validation error means to the person who wrote the input: the field, as a
dotted path (``world.obstacles[0].circle``), and the reason in plain words (``must be > 0.0,
got -2.0``).

Shared by the scenario files (:mod:`core.model.config`) and the command-line options
(:mod:`runtime.flags`): both are decoded by ``msgspec.convert`` against typed declarations,
and both name the bad input the same way. A field may carry ``Meta(extra={"expect": "..."})``:
the words for a value of the wrong shape there (``a list of >= 3 [x, y] pairs``).
"""

from __future__ import annotations

import re
import types
import typing
from typing import Any

import msgspec

_AT = re.compile(r"^(?P<msg>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.S)
_TOKEN = re.compile(r"\.(\w+)|\[(\d+)\]")
_EXPECTED = re.compile(r"^Expected `(?P<exp>[^`]+)`(?P<rest>.*?)(?:, got `(?P<got>[^`]+)`)?$")
_WORDS = {"float": "a number", "int": "a number", "bool": "true or false", "str": "a string",
          "array": "a list", "object": "a table"}
#: ``Meta(le=FINITE)`` refuses inf (and nan, as every bound does).
FINITE = 1.7976931348623157e308


def unwrap(tp: Any) -> tuple[Any, list[msgspec.Meta]]:
    """``(the type, its Meta annotations)`` through ``Annotated`` and ``X | None``."""
    metas: list[msgspec.Meta] = []
    while True:
        if typing.get_origin(tp) is typing.Annotated:
            tp, *extra = typing.get_args(tp)
            metas += [m for m in extra if isinstance(m, msgspec.Meta)]
        elif (typing.get_origin(tp) in (typing.Union, types.UnionType)
              and type(None) in typing.get_args(tp)):
            rest = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(rest) != 1:
                return tp, metas
            tp = rest[0]
        else:
            return tp, metas


def extra_of(metas: list[msgspec.Meta]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for m in metas:
        out.update(m.extra or {})
    return out


def _is_struct(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, msgspec.Struct)


def _step(tp: Any, token: str | int) -> tuple[Any, list[msgspec.Meta]]:
    """The type (and Meta) one key or index below ``tp`` (``(None, [])`` when unknown)."""
    tp, _ = unwrap(tp)
    if isinstance(token, int):
        args = typing.get_args(tp)
        if typing.get_origin(tp) in (list, tuple) and args:
            return unwrap(args[0] if typing.get_origin(tp) is list else args[min(
                token, len(args) - 1)])
        return None, []
    if _is_struct(tp):
        hints = typing.get_type_hints(tp, include_extras=True)
        if token in hints:
            return unwrap(hints[token])
    return None, []


def dotted(tokens: list[str | int]) -> str:
    out = ""
    for t in tokens:
        out += f"[{t}]" if isinstance(t, int) else (f".{t}" if out else t)
    return out


def _value(data: Any, tokens: list[str | int]) -> Any:
    for t in tokens:
        try:
            data = data[t]
        except (KeyError, IndexError, TypeError):
            return msgspec.UNSET
    return data


def _got(data: Any, tokens: list[str | int]) -> str:
    v = _value(data, tokens)
    if v is msgspec.UNSET:
        return ""
    return f", got {type(v).__name__} {v!r}" if isinstance(v, (str, bool)) else f", got {v!r}"


def explain(err: msgspec.ValidationError, root: Any, data: Any) -> tuple[str, str]:
    """``(dotted field, reason)`` of ``err``, raised converting ``data`` to ``root``."""
    m = _AT.match(str(err))
    assert m is not None
    msg = m["msg"]
    tokens: list[str | int] = [int(i) if i else k for k, i in _TOKEN.findall(m["path"] or "")]
    chain = [unwrap(root)]
    for t in tokens:
        chain.append(_step(chain[-1][0], t))
    named = re.search(r"(unknown|required) field `(\w+)`", msg)
    if named:
        here = chain[-1][0]
        tokens.append(named[2])
        if named[1] == "unknown":
            allowed = ", ".join(sorted(getattr(unwrap(here)[0], "__struct_fields__", ())))
            return dotted(tokens), f"unknown key (allowed: {allowed})"
        below = _step(here, named[2])[0]
        return dotted(tokens), "missing table" if _is_struct(below) else "missing"
    # the innermost named field, and the list indexes below it
    k = max((i for i, t in enumerate(tokens) if isinstance(t, str)), default=-1)
    field_tokens, below = tokens[:k + 1], tokens[k + 1:]
    expect = extra_of(chain[k + 1][1]).get("expect") if k >= 0 else None
    e = _EXPECTED.match(msg)
    if e is None:  # e.g. "Invalid enum value 'x'", or a __post_init__'s own words
        return dotted(tokens), msg
    rest = e["rest"].strip()
    bound = re.match(r"^(>=|>|<=|<) ", rest)
    if e["got"] is None and bound:  # a constraint: the value has the right type
        words = "finite" if rest == f"<= {FINITE!r}" else re.sub(r"(?<=\d)\.0(?!\d)", "", rest)
        if below and expect is None:  # an entry of a list of numbers
            return dotted(field_tokens), (f"entries must be {words}, got entry {below[-1]} = "
                                          f"{_value(data, tokens)!r}")
        return dotted(tokens), f"must be {words}{_got(data, tokens)}"
    if expect is not None:
        return dotted(field_tokens), f"must be {expect}{_got(data, field_tokens)}"
    if e["exp"] == "int" and e["got"] == "float":
        return dotted(tokens), f"must be an integer{_got(data, tokens)}"
    words = " or ".join(_WORDS.get(x.strip(), x.strip()) for x in e["exp"].split("|")
                        if x.strip() != "null")
    if rest.startswith("of length") or rest.startswith("matching"):
        words += f" {rest}"
    return dotted(tokens), f"must be {words}{_got(data, tokens)}"
