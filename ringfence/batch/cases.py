"""The cases of a spec: every config × seed × fault schedule of each group, each with its
faults drawn from its own seed and the command that replays it (pure: the shell hands in the
globs' matches and the team sizes).

A schedule's draws come from ``(seed, the schedule's kind)`` alone, so a case is the same
whatever else the spec holds, and its replay command is what the batch itself ran.
"""

from __future__ import annotations

import shlex
import zlib
from collections.abc import Callable
from pathlib import PurePath

import msgspec
import numpy as np

from ringfence.batch.spec import (
    AdjacentKill,
    CaseGroup,
    Drop,
    Fault,
    Freeze,
    HolderKill,
    Kill,
    Spec,
)


class Case(msgspec.Struct, frozen=True, kw_only=True):
    """One mission of the batch: what it runs and the faults drawn for it."""

    id: str
    config: str
    map: str
    seed: int
    schedule: str
    kind: str
    engine: str
    timeout: float
    kill: tuple[str, ...] = ()  # ID@T (ID "holder": the token holder at T)
    freeze: tuple[str, ...] = ()
    drop_rate: float = 0.0

    def args(self) -> list[str]:
        """``ringfence`` arguments that run the case (without its output files)."""
        out = [self.engine, self.config, "--seed", str(self.seed)]
        if self.engine == "run":
            out += ["--headless", "--viewer", "none"]
        for k in self.kill:
            out += ["--kill", k]
        for f in self.freeze:
            out += ["--freeze", f]
        if self.drop_rate:
            out += ["--drop-rate", repr(self.drop_rate)]
        return out

    def replay(self) -> str:
        """The command line that replays this case alone."""
        return shlex.join(["ringfence", *self.args()])

    def faults_text(self) -> str:
        parts = [f"kill {k}" for k in self.kill] + [f"freeze {f}" for f in self.freeze]
        if self.drop_rate:
            parts.append(f"drop {self.drop_rate:g}")
        return ", ".join(parts) or "none"


def _rng(seed: int, kind: str) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(kind.encode())])


def _at(rng: np.random.Generator, window: list[float]) -> float:
    """A time drawn uniformly in ``window``, to the ms (so its ``ID@T`` text is exact)."""
    return round(float(rng.uniform(window[0], window[1])), 3)


def draw_faults(fault: Fault, seed: int, robots: int) -> dict[str, object]:
    """The case's faults as ``Case`` fields, drawn from ``seed`` for a team of ``robots``."""
    rng = _rng(seed, type(fault).__name__)
    if isinstance(fault, Kill | Freeze):
        t, r = _at(rng, fault.window), int(rng.integers(robots))
        return {"kill" if isinstance(fault, Kill) else "freeze": (f"{r}@{t!r}",)}
    if isinstance(fault, AdjacentKill):
        t, r = _at(rng, fault.window), int(rng.integers(robots))
        return {"kill": (f"{r}@{t!r}", f"{(r + 1) % robots}@{round(t + fault.gap, 3)!r}")}
    if isinstance(fault, HolderKill):
        return {"kill": (f"holder@{_at(rng, fault.window)!r}",)}
    if isinstance(fault, Drop):
        return {"drop_rate": fault.rate}
    return {}


def map_names(configs: list[str]) -> dict[str, str]:
    """A short name per config: its stem, or more of its path where stems repeat."""
    out: dict[str, str] = {}
    for c in configs:
        parts = PurePath(c).with_suffix("").parts
        depth = 1
        while depth < len(parts) and any(
                PurePath(o).with_suffix("").parts[-depth:] == parts[-depth:]
                for o in configs if o != c):
            depth += 1
        out[c] = "/".join(parts[-depth:])
    return out


def expand(spec: Spec, matches: Callable[[str], list[str]],
           robots_of: Callable[[str], int]) -> list[Case]:
    """Every case of ``spec``, each once, group by group and in a group seed by seed (so a
    batch stopped early has about as many seeds of every config × schedule); ``matches``: a
    config pattern's files, ``robots_of``: a config's team size. Raises ValueError for a
    pattern with no match."""
    schedules = spec.schedules()
    groups: list[tuple[CaseGroup, list[str]]] = []
    for i, g in enumerate(spec.cases):
        files: list[str] = []
        for j, pat in enumerate(g.configs):
            got = matches(pat)
            if not got:
                raise ValueError(f"cases[{i}].configs[{j}]: {pat!r} matches no file")
            files += [f for f in got if f not in files]
        groups.append((g, files))
    names = map_names(sorted({f for _, fs in groups for f in fs}))
    robots = {f: robots_of(f) for f in names}
    out: dict[str, Case] = {}
    for g, files in groups:
        for seed in g.seed_list():  # (seed first: a batch stopped early covers every group)
            for config in files:
                for name in g.faults:
                    fault = schedules[name]
                    cid = f"{names[config]}:{name}:{seed}:{g.engine}"
                    out.setdefault(cid, Case(
                        id=cid, config=config, map=names[config], seed=seed, schedule=name,
                        kind=type(fault).__name__, engine=g.engine,
                        timeout=g.timeout or spec.timeout,
                        **draw_faults(fault, seed, robots[config])))  # type: ignore[arg-type]
    return list(out.values())
