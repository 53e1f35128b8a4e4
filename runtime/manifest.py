"""The run manifest: what the launcher tells each process of a run, in one JSON file.

``ringfence run`` writes ``<run dir>/manifest.json`` (atomically) before it starts anyone;
``python -m world --manifest PATH`` and ``python -m agent --manifest PATH --id I`` read their
settings from it instead of a replay of the launcher's flags. The file is decoded against the
settings structs of :mod:`runtime.options`, so a bad one is refused naming the field.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import msgspec

from runtime.files import write_atomic
from runtime.options import AgentSettings, WorldSettings

MANIFEST = "manifest.json"
VERSION = 1


class Manifest(msgspec.Struct, forbid_unknown_fields=True):
    """The settings of every process of one run."""

    version: int
    run_id: str
    world: WorldSettings  # type: ignore[valid-type]
    agents: list[AgentSettings]  # type: ignore[valid-type]  # by robot id

    def agent(self, rid: int) -> Any:
        """The settings of robot ``rid`` (ValueError if the run has none)."""
        for a in self.agents:
            if a.id == rid:
                return a
        raise ValueError(f"robot {rid} is not in this run (ids "
                         f"{', '.join(str(a.id) for a in self.agents)})")


class ManifestError(ValueError):
    """A manifest that cannot be read: ``str(err)`` names the file and why."""


MAX_MANIFEST_BYTES = 1 << 20


def write_manifest(path: str | os.PathLike, manifest: Manifest) -> Path:
    return write_atomic(path, msgspec.json.format(msgspec.json.encode(manifest), indent=1))


def read_manifest(path: str | os.PathLike) -> Manifest:
    """The manifest at ``path``; raises :class:`ManifestError`."""
    try:
        with open(path, "rb") as f:  # (bounded: a path naming an endless device is refused)
            raw = f.read(MAX_MANIFEST_BYTES + 1)
    except OSError as e:
        raise ManifestError(f"{path}: cannot read it ({e.strerror or e})") from None
    if len(raw) > MAX_MANIFEST_BYTES:
        raise ManifestError(f"{path}: larger than {MAX_MANIFEST_BYTES} bytes: not a manifest")
    try:
        m = msgspec.json.decode(raw, type=Manifest)
    except msgspec.DecodeError as e:
        raise ManifestError(f"{path}: not a run manifest ({e})") from None
    if m.version != VERSION:
        raise ManifestError(f"{path}: manifest version {m.version}, this code reads {VERSION}")
    return m


def settings_from(struct: Any, args: Any, pick: Any) -> Any:
    """The settings of one process: its part of ``--manifest`` (``pick(manifest)``) if given,
    with the flags given on the command line over it; raises ``ValueError`` (an
    :class:`~runtime.flags.OptionError` or :class:`ManifestError`)."""
    from runtime.flags import from_args

    base: dict[str, Any] = {}
    if getattr(args, "manifest", None):
        base = msgspec.structs.asdict(pick(read_manifest(args.manifest)))
    return from_args(struct, args, base=base)
