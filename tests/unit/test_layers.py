"""The house's arrows: every import of ringfence's own code runs down the layers, never up or
sideways, and the functional core imports no process, network or viewer library.

Every ``import`` counts, wherever it stands (module level, inside a function, under
``TYPE_CHECKING``): a lazy import is still an arrow. Two house rules more: no module or class
over its size (with a list of the exceptions that only shrinks), and no field of one of our
parts written from outside the module that owns it.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest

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


# ---------------------------------------------------------------------- sizes

#: The house's sizes (docs/architecture.md, "A module per concept"), in physical lines; a
#: class's lines are its ``ast`` node's.
MAX_MODULE, MAX_CLASS = 500, 300
SIZED = ("core", "agent", "world", "runtime", "viz", "ringfence")
#: What is over a size and cannot be split now, ``path`` or ``path::Class`` -> its size today.
#: The list only shrinks: an entry fails once its item grew, shrank (lower the entry) or is gone.
OVERSIZE: dict[str, int] = {
}


def sizes(root: Path) -> dict[str, int]:
    """Lines of every module of the sized packages, and of every class in them."""
    out = {}
    for top in SIZED:
        for path in sorted((root / top).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            text = path.read_text()
            out[rel] = len(text.splitlines())

            def walk(node: ast.AST, prefix: str, rel: str = rel) -> None:
                for child in ast.iter_child_nodes(node):
                    name = prefix
                    if isinstance(child, ast.ClassDef):
                        name = f"{prefix}{child.name}"
                        assert child.end_lineno is not None
                        out[f"{rel}::{name}"] = child.end_lineno - child.lineno + 1
                        name += "."
                    walk(child, name)

            walk(ast.parse(text, rel), "")
    return out


def oversize(root: Path) -> list[str]:
    """Every module or class over its size and not listed, and every listed one whose size
    is no longer the listed one."""
    got, bad = sizes(root), []
    for item, n in got.items():
        limit = MAX_CLASS if "::" in item else MAX_MODULE
        listed = OVERSIZE.get(item)
        if listed is None:
            if n > limit:
                bad.append(f"{item}: {n} lines, over {limit}")
        elif n > listed:
            bad.append(f"{item}: {n} lines, listed at {listed}: it grew")
        elif n < listed:
            fix = "drop its entry" if n <= limit else f"list it at {n}"
            bad.append(f"{item}: {n} lines, listed at {listed}: {fix} (the list only shrinks)")
    bad += [f"{item}: gone, drop its entry" for item in OVERSIZE if item not in got]
    return bad


def test_no_module_or_class_is_over_its_size() -> None:
    assert oversize(ROOT) == []


def test_a_planted_big_class_and_a_shrunk_listed_one_fail(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    root = _copy(tmp_path)
    big = root / "core" / "model" / "big.py"
    big.write_text("class Big:\n" + "    x = 1\n" * MAX_CLASS)
    small = root / "core" / "model" / "small.py"  # listed as big once, shrunk since
    small.write_text("class Small:\n" + "    x = 1\n" * (MAX_CLASS + 5))
    monkeypatch.setitem(OVERSIZE, "core/model/small.py::Small", MAX_CLASS + 10)
    got = oversize(root)
    assert f"core/model/big.py::Big: {MAX_CLASS + 1} lines, over {MAX_CLASS}" in got
    assert any(v.startswith("core/model/small.py::Small:") and "only shrinks" in v for v in got)


# ---------------------------------------------------------------------- owners

#: Names that hold an instance of one of our classes -> the modules that may write its
#: attributes. Anywhere else ``x.<name>.<attr> = ...``, or ``<name>.<attr> = ...`` for a local
#: alias (``team = self.team``) or a variable of that name, writes a field from outside: the
#: owner calls a method instead (``take_tick``, ``start``) or passes it at construction.
HOLDERS: dict[str, tuple[str, ...]] = {
    "team": ("core/team/member.py",),  # Member (and the sim's teams: their own fields only)
    "core": ("core/team/robot.py",),  # RobotCore
    "clock": ("core/team/clock.py", "world/clock.py"),
    "receipt": ("core/team/receipt.py",),
    "book": ("core/team/planbook.py",),
    "proto": ("core/team/protocol.py",),
    "knowledge": ("core/planner/knowledge.py",),
    "hearsay": ("core/team/hearsay.py",),
    "refusals": ("core/team/refusals.py",),
    "relays": ("core/team/relays.py",),
    "commits": ("core/team/commits.py",),
    "token": ("core/team/token_rounds.py",),
    "bidding": ("core/team/bidding.py",),
    "failures": ("core/team/failures.py",),
}
#: In tests, names as common as ``clock`` or ``book`` hold fakes: only these are checked there,
#: and only reached through an attribute (``m.team.t = ...``, ``sim.core.x = ...``).
TEST_HOLDERS = ("team", "core")


def _targets(node: ast.AST) -> list[ast.expr]:
    if isinstance(node, ast.Assign):
        found = list(node.targets)
    elif isinstance(node, ast.AugAssign | ast.AnnAssign):
        found = [node.target]
    else:
        return []
    out = []
    while found:
        t = found.pop()
        if isinstance(t, ast.Tuple | ast.List):
            found += t.elts
        elif isinstance(t, ast.Starred):
            found.append(t.value)
        else:
            out.append(t)
    return out


def _aliases(scope: ast.AST, holders: dict[str, tuple[str, ...]]) -> dict[str, str]:
    """``local -> holder`` for ``local = x.<holder>`` (also ``a, b = x.h1, x.h2``) in a scope."""
    out = {}
    for node in ast.walk(scope):
        if not isinstance(node, ast.Assign):
            continue
        for target in node.targets:
            pairs = [(target, node.value)]
            if isinstance(target, ast.Tuple) and isinstance(node.value, ast.Tuple):
                pairs = list(zip(target.elts, node.value.elts, strict=False))
            for name, value in pairs:
                if (isinstance(name, ast.Name) and isinstance(value, ast.Attribute)
                        and value.attr in holders):
                    out[name.id] = value.attr
    return out


def outside_writes(root: Path) -> list[str]:
    """Every assignment to an attribute of a held instance outside its owner's modules."""
    files = [(p, False) for top in {p.split(".")[0] for layer in LAYERS for p in layer}
             for p in sorted((root / top).rglob("*.py"))]
    files += [(p, True) for p in sorted((root / "tests").rglob("*.py"))]
    bad = set()
    for path, in_tests in files:
        rel = path.relative_to(root).as_posix()
        holders = {h: mods for h, mods in HOLDERS.items()
                   if rel not in mods and (not in_tests or h in TEST_HOLDERS)}
        tree = ast.parse(path.read_text(), rel)
        scopes = [tree, *(n for n in ast.walk(tree)
                          if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef))]
        for scope in scopes:
            aliases = {} if in_tests else _aliases(scope, holders)
            for node in ast.walk(scope):
                for t in _targets(node):
                    if not isinstance(t, ast.Attribute):
                        continue
                    v = t.value
                    held = (v.attr if isinstance(v, ast.Attribute) and v.attr in holders
                            else None if in_tests or not isinstance(v, ast.Name)
                            else aliases.get(v.id, v.id if v.id in holders else None))
                    if held is not None:
                        bad.add(f"{rel}:{node.lineno}: {ast.unparse(t)} written outside "
                                f"{', '.join(HOLDERS[held])}")
    return sorted(bad)


def test_no_field_is_written_from_outside_its_owner() -> None:
    assert outside_writes(ROOT) == []


def test_planted_writes_from_outside_fail(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    shutil.copytree(ROOT / "tests", root / "tests",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for rel, code in [
            ("agent/robot.py", "\n\ndef _f(robot):\n    robot.core.team.t = 1.0\n"),
            ("ringfence/simteam.py", "\n\ndef _g(core):\n    core.team.service = print\n"),
            ("core/team/robot.py", "\n\ndef _h(rc):\n    c, team = rc.clock, rc.team\n"
                                   "    team.k, c.state_k = 3, None\n"),
            ("tests/unit/test_receipt.py", "\n\ndef _i(sim):\n    sim.team.started = True\n")]:
        f = root / rel
        f.write_text(f.read_text() + code)
    got = "\n".join(outside_writes(root))
    for write in ("agent/robot.py:", "robot.core.team.t", "core.team.service", "team.k",
                  "c.state_k", "tests/unit/test_receipt.py:", "sim.team.started"):
        assert write in got, write
