"""Command-line flags derived from an options struct: each option is declared once, as a typed
field of a msgspec Struct (its constraints and help in ``Annotated[..., Meta(...)]``), and the
argparse flags, the conversion and the errors all follow from that declaration.

A field ``nb_wait`` is the flag ``--nb-wait``; ``bool`` is a switch, ``list[X]`` a repeatable
flag, ``Literal[...]`` a choice, ``X | None`` an optional value. ``Meta(extra=...)`` may name a
``metavar``, a ``dest`` shown to users, or ``cli=False`` for a field with no flag.
"""

from __future__ import annotations

import argparse
import re
import sys
import types
import typing
from collections.abc import Iterable
from typing import Any, Literal

import msgspec

#: ``Meta(le=FINITE)`` refuses inf (and, as every bound does, nan).
FINITE = sys.float_info.max


class OptionError(ValueError):
    """A bad option value: ``str(err)`` names the flag and why."""

    def __init__(self, flag: str, reason: str) -> None:
        super().__init__(f"{flag}: {reason}")
        self.flag, self.reason = flag, reason


def flag_name(field: str) -> str:
    return "--" + field.replace("_", "-")


def _meta(tp: Any) -> tuple[Any, list[msgspec.Meta]]:
    """``(the bare type, its Meta annotations)``, through ``Annotated`` and ``| None``."""
    metas: list[msgspec.Meta] = []
    optional = False
    while True:
        if typing.get_origin(tp) is typing.Annotated:
            tp, *extra = typing.get_args(tp)
            metas += [m for m in extra if isinstance(m, msgspec.Meta)]
        elif typing.get_origin(tp) in (typing.Union, types.UnionType) and type(None) in \
                typing.get_args(tp):
            (tp,) = [a for a in typing.get_args(tp) if a is not type(None)]
            optional = True
        else:
            break
    return (tp | None if optional else tp), metas


def _help(metas: list[msgspec.Meta], default: Any) -> str:
    text = " ".join(m.description for m in metas if m.description)
    if default not in (msgspec.NODEFAULT, None, False, []):
        text += f" (default {default})"
    return text


def _extra(metas: list[msgspec.Meta]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for m in metas:
        out.update(m.extra or {})
    return out


def add_flags(parser: argparse.ArgumentParser, struct: type[msgspec.Struct], *,
              positional: Iterable[str] = (), skip: Iterable[str] = ()) -> None:
    """One flag per field of ``struct`` (``positional``: fields taken as positional
    arguments). Every flag defaults to "not given": :func:`from_args` fills in the struct's
    own defaults, so a default is written in one place only."""
    positional, skip = set(positional), set(skip)
    hints = typing.get_type_hints(struct, include_extras=True)
    for f in msgspec.structs.fields(struct):
        tp, metas = _meta(hints[f.name])
        extra = _extra(metas)
        if f.name in skip or not extra.get("cli", True):
            continue
        default = [] if f.default_factory is list else f.default
        kw: dict[str, Any] = {"help": _help(metas, default), "default": argparse.SUPPRESS}
        if "metavar" in extra:
            kw["metavar"] = extra["metavar"]
        base = tp
        if typing.get_origin(tp) in (typing.Union, types.UnionType):
            (base,) = [a for a in typing.get_args(tp) if a is not type(None)]
        if base is bool:
            kw["action"] = "store_true"
        elif typing.get_origin(base) is list:
            (item,) = typing.get_args(base)
            kw["action"] = "append"
            kw["type"] = _meta(item)[0]
        elif typing.get_origin(base) is Literal:
            kw["choices"] = typing.get_args(base)
        else:
            kw["type"] = base
        if f.name in positional:
            kw.pop("default")
            parser.add_argument(f.name, **kw)
        else:
            parser.add_argument(flag_name(f.name), dest=f.name, **kw)


_AT = re.compile(r"^(?P<msg>.*?)(?: - at `\$\.(?P<field>\w+)(?P<rest>[^`]*)`)?$", re.S)


def convert(struct: type[msgspec.Struct], values: dict[str, Any], *,
            positional: Iterable[str] = ()) -> Any:
    """``values`` (field -> value) as a validated ``struct``; raises :class:`OptionError`
    naming the flag of the first bad field."""
    try:
        return msgspec.convert(values, struct)
    except msgspec.ValidationError as e:
        err = option_error(e, positional)
        name = err.flag.removeprefix("--").replace("-", "_")
        if name in values and err.reason != "unknown option":
            err = OptionError(err.flag, f"{err.reason}, got {values[name]!r}")
        raise err from None


def option_error(e: msgspec.ValidationError, positional: Iterable[str] = ()) -> OptionError:
    """The flag and reason of a msgspec error (``Expected `float` > 0.0 - at `$.nb_wait```)."""
    m = _AT.match(str(e))
    assert m is not None
    msg = m["msg"]
    field = m["field"]
    if field is None:  # "Object missing required field `x`" / "... unknown field `x`"
        named = re.search(r"field `(\w+)`", msg)
        field = named[1] if named else None
        if named and "missing required" in msg:
            msg = "required"
        elif named and "unknown field" in msg:
            msg = "unknown option"
    msg = re.sub(r"Expected `float` <= [0-9.e+]+$", "must be a finite number", msg)
    msg = (msg.replace("Expected `float`", "must be a number")
              .replace("Expected `int`", "must be an integer")
              .replace("Expected `str`", "must be a string")
              .replace("Expected `array`", "must be a list"))
    if field is None:
        return OptionError("options", msg)
    return OptionError(field if field in set(positional) else flag_name(field), msg)


def from_args(struct: type[msgspec.Struct], ns: argparse.Namespace, *,
              positional: Iterable[str] = (), base: dict[str, Any] | None = None) -> Any:
    """The struct of parsed flags (over ``base``, e.g. a manifest's values)."""
    names = set(struct.__struct_fields__)
    values = {**(base or {}), **{k: v for k, v in vars(ns).items() if k in names}}
    return convert(struct, values, positional=positional)


def fields_of(struct: type[msgspec.Struct], value: msgspec.Struct) -> dict[str, Any]:
    """The fields of ``value`` that ``struct`` also declares (to hand options down)."""
    names = set(struct.__struct_fields__)
    return {k: v for k, v in msgspec.structs.asdict(value).items() if k in names}
