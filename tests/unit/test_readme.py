"""The README is an entrance and docs/ its library: short, the two set-up commands first, and
every link, repo path and module the pages name exists (so a move of the code that leaves a
page behind fails here)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]

#: Paths the pages name that other branches of issue 15 are creating right now (the planned
#: modules of docs/architecture.md). Empty it once they are merged: a listed path that exists
#: fails below, so the list only shrinks.
PENDING: set[str] = set()

#: Top-level names a repo path starts with (a token starting elsewhere is no repo path: a key
#: expression, a run directory, a system file).
TOP_DIRS = {"agent", "bench", "configs", "core", "docs", "ringfence", "runtime", "scripts",
            "tests", "viz", "world", ".ci"}
TOP_FILES = {"Dockerfile", "Makefile", "README.md", "compose.yaml", "pyproject.toml"}
PACKAGES = ("agent", "core", "ringfence", "runtime", "viz", "world")
PLACEHOLDER = re.compile(r"[<>*{}|]|\.\.\.")

FENCE = re.compile(r"^```.*?^```", re.S | re.M)
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
CODE = re.compile(r"`([^`\n]+(?:\n[^`\n]+)?)`")  # (a span may wrap once)
DOTTED = re.compile(rf"^(?:{'|'.join(PACKAGES)})(?:\.[A-Za-z_]\w*)+$")


def prose(text: str) -> str:
    """The page without its fenced code blocks."""
    return FENCE.sub("", text)


def slugs(text: str) -> set[str]:
    """GitHub's anchors of a page's headings."""
    out: set[str] = set()
    for line in prose(text).splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        base = re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-")
        slug, n = base, 0
        while slug in out:
            n += 1
            slug = f"{base}-{n}"
        out.add(slug)
    return out


def path_tokens(text: str) -> set[str]:
    """Repo paths named in backticks or in code blocks (placeholders such as ``<id>`` skipped)."""
    spans = [c.replace("\n", " ") for c in CODE.findall(prose(text))]
    spans += [b for block in FENCE.findall(text) for b in block.splitlines()[1:-1]]
    out = set()
    for span in spans:
        for tok in span.split():
            tok = tok.strip("`'\",:;()[]").removeprefix("./")
            if not tok or PLACEHOLDER.search(tok) or "://" in tok:
                continue
            if tok in TOP_FILES or ("/" in tok and tok.split("/")[0] in TOP_DIRS):
                out.add(tok.rstrip("/") if tok != "/" else tok)
    return out


def scenario_fields() -> set[str]:
    """``table.field`` of the shipped scenarios (``world.dt`` is a field, not a module)."""
    out = set()
    for f in (ROOT / "configs").glob("*.toml"):
        for table, body in tomllib.loads(f.read_text()).items():
            if isinstance(body, dict):
                out |= {f"{table}.{k}" for k in body}
    return out


def module_tokens(text: str) -> set[str]:
    """Dotted names of our own modules (``core.team.pacing.TickPhase``) named in backticks."""
    fields = scenario_fields()
    names = {re.sub(r"\(.*\)$", "", c) for c in CODE.findall(prose(text))}  # (a call's name)
    return {s for s in names if DOTTED.match(s) and s not in fields}


def resolve(dotted: str) -> str | None:
    """Why a dotted name does not resolve to a module and names defined in it (None: it does)."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        base = ROOT.joinpath(*parts[:cut])
        for f in (base.with_suffix(".py"), base / "__init__.py"):
            if f.is_file():
                src = f.read_text()
                for name in parts[cut:]:
                    defined = rf"^\s*(?:def|class)\s+{name}\b|^\s*{name}\s*(?::|=)"
                    if not re.search(defined, src, re.M):
                        return f"{name} is not defined in {f.relative_to(ROOT)}"
                return None
    return "no such module"


def test_readme_is_an_entrance() -> None:
    lines = README.read_text().splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines; move detail to docs/"


def test_the_first_code_block_sets_everything_up() -> None:
    first = FENCE.search(README.read_text())
    assert first is not None, "README.md has no code block"
    commands = [ln.split("#")[0].strip() for ln in first.group(0).splitlines()[1:-1]]
    assert "make demo" in commands and "make test" in commands, commands


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_relative_link_exists(page: Path) -> None:
    text = page.read_text()
    bad = []
    for target in LINK.findall(prose(text)):
        if re.match(r"^[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in slugs(dest.read_text()):
            bad.append(f"{target}: no heading #{anchor}")
    assert bad == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_repo_path_exists(page: Path) -> None:
    named = path_tokens(page.read_text())
    missing = sorted(p for p in named - PENDING if not (ROOT / p).exists())
    assert missing == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_module_name_resolves(page: Path) -> None:
    bad = {}
    for name in sorted(module_tokens(page.read_text())):
        path = name.replace(".", "/") + ".py"
        why = None if path in PENDING else resolve(name)
        if why:
            bad[name] = why
    assert bad == {}


def test_the_layer_table_names_real_modules() -> None:
    """docs/architecture.md names a package's modules bare (``cli.py``): each is in it."""
    missing = []
    for row in (ROOT / "docs" / "architecture.md").read_text().splitlines():
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        pkg = CODE.findall(cells[1]) if len(cells) == 3 else []
        if not pkg or not pkg[0].endswith("/"):
            continue
        for name in CODE.findall(cells[2]):
            if re.fullmatch(r"\w+(\.py|/)", name) and not (ROOT / pkg[0] / name).exists():
                missing.append(pkg[0] + name)
    assert missing == []


def test_pending_paths_are_still_pending_and_named() -> None:
    landed = sorted(p for p in PENDING if (ROOT / p).exists())
    assert landed == [], f"these exist now: remove them from PENDING in {__file__}"
    named = set().union(*(path_tokens(p.read_text()) for p in PAGES))
    assert sorted(PENDING - named) == [], "PENDING lists paths no page names"


def test_the_checks_catch_what_they_claim(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text("# A title\n\nSee [x](gone.md), [y](#a-title), [z](#nope), `core/gone.py`,"
                    " `runs/<id>/x`, `core.model.mission.no_such`, `core.model.mission.team_view`"
                    ".\n\n```sh\nscripts/gone.sh --flag\n```\n")
    text = page.read_text()
    assert slugs(text) == {"a-title"}
    assert LINK.findall(prose(text)) == ["gone.md", "#a-title", "#nope"]
    assert path_tokens(text) == {"core/gone.py", "scripts/gone.sh"}
    assert resolve("core.model.mission.no_such") is not None
    assert resolve("core.model.mission.team_view") is None
    assert resolve("core.nothing_here") is not None
