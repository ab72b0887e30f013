"""app/engine must not import the web, database, queue or viewer libraries."""

from __future__ import annotations

import ast
from pathlib import Path

ENGINE = Path(__file__).resolve().parent.parent / "app" / "engine"
ALLOWED_THIRD_PARTY = {"numpy", "scipy", "pydantic", "pydantic_core", "yaml"}
FORBIDDEN = {"fastapi", "starlette", "sqlmodel", "sqlalchemy", "alembic", "huey", "redis", "viser", "uvicorn", "psycopg"}


def imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    roots: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


def test_engine_imports_only_its_allowed_libraries():
    import sys

    stdlib = set(sys.stdlib_module_names)
    offenders = {}
    for path in ENGINE.rglob("*.py"):
        bad = {r for r in imported_roots(path) if r in FORBIDDEN or (r not in stdlib and r not in ALLOWED_THIRD_PARTY and r != "app")}
        # litellm is the one optional client, imported lazily inside app/engine/llm.py
        if path.name == "llm.py":
            bad.discard("litellm")
        if bad:
            offenders[str(path.relative_to(ENGINE))] = sorted(bad)
    assert not offenders, offenders


def test_every_registered_command_imports():
    import click

    from app.cli import BENCHMARKS, COMMANDS, bench, main

    ctx = click.Context(main)
    for name in COMMANDS:
        assert isinstance(main.get_command(ctx, name), click.Command), name  # raises if its module is missing or broken
    for name in BENCHMARKS:
        assert isinstance(bench.get_command(click.Context(bench), name), click.Command), name
