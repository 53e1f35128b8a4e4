"""The batch spec (TOML), typed: what to run, and the errors that name file, field and why.

::

    timeout = 300                     # wall s a case may take (then: a row with its error)
    [[faults]]                        # named fault schedules, drawn from each case's seed
    name = "one-kill"
    kind = "kill"                     # none | kill | adjacent_kill | holder_kill | freeze | drop
    window = [10.0, 60.0]             # mission time window of the fault (kinds with a time)
    [[cases]]
    configs = ["configs/paper.toml", "bench/maps/*.toml"]   # paths or globs, from the spec
    seeds = {start = 0, count = 50}   # or a list: [1, 4, 9]
    faults = ["none", "one-kill"]     # names of [[faults]] ("none" is always there)
    engine = "sim"                    # sim (in process, default) | run (lockstep processes)
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Annotated, Literal

import msgspec
from msgspec import Meta, Struct

FINITE = 1e12
Window = Annotated[list[Annotated[float, Meta(ge=0, le=FINITE)]],
                   Meta(min_length=2, max_length=2)]
Name = Annotated[str, Meta(pattern=r"^[A-Za-z0-9_.+-]{1,40}$")]


class SpecError(ValueError):
    """A bad spec: ``str(err)`` is ``file: field: why``."""

    def __init__(self, path: str, where: str, why: str) -> None:
        super().__init__(f"{path}: {where}: {why}" if where else f"{path}: {why}")
        self.path, self.where, self.why = path, where, why


class _Fault(Struct, forbid_unknown_fields=True, tag_field="kind"):
    name: Name


class NoFault(_Fault, tag="none"):
    """No fault besides the scenario's own."""


class Kill(_Fault, tag="kill"):
    """One robot, drawn uniformly, killed at a time drawn uniformly in ``window``."""

    window: Window


class AdjacentKill(_Fault, tag="adjacent_kill"):
    """Two ring neighbours killed: the first at a time in ``window``, the second ``gap`` s
    later (0: in the same tick)."""

    window: Window
    gap: Annotated[float, Meta(ge=0, le=FINITE)] = 0.0


class HolderKill(_Fault, tag="holder_kill"):
    """Whoever holds the token at a time drawn in ``window`` is killed."""

    window: Window


class Freeze(_Fault, tag="freeze"):
    """One robot SIGSTOPped at a time drawn in ``window`` (engine ``run`` only)."""

    window: Window


class Drop(_Fault, tag="drop"):
    """Every robot loses a fraction ``rate`` of its relay publications."""

    rate: Annotated[float, Meta(ge=0, lt=1)]


Fault = NoFault | Kill | AdjacentKill | HolderKill | Freeze | Drop


class SeedRange(Struct, forbid_unknown_fields=True):
    start: Annotated[int, Meta(ge=0)] = 0
    count: Annotated[int, Meta(ge=1, le=1_000_000)] = 1


class CaseGroup(Struct, forbid_unknown_fields=True):
    """Every config × seed × fault schedule of one group."""

    configs: Annotated[list[str], Meta(min_length=1)]
    seeds: SeedRange | Annotated[list[Annotated[int, Meta(ge=0)]], Meta(min_length=1)]
    faults: list[str] = msgspec.field(default_factory=lambda: ["none"])
    engine: Literal["sim", "run"] = "sim"
    timeout: Annotated[float, Meta(gt=0, le=FINITE)] | None = None  # (default: the spec's)

    def seed_list(self) -> list[int]:
        s = self.seeds
        return list(range(s.start, s.start + s.count)) if isinstance(s, SeedRange) else list(s)


class Spec(Struct, forbid_unknown_fields=True):
    cases: Annotated[list[CaseGroup], Meta(min_length=1)]
    faults: list[Fault] = []
    timeout: Annotated[float, Meta(gt=0, le=FINITE)] = 600.0
    name: Name = "batch"

    def schedules(self) -> dict[str, Fault]:
        return {"none": NoFault("none"), **{f.name: f for f in self.faults}}


_WHERE = re.compile(r" - at `\$(.*)`$")


def parse(text: str, path: str = "<spec>") -> Spec:
    """The spec in ``text``, checked; raises :class:`SpecError`."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SpecError(path, "", f"not TOML: {e}") from None
    try:
        spec = msgspec.convert(raw, Spec)
    except msgspec.ValidationError as e:
        msg = str(e)
        m = _WHERE.search(msg)
        where = m.group(1).lstrip(".") if m else ""
        raise SpecError(path, where, _WHERE.sub("", msg)) from None
    check(spec, path)
    return spec


def check(spec: Spec, path: str) -> None:
    """What one field cannot say: names unique and known, windows ordered, engines able."""
    names = [f.name for f in spec.faults]
    for i, f in enumerate(spec.faults):
        if names.index(f.name) != i or (f.name == "none" and not isinstance(f, NoFault)):
            raise SpecError(path, f"faults[{i}].name", f"{f.name!r} is already a schedule")
        win = getattr(f, "window", None)
        if win is not None and win[0] > win[1]:
            raise SpecError(path, f"faults[{i}].window", f"must be [from, to] with from <= to, "
                            f"got {win}")
    known = spec.schedules()
    for i, g in enumerate(spec.cases):
        for j, name in enumerate(g.faults):
            if name not in known:
                raise SpecError(path, f"cases[{i}].faults[{j}]", f"no schedule {name!r} "
                                f"(known: {', '.join(known)})")
            if isinstance(known[name], Freeze) and g.engine == "sim":
                raise SpecError(path, f"cases[{i}].faults[{j}]", f"{name!r} freezes a robot: "
                                "engine 'sim' cannot (a robot stopped in process is a killed "
                                "one); set engine = \"run\"")
        if len(set(g.faults)) != len(g.faults):
            raise SpecError(path, f"cases[{i}].faults", "a schedule is named twice")


def load(path: str | Path) -> Spec:
    """The spec file at ``path``; raises :class:`SpecError` (also for a missing file)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise SpecError(str(p), "", f"cannot read it: {e.strerror or e}") from None
    return parse(text, str(p))
