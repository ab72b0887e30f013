"""The engine is a pure library: no web, database, queue, viewer or network library, and no other
part of the app (in particular not app.llm, which implements the engine's LLM interfaces)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ENGINE = ROOT / "app" / "engine"
ALLOWED_THIRD_PARTY = {"numpy", "scipy", "pydantic", "pydantic_core", "yaml"}
FORBIDDEN = {"fastapi", "starlette", "sqlmodel", "sqlalchemy", "alembic", "huey", "redis", "viser", "uvicorn", "psycopg",
             "litellm", "openai", "httpx", "httpcore", "requests", "aiohttp", "urllib3", "websockets", "grpc"}
# standard-library modules that open connections
NETWORK_STDLIB = ("socket", "ssl", "socketserver", "http.client", "http.server", "http.cookiejar", "urllib.request",
                  "ftplib", "smtplib", "poplib", "imaplib", "nntplib", "telnetlib", "xmlrpc", "asyncio", "selectors")


def module_name(path: Path, root: Path) -> str:
    """``app/engine/schedule/dispatch.py`` → ``app.engine.schedule.dispatch`` (``__init__`` → the package)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path, root: Path = ROOT) -> set[str]:
    """Every module ``path`` imports, as an absolute dotted name: anywhere in the file (inside
    functions too), relative imports resolved against the file's package, ``from X import a``
    counted as ``X`` and ``X.a`` (``a`` may be a submodule), and ``importlib.import_module`` /
    ``__import__`` calls with a literal name."""
    tree = ast.parse(path.read_text(), filename=str(path))
    module = module_name(path, root)
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)] if node.level > 1 else list(package)
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target:
                names.add(target)
            names |= {f"{target}.{alias.name}" if target else alias.name for alias in node.names if alias.name != "*"}
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and ((isinstance(node.func, ast.Name) and node.func.id in ("__import__", "import_module"))
                   or (isinstance(node.func, ast.Attribute) and node.func.attr == "import_module"))):
            names.add(node.args[0].value)
    return names


def under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def outside_the_engine(name: str) -> bool:
    """An app module other than app.engine's (``app`` itself is only the namespace)."""
    return under(name, "app") and name != "app" and not under(name, "app.engine")


def offenders(check, root: Path = ROOT, engine: Path = ENGINE) -> dict[str, list[str]]:
    out = {}
    for path in sorted(engine.rglob("*.py")):
        bad = sorted(n for n in imported_modules(path, root) if check(n))
        if bad:
            out[str(path.relative_to(root))] = bad
    return out


def bad_library(name: str) -> bool:
    root = name.split(".")[0]
    if root in FORBIDDEN:
        return True
    return root not in sys.stdlib_module_names and root not in ALLOWED_THIRD_PARTY and root != "app"


def network(name: str) -> bool:
    return any(under(name, m) for m in NETWORK_STDLIB) or name.split(".")[0] in FORBIDDEN


def test_engine_imports_only_its_allowed_libraries():
    assert offenders(bad_library) == {}


def test_engine_imports_no_network_library():
    assert offenders(network) == {}


def test_engine_imports_no_other_part_of_the_app():
    assert offenders(outside_the_engine) == {}


def test_nothing_in_the_engine_imports_app_llm():
    assert offenders(lambda n: under(n, "app.llm")) == {}


def test_the_scan_finds_every_kind_of_import(tmp_path):
    """The checks above can fail: a fake engine with one forbidden import of each kind."""
    fake = tmp_path / "app" / "engine"
    (fake / "schedule").mkdir(parents=True)
    (tmp_path / "app" / "__init__.py").write_text("")
    (fake / "__init__.py").write_text("from .. import llm\n")
    (fake / "ok.py").write_text("import json\nimport numpy as np\nfrom . import voting\nfrom .mapf.grid import Grid\n"
                                "from app.engine import profiles\n")
    (fake / "lazy.py").write_text("def f():\n    import litellm\n    return litellm\n")
    (fake / "net.py").write_text("from urllib.request import urlopen\nimport httpx\n")
    (fake / "schedule" / "x.py").write_text("from ...llm.client import LLMClient\nfrom ..voting import hybrid\n")
    (fake / "schedule" / "y.py").write_text("from ... import db\nimport app.models\n")
    (fake / "dyn.py").write_text("import importlib\nm = importlib.import_module('app.llm.stage')\n")
    assert offenders(bad_library, tmp_path, fake) == {"app/engine/lazy.py": ["litellm"], "app/engine/net.py": ["httpx"]}
    assert offenders(network, tmp_path, fake) == {"app/engine/lazy.py": ["litellm"],
                                                  "app/engine/net.py": ["httpx", "urllib.request",
                                                                        "urllib.request.urlopen"]}
    assert offenders(outside_the_engine, tmp_path, fake) == {
        "app/engine/__init__.py": ["app.llm"],
        "app/engine/dyn.py": ["app.llm.stage"],
        "app/engine/schedule/x.py": ["app.llm.client", "app.llm.client.LLMClient"],
        "app/engine/schedule/y.py": ["app.db", "app.models"],
    }
    assert set(offenders(lambda n: under(n, "app.llm"), tmp_path, fake)) == {
        "app/engine/__init__.py", "app/engine/dyn.py", "app/engine/schedule/x.py"}


def test_importing_the_whole_engine_loads_no_other_part_of_the_app_and_no_client():
    """At run time too (what an import pulls in transitively): a fresh interpreter imports every
    engine module and lists what it loaded."""
    modules = [module_name(p, ROOT) for p in sorted(ENGINE.rglob("*.py"))]
    script = ("import importlib, json, sys\n"
              f"for m in {modules!r}:\n    importlib.import_module(m)\n"
              "print(json.dumps(sorted(sys.modules)))\n")
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=300,
                         check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert "app.engine.pipeline" in loaded
    assert [m for m in loaded if outside_the_engine(m)] == []
    assert [m for m in loaded if m.split(".")[0] in FORBIDDEN] == []


def test_every_registered_command_imports():
    import click

    from app.cli import BENCHMARKS, COMMANDS, bench, main

    ctx = click.Context(main)
    for name in COMMANDS:
        assert isinstance(main.get_command(ctx, name), click.Command), name  # raises if its module is missing or broken
    for name in BENCHMARKS:
        assert isinstance(bench.get_command(click.Context(bench), name), click.Command), name
