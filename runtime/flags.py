"""Command-line flags derived from an options struct: each option is declared once, as a typed
field of a msgspec Struct (its constraints and help in ``Annotated[..., Meta(...)]``), and the
argparse flags, the conversion and the errors all follow from that declaration.

A field ``state_wait`` is the flag ``--state-wait``; ``bool`` is a switch, ``list[X]`` a repeatable
flag, ``Literal[...]`` a choice, ``X | None`` an optional value. ``Meta(extra=...)`` may name a
``metavar``, or say ``cli=False`` for a field with no flag. Bad values are named by flag, in
the words of :func:`core.model.validation.explain`.
"""

from __future__ import annotations

import argparse
import re
import typing
from collections.abc import Iterable
from typing import Any, Literal

import msgspec

from core.model.validation import FINITE, explain, extra_of, unwrap

__all__ = ["FINITE", "OptionError", "add_flags", "convert", "fields_of", "flag_name",
           "from_args"]


class OptionError(ValueError):
    """A bad option value: ``str(err)`` names the flag and why."""

    def __init__(self, flag: str, reason: str) -> None:
        super().__init__(f"{flag}: {reason}")
        self.flag, self.reason = flag, reason


def flag_name(field: str) -> str:
    return "--" + field.replace("_", "-")


def _help(metas: list[msgspec.Meta], default: Any) -> str:
    text = " ".join(m.description for m in metas if m.description)
    if default not in (msgspec.NODEFAULT, None, False, []):
        text += f" (default {default})"
    return text


def add_flags(parser: argparse.ArgumentParser, struct: type[msgspec.Struct], *,
              positional: Iterable[str] = ()) -> None:
    """One flag per field of ``struct`` (``positional``: fields taken as positional
    arguments). Every flag defaults to "not given": :func:`from_args` fills in the struct's
    own defaults, so a default is written in one place only."""
    positional = set(positional)
    hints = typing.get_type_hints(struct, include_extras=True)
    for f in msgspec.structs.fields(struct):
        tp, metas = unwrap(hints[f.name])
        extra = extra_of(metas)
        if not extra.get("cli", True):
            continue
        default = [] if f.default_factory is list else f.default
        kw: dict[str, Any] = {"help": _help(metas, default), "default": argparse.SUPPRESS}
        if "metavar" in extra:
            kw["metavar"] = extra["metavar"]
        if tp is bool:
            kw["action"] = "store_true"
        elif typing.get_origin(tp) is list:
            (item,) = typing.get_args(tp)
            kw["action"] = "append"
            kw["type"] = unwrap(item)[0]
        elif typing.get_origin(tp) is Literal:
            kw["choices"] = typing.get_args(tp)
        else:
            kw["type"] = tp
        if f.name in positional:
            kw.pop("default")
            parser.add_argument(f.name, **kw)
        else:
            parser.add_argument(flag_name(f.name), dest=f.name, **kw)


def convert(struct: type[msgspec.Struct], values: dict[str, Any], *,
            positional: Iterable[str] = ()) -> Any:
    """``values`` (field -> value) as a validated ``struct``; raises :class:`OptionError`
    naming the flag of the first bad field."""
    try:
        return msgspec.convert(values, struct)
    except msgspec.ValidationError as e:
        where, reason = explain(e, struct, values)
        name = re.split(r"[.\[]", where, maxsplit=1)[0]
        flag = name if name in set(positional) else flag_name(name) if name else "options"
        if reason.startswith("unknown key"):
            reason = "unknown option"
        raise OptionError(flag, reason) from None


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
