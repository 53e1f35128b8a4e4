"""The compiled kernels' cache (core/model/jit.py): keyed by the kernels' sources, shared by
children."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHOW = ("import os, core.model.jit; "
        "print(os.environ['NUMBA_CACHE_DIR']); print(os.environ['RINGFENCE_NUMBA_BASE'])")


def _dirs(env: dict[str, str], root: Path = ROOT) -> list[str]:
    out = subprocess.run([sys.executable, "-c", SHOW], cwd=root, env=env, capture_output=True,
                         text=True, timeout=60, check=True)
    return out.stdout.split()


def test_cache_is_keyed_under_the_given_base_and_inherited(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("RINGFENCE_NUMBA_BASE",)}
    env["NUMBA_CACHE_DIR"] = str(tmp_path)
    cache, base = _dirs(env)
    assert base == str(tmp_path) and Path(cache).parent == tmp_path
    # a child process sees the keyed dir in NUMBA_CACHE_DIR and keeps the same key, not a
    # key under the key
    env["NUMBA_CACHE_DIR"], env["RINGFENCE_NUMBA_BASE"] = cache, base
    assert _dirs(env) == [cache, base]


def test_editing_a_helper_module_changes_the_key(tmp_path: Path) -> None:
    """numba checks only a kernel's own file: an edit of a module it inlines from must move
    the cache (here: geometry.py, inlined by ellipse_hits.py)."""
    env = {k: v for k, v in os.environ.items() if k != "RINGFENCE_NUMBA_BASE"}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")
    copy = tmp_path / "src"
    for f in (ROOT / "core").rglob("*.py"):
        dst = copy / f.relative_to(ROOT)
        dst.parent.mkdir(parents=True, exist_ok=True)
        dst.write_bytes(f.read_bytes())
    before = _dirs(env, copy)[0]
    assert _dirs(env, ROOT)[0] == before  # same sources, same key
    geo = copy / "core" / "model" / "geometry.py"
    geo.write_text(geo.read_text() + "\n# an edit\n")
    edited = _dirs(env, copy)[0]
    assert edited != before and Path(edited).parent == Path(before).parent
    rounds = copy / "core" / "planner" / "rounds.py"  # defines no kernel: the cache stays valid
    rounds.write_text(rounds.read_text() + "\n# an edit\n")
    assert _dirs(env, copy)[0] == edited


def test_every_kernel_module_is_in_the_key() -> None:
    """A module that compiles with :mod:`core.model.jit` (``njit``, or ``helper`` for code that
    kernels inline) is hashed into the key."""
    from core.model.jit import KERNEL_MODULES

    users = set()
    for f in ROOT.glob("*/**/*.py"):
        if ".venv" in f.parts or "tests" in f.parts:
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if (isinstance(node, ast.ImportFrom) and node.module == "core.model.jit"
                    and {a.name for a in node.names} & {"njit", "helper"}):
                users.add(str(f.relative_to(ROOT)))
    assert users, "no module compiles with core.model.jit"
    assert users | {"core/model/jit.py"} == set(KERNEL_MODULES)
