"""``hvbta serve``, ``hvbta migrate``, ``hvbta keys``, the Docker healthcheck and the compose wiring."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
import yaml
from click.testing import CliRunner

from app.cli import main
from app.config import get_settings
from app.db import head_revision
from tests.conftest import ROOT, wait_until


@pytest.fixture
def sqlite_env(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv("HVBTA_DATA_DIR", str(tmp_path / "var"))
    monkeypatch.delenv("HVBTA_DATABASE_URL", raising=False)
    get_settings.cache_clear()
    yield tmp_path / "var"
    get_settings.cache_clear()


def test_keys_create_list_revoke(sqlite_env: Path):
    runner = CliRunner()
    created = runner.invoke(main, ["keys", "create", "--name", "site office", "--role", "manager"])
    assert created.exit_code == 0, created.output
    key = created.stdout.strip()
    assert re.fullmatch(r"hvbta_[A-Za-z0-9_-]{43}", key)
    assert "cannot be shown again" in created.stderr
    assert (sqlite_env / "hvbta.db").exists()
    listed = runner.invoke(main, ["keys", "list", "--format", "json"])
    rows = json.loads(listed.stdout)
    assert [(r["name"], r["role"], r["revoked"]) for r in rows] == [("site office", "manager", False)]
    assert key not in listed.stdout and rows[0]["prefix"] == key[:12]
    assert runner.invoke(main, ["keys", "revoke", str(rows[0]["id"])]).exit_code == 0
    assert "revoked" in runner.invoke(main, ["keys", "list"]).stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["keys", "create", "--name", "x", "--role", "owner"], "'owner' is not one of 'admin', 'manager'"),
        (["keys", "create", "--name", "  ", "--role", "admin"], "--name"),
        (["keys", "create", "--role", "admin"], "Missing option '--name'"),
        (["keys", "revoke", "0"], "KEY_ID"),
        (["keys", "revoke", "77"], "there is no key 77"),
        (["keys", "list", "--format", "xml"], "'xml' is not one of"),
        (["serve", "--port", "0"], "--port"),
        (["serve", "--workers", "0"], "--workers"),
        (["migrate", "--revision", "nope"], "--revision"),
    ],
)
def test_bad_cli_input_is_named(sqlite_env: Path, args: list[str], needle: str):
    result = CliRunner().invoke(main, args)
    assert result.exit_code != 0
    assert needle in result.output, result.output


def test_serve_on_bad_database_url_says_so(tmp_path, monkeypatch):
    monkeypatch.setenv("HVBTA_DATABASE_URL", "postgresql://nobody@127.0.0.1:1/none")
    get_settings.cache_clear()
    try:
        result = CliRunner().invoke(main, ["serve"])
    finally:
        get_settings.cache_clear()
    assert result.exit_code == 1 and "cannot reach the database" in result.output


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def dockerfile_healthcheck() -> list[str]:
    text = (ROOT / "Dockerfile").read_text()
    match = re.search(r"HEALTHCHECK[^\n]*\\\n\s*CMD (\[.*\])", text)
    assert match, "no HEALTHCHECK ... CMD [...] in the Dockerfile"
    command = json.loads(match.group(1))
    assert command[0] == "python"
    return [sys.executable, *command[1:]]


@pytest.mark.slow
def test_serve_migrates_sqlite_and_the_healthcheck_sees_it(tmp_path):
    port = free_port()
    env = os.environ | {"HVBTA_DATA_DIR": str(tmp_path / "var"), "HVBTA_PORT": str(port)}
    env.pop("HVBTA_DATABASE_URL", None)
    check = dockerfile_healthcheck()
    down = subprocess.run(check, env=env, capture_output=True, text=True, timeout=30)
    assert down.returncode == 1 and "Connection refused" in down.stderr
    server = subprocess.Popen([sys.executable, "-m", "app.cli", "serve"], env=env, cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        def passes() -> bool:
            assert server.poll() is None, server.stdout.read() if server.stdout else "hvbta serve exited"
            return subprocess.run(check, env=env, capture_output=True, text=True, timeout=30).returncode == 0

        wait_until(passes, what="the image's healthcheck to pass", every=0.3)
        health = httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=30).json()
        assert health["status"] == "ok" and health["database"] == "ok"
        assert httpx.get(f"http://127.0.0.1:{port}/v1/sites", timeout=30).status_code == 401
        assert (tmp_path / "var" / "hvbta.db").exists()
    finally:
        server.terminate()
        server.wait(timeout=20)


def test_dockerfile_is_slim_non_root_with_a_healthcheck():
    lines = [ln.strip() for ln in (ROOT / "Dockerfile").read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert lines[0] == "FROM python:3.11-slim"
    users = [ln.split()[1] for ln in lines if ln.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")
    assert any(ln.startswith("HEALTHCHECK ") for ln in lines)
    assert lines[-1] == 'CMD ["hvbta", "serve"]'
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert {".git", ".venv", "var"} <= set(ignored)


def test_compose_wires_postgres_migrate_and_api():
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = compose["services"]
    assert set(services) >= {"postgres", "migrate", "api"}
    assert services["postgres"]["healthcheck"]["test"][:2] == ["CMD", "pg_isready"]
    assert services["migrate"]["command"] == ["hvbta", "migrate"]
    assert services["migrate"]["depends_on"] == {"postgres": {"condition": "service_healthy"}}
    assert services["api"]["depends_on"] == {"postgres": {"condition": "service_healthy"},
                                             "migrate": {"condition": "service_completed_successfully"}}
    assert services["api"]["healthcheck"]["test"] == ["CMD", "python", "-m", "app.api.healthcheck"]
    for name in ("migrate", "api"):
        url = services[name]["environment"]["HVBTA_DATABASE_URL"]
        assert url.startswith("postgresql://hvbta:") and "@postgres:5432/hvbta" in url
    assert services["api"]["environment"]["HVBTA_HOST"] == "0.0.0.0"
    assert services["api"]["command"][:2] == ["hvbta", "serve"]


@pytest.mark.postgres
def test_compose_migrate_command_works_on_postgres(postgres_url: str):
    """The migrate service's command, run directly with its environment pointed at this run's server."""
    import psycopg

    from tests.conftest import POSTGRES_ADMIN_URL

    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    service = compose["services"]["migrate"]
    name = postgres_url.rsplit("/", 1)[1] + "_compose"
    with psycopg.connect(POSTGRES_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}"')
        conn.execute(f'CREATE DATABASE "{name}"')
    try:
        url = POSTGRES_ADMIN_URL.rsplit("/", 1)[0].replace("postgresql://", "postgres://", 1) + "/" + name
        env = os.environ | {k: str(v) for k, v in service["environment"].items()} | {"HVBTA_DATABASE_URL": url}
        command = [sys.executable, "-m", "app.cli", *service["command"][1:]]
        done = subprocess.run(command, env=env, cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stdout + done.stderr
        assert f"is at revision {head_revision()}" in done.stdout
        ready = subprocess.run(["pg_isready", "-h", "127.0.0.1", "-p", "5432"], capture_output=True, timeout=30)
        assert ready.returncode == 0
        with psycopg.connect(POSTGRES_ADMIN_URL.rsplit("/", 1)[0] + "/" + name) as conn:
            tables = {r[0] for r in conn.execute("SELECT tablename FROM pg_tables WHERE schemaname = 'public'")}
        assert {"sites", "robots", "tasks", "api_keys", "alembic_version"} <= tables
    finally:
        with psycopg.connect(POSTGRES_ADMIN_URL, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.mark.postgres
def test_keys_on_an_unmigrated_postgres_database_say_how_to_fix_it(postgres_url: str, monkeypatch):
    import psycopg

    from tests.conftest import POSTGRES_ADMIN_URL

    name = postgres_url.rsplit("/", 1)[1] + "_empty"
    with psycopg.connect(POSTGRES_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}"')
        conn.execute(f'CREATE DATABASE "{name}"')
    monkeypatch.setenv("HVBTA_DATABASE_URL", postgres_url.rsplit("/", 1)[0] + "/" + name)
    get_settings.cache_clear()
    try:
        result = CliRunner().invoke(main, ["keys", "create", "--name", "x", "--role", "admin"])
    finally:
        get_settings.cache_clear()
        with psycopg.connect(POSTGRES_ADMIN_URL, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
    assert result.exit_code == 1
    assert f"at revision none, not {head_revision()}: run `hvbta migrate`" in result.output
