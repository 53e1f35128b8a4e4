"""The house's arrows: every import of ringfence's own code runs down the layers, never up or
sideways, and the functional core imports no process, network or viewer library.

Every ``import`` counts, wherever it stands (module level, inside a function, under
``TYPE_CHECKING``): a lazy import is still an arrow.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: Top to bottom. A module may import its own package and any package of a lower layer; the
#: packages of one layer are independent of each other.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("ringfence",),
    ("agent", "world"),
    ("viz", "runtime"),
    ("core.team", "core.ports"),
    ("core.planner", "core.wire"),
    ("core.model",),
)
#: Third-party packages the functional core must never import (processes, sockets, viewers).
CORE_FORBIDDEN = ("zenoh", "rerun", "psutil", "matplotlib", "rich", "subprocess", "socket")


def package_of(module: str) -> str | None:
    """The layered package a dotted module name belongs to (None: not ours)."""
    best = None
    for layer in LAYERS:
        for pkg in layer:
            if (module == pkg or module.startswith(pkg + ".")) and (
                    best is None or len(pkg) > len(best)):
                best = pkg
    return best


def rank(pkg: str) -> int:
    return next(i for i, layer in enumerate(LAYERS) if pkg in layer)


def imports_of(path: Path, module: str) -> list[tuple[int, str]]:
    """``(line, imported module)`` of every import in a file (relative ones resolved)."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = module.split(".")
                parts = parts if is_pkg else parts[:-1]
                parts = parts[:len(parts) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            out.append((node.lineno, base))
            out += [(node.lineno, f"{base}.{a.name}") for a in node.names]
    return out


def violations(root: Path) -> list[str]:
    """Every arrow that runs up or sideways, and every forbidden import of the core."""
    bad = []
    for top in {p.split(".")[0] for layer in LAYERS for p in layer}:
        for path in sorted((root / top).rglob("*.py")):
            rel = path.relative_to(root).with_suffix("")
            module = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
            mine = package_of(module)
            if mine is None:  # (a namespace such as ``core`` itself, which imports nothing)
                if imports_of(path, module):
                    bad.append(f"{path.relative_to(root)}: in no layer")
                continue
            for line, name in imports_of(path, module):
                where = f"{path.relative_to(root)}:{line}"
                if mine.startswith("core") and name.split(".")[0] in CORE_FORBIDDEN:
                    bad.append(f"{where}: the core imports {name}")
                theirs = package_of(name)
                if theirs is None or theirs == mine:
                    continue
                if rank(theirs) <= rank(mine):
                    bad.append(f"{where}: {mine} imports {name} ({theirs} is not below it)")
    return sorted(set(bad))


def test_imports_run_down_the_layers() -> None:
    assert violations(ROOT) == []


def test_every_package_is_in_a_layer() -> None:
    ours = {p.parent.name for p in ROOT.glob("*/__init__.py")} - {"tests", "bench"}
    layered = {p.split(".")[0] for layer in LAYERS for p in layer}
    assert ours == layered
    subs = {f"core.{p.parent.name}" for p in ROOT.glob("core/*/__init__.py")}
    assert subs <= {p for layer in LAYERS for p in layer}


def _copy(tmp: Path) -> Path:
    for top in {p.split(".")[0] for layer in LAYERS for p in layer}:
        shutil.copytree(ROOT / top, tmp / top, ignore=shutil.ignore_patterns("__pycache__"))
    return tmp


def test_a_planted_upward_import_fails(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    shapes = root / "core" / "model" / "shapes.py"
    shapes.write_text(shapes.read_text() + "\n\ndef _f():\n    from agent import robot\n")
    assert any("core/model/shapes.py" in v and "core.model imports agent" in v
               for v in violations(root))


def test_a_planted_sideways_import_and_a_core_zenoh_import_fail(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    server = root / "world" / "server.py"
    server.write_text(server.read_text() + "\nfrom agent.net import RingNode  # noqa\n")
    rounds = root / "core" / "planner" / "rounds.py"
    rounds.write_text(rounds.read_text() + "\nimport zenoh  # noqa\n")
    wire = root / "core" / "wire" / "keys.py"
    wire.write_text(wire.read_text() + "\nfrom ..planner import rrt  # noqa\n")
    got = violations(root)
    assert any("world/server.py" in v and "world imports agent.net" in v for v in got)
    assert any("core/planner/rounds.py" in v and "the core imports zenoh" in v for v in got)
    assert any("core/wire/keys.py" in v and "core.wire imports core.planner" in v for v in got)
