"""The code and the documentation speak of the product only.

No issue numbers, no "the brief", no "this session", no story of a shared machine (a
benchmark may state its load beside the figure: "load 8 on 2 cores"), no commit ids: the
reader of the product has none of them. Scanned: ``app/``, ``docs/`` (Markdown),
``migrations/``, ``README.md`` and ``static/`` (JavaScript, HTML, CSS; not the vendored
libraries). Each hit is reported as ``file:line: text``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator
from pathlib import Path

from tests.conftest import ROOT

FORBIDDEN = [re.compile(p, re.IGNORECASE) for p in (
    r"\bissues? #?\d+",
    r"\bthis session\b",
    r"\bshared (\S+ ){0,2}(machine|host)\b",  # "the shared machine", "a shared 2-core host"
    r"\bother engineers\b",
    r"\bthe brief\b",
    r"\blater issues\b",
    r"\bnext issues\b",
    r"\bcommit\s+[0-9a-f]{7,40}\b",
)]

SCANNED: dict[str, tuple[str, ...]] = {  # folder (or file) → the suffixes read there
    "app": (".py", ".md", ".html", ".js", ".css", ".txt", ".json", ".yml", ".yaml"),
    "docs": (".md",),
    "migrations": (".py", ".mako", ".md"),
    "README.md": (".md",),
    "static": (".js", ".html", ".css"),
}

NOT_OURS = ("static/js/vendor/",)  # third-party libraries, as their authors ship them



def files(root: Path = ROOT) -> Iterator[Path]:
    """The scanned files under ``root``, in a stable order."""
    for name, suffixes in SCANNED.items():
        top = root / name
        candidates: Iterable[Path] = [top] if top.is_file() else sorted(top.rglob("*"))
        for path in candidates:
            rel = path.relative_to(root).as_posix()
            if path.is_file() and path.suffix in suffixes and not rel.startswith(NOT_OURS):
                yield path


def hits(paths: Iterable[Path], root: Path = ROOT) -> list[str]:
    """``file:line: text`` for every line of ``paths`` that matches a forbidden pattern."""
    found = []
    for path in paths:
        rel = path.relative_to(root).as_posix()
        for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
            if any(p.search(line) for p in FORBIDDEN):
                found.append(f"{rel}:{number}: {line.strip()}")
    return found


def test_code_and_docs_speak_of_the_product_only():
    scanned = list(files())
    assert len(scanned) > 100  # the scan reads the tree (a wrong root would find nothing)
    found = hits(scanned)
    assert not found, "words of the process, not of the product:\n" + "\n".join(found)


def test_the_scanner_finds_each_kind_of_phrase(tmp_path: Path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "app" / "jobs").mkdir(parents=True)
    (tmp_path / "static" / "js" / "vendor").mkdir(parents=True)
    (tmp_path / "docs" / "plans.md").write_text(
        "# Plans\n\nQueued plans wait.\nAs the Brief says, plans wait (Issue #12).\n"
        "Measured in this session on the shared machine.\nFixed in commit 1f9ddc4.\n"
        "On a shared 2-core host with other engineers' jobs.\n"
        "Left for later issues; see the next issues.\nAn issue with the site stays a product word.\n")
    (tmp_path / "app" / "jobs" / "job.py").write_text('"""Plans as jobs (issue 5)."""\n')
    (tmp_path / "static" / "js" / "vendor" / "lib.js").write_text("// fixed in issue 7\n")  # not ours: not read
    (tmp_path / "docs" / "notes.txt").write_text("issue 3\n")  # not Markdown: not read
    found = hits(files(tmp_path), tmp_path)
    assert found == [
        "app/jobs/job.py:1: \"\"\"Plans as jobs (issue 5).\"\"\"",
        "docs/plans.md:4: As the Brief says, plans wait (Issue #12).",
        "docs/plans.md:5: Measured in this session on the shared machine.",
        "docs/plans.md:6: Fixed in commit 1f9ddc4.",
        "docs/plans.md:7: On a shared 2-core host with other engineers' jobs.",
        "docs/plans.md:8: Left for later issues; see the next issues.",
    ], found
