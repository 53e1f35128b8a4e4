"""The one atomic file writer of a run: a reader never sees half a file.

Every output a process leaves (summaries, metrics, plans, reports, the manifest, pids) is
written to a temporary file beside its target and renamed over it: on one file system the
rename is atomic, so a reader gets the old file or the new one, never a torn one.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


def write_atomic(path: str | os.PathLike, data: bytes | str | Callable[[IO[str]], None], *,
                 mode: int = 0o644) -> Path:
    """Write ``data`` (bytes, text, or a function that writes text to the open file) to
    ``path`` atomically, creating its directory; returns the path. ``mode`` 0o600 for a
    secret: the temporary file is made 0600, so the secret is never readable by others."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        if isinstance(data, bytes):
            with os.fdopen(fd, "wb") as f:
                f.write(data)
        else:
            with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
                if isinstance(data, str):
                    f.write(data)
                else:
                    data(f)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def write_json(path: str | os.PathLike, data: Any, *, indent: int | None = None,
               allow_nan: bool = False) -> Path:
    """``data`` as JSON, atomically (non-finite floats refused unless ``allow_nan``)."""
    return write_atomic(path, json.dumps(data, indent=indent, allow_nan=allow_nan))


def unwritable(path: str | os.PathLike) -> str | None:
    """Why :func:`write_atomic` could not write ``path`` (None: it could): asked before a run,
    so that an output nobody can write fails the command at once, not after the mission. Its
    directory is made and a temporary file is made and removed there (the honest test, also
    for root, whom permission bits do not stop)."""
    path = Path(path)
    if path.is_dir():
        return "is a directory"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=path.parent)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        return f"cannot be written ({e.strerror or e})"
    return None
