"""docker-compose.yml, read as Compose reads it: the services, their health, settings and command
lines (parsed by the real CLI); the worker's command and healthcheck run for real."""

from __future__ import annotations

import importlib.util
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlsplit

import pytest
import yaml

from app.config import Settings
from app.jobs.healthcheck import check
from tests.conftest import ROOT, wait_until
from tests.jobs.conftest import FAST_ENV


def compose() -> dict:
    """docker-compose.yml as Compose reads it: anchors merged, ``${NAME:-default}`` at its default."""
    text = re.sub(r"\$\{(\w+):-([^}]*)\}", lambda m: m.group(2), (ROOT / "docker-compose.yml").read_text())
    assert "${" not in text, "a variable without a default"
    return yaml.safe_load(text)


APP_SERVICES = ("migrate", "api", "worker", "viewer")  # the services of our image (the others are stock images)


def cli(argv: list[str]) -> tuple[str, dict]:
    """The subcommand and its parsed options of an ``hvbta …`` command line, parsed by the real CLI
    (a usage error raises): ``("serve", {"plan_workers": 0, …})``."""
    import click

    from app.cli import main

    assert argv[0] == "hvbta", argv  # the console script of pyproject.toml (``hvbta = "app.cli:main"``)
    ctx = click.Context(main, info_name="hvbta")  # the group itself takes no options here
    name, command, rest = main.resolve_command(ctx, list(argv[1:]))
    assert isinstance(command, click.Command) and name is not None
    with command.make_context(name, rest, parent=ctx) as sub:
        return name, sub.params


def published(ports: list[str]) -> list[tuple[str, int, int]]:
    """``(host address, host port, container port)`` of Compose's short port syntax."""
    out = []
    for entry in ports:
        parts = str(entry).split(":")
        address, host_port, container_port = ([""] * (3 - len(parts)) + parts)
        out.append((address, int(host_port), int(container_port)))
    return out


def settings_of(service: dict) -> Settings:
    """The service's ``HVBTA_*`` environment as Settings (raises on a wrong value)."""
    env = service.get("environment", {})
    return Settings(_env_file=None, **{k.removeprefix("HVBTA_").lower(): v for k, v in env.items() if k.startswith("HVBTA_")})


def test_every_service_is_there_and_each_long_running_one_checks_its_health():
    doc = compose()
    services = doc["services"]
    assert set(services) >= {"postgres", "redis", *APP_SERVICES}
    for name, service in services.items():
        if service.get("restart") == "no":  # a one-shot job (migrate): no health, others wait for it to succeed
            assert "healthcheck" not in service, name
            continue
        test = service["healthcheck"]["test"]
        assert test[0] == "CMD" and len(test) > 1, (name, test)
        assert service["restart"] == "unless-stopped", name
    for name, service in services.items():  # whatever a service waits for can be waited for
        for other, wait in service.get("depends_on", {}).items():
            assert other in services, (name, other)
            if wait["condition"] == "service_healthy":
                assert "healthcheck" in services[other], (name, other)
            else:
                assert wait["condition"] == "service_completed_successfully" and services[other]["restart"] == "no"
    used = {v.split(":")[0] for s in services.values() for v in s.get("volumes", []) if not v.startswith((".", "/"))}
    assert used == set(doc["volumes"])  # every named volume declared, and no declared one unused


def test_the_app_services_run_one_image_with_valid_settings_on_the_compose_servers():
    services = compose()["services"]
    pg = services["postgres"]["environment"]
    for name in APP_SERVICES:
        service = services[name]
        assert service["image"] == "hvbta:latest" and service["build"] == ".", name  # one image for all
        settings = settings_of(service)
        url = urlsplit(settings.database_url)
        assert (url.hostname, url.port, url.path.lstrip("/")) == ("postgres", 5432, pg["POSTGRES_DB"]), name
        assert (url.username, url.password) == (pg["POSTGRES_USER"], pg["POSTGRES_PASSWORD"]), name
        assert urlsplit(settings.queue_url).hostname == "redis", name  # the queue is the redis service
        assert settings.log_format == "json"  # one object per line for the log collector
        needs = service["depends_on"]
        assert needs["postgres"] == {"condition": "service_healthy"}, name
        if name != "migrate":  # the schema is there before anything uses it
            assert needs["migrate"] == {"condition": "service_completed_successfully"}, name
    assert services["worker"]["depends_on"]["redis"] == {"condition": "service_healthy"}  # it takes plans from the queue


def test_the_command_lines_are_the_cli_s_and_split_the_work():
    services = compose()["services"]
    commands = {name: cli(services[name]["command"]) for name in APP_SERVICES}
    assert commands["migrate"][0] == "migrate"
    assert commands["worker"][0] == "worker"
    assert commands["viewer"][0] == "viewer"
    name, serve = commands["api"]
    # the API alone: plan workers, the viewer and migrations are services of their own
    assert name == "serve" and serve["plan_workers"] == 0 and serve["viewer"] is False and serve["auto_migrate"] is False


def test_the_ports_and_healthchecks_match_the_settings_of_each_service():
    services = compose()["services"]
    api, viewer, worker = services["api"], services["viewer"], services["worker"]
    api_settings, viewer_settings = settings_of(api), settings_of(viewer)
    assert api_settings.host == "0.0.0.0" and published(api["ports"]) == [("", api_settings.port, api_settings.port)]
    assert api["healthcheck"]["test"][1:3] == ["python", "-m"]
    assert importlib.util.find_spec(api["healthcheck"]["test"][3]) is not None  # app.api.healthcheck
    # the viewer has no authentication: it listens on the container's addresses, published on the host's loopback
    assert viewer_settings.viewer_host == "0.0.0.0"
    assert published(viewer["ports"]) == [("127.0.0.1", viewer_settings.viewer_port, viewer_settings.viewer_port)]
    probe = viewer["healthcheck"]["test"]
    assert probe[1:3] == ["python", "-c"] and f"('127.0.0.1', {viewer_settings.viewer_port})" in probe[3]
    compile(probe[3], "viewer healthcheck", "exec")
    assert worker["healthcheck"]["test"] == ["CMD", "python", "-m", "app.jobs.healthcheck"]
    # workers scale: no fixed name, no port; a stop leaves time to finish or hand back a plan
    assert "container_name" not in worker and "ports" not in worker
    grace = settings_of(worker).shutdown_grace_seconds
    assert float(worker["stop_grace_period"].rstrip("s")) >= grace + 5


def test_the_healthcheck_follows_the_health_file(tmp_path: Path):
    settings = Settings(worker_health_file=tmp_path / "alive", heartbeat_seconds=1, heartbeat_timeout_seconds=5)
    assert check(settings) == (False, f"{tmp_path / 'alive'}: no worker has started here")
    (tmp_path / "alive").write_text("w 1\n")
    assert check(settings)[0] is True
    old = time.time() - 60
    os.utime(tmp_path / "alive", (old, old))
    healthy, why = check(settings)
    assert not healthy and "more than HVBTA_HEARTBEAT_TIMEOUT_SECONDS" in why


@pytest.mark.slow
@pytest.mark.postgres
@pytest.mark.redis
def test_the_compose_worker_command_and_healthcheck_work(tmp_path: Path, module_postgres_url: str, redis_url: str,
                                                         redis_prefix: str):
    """The worker service's command and healthcheck, run with its environment pointed at this run's servers."""
    service = compose()["services"]["worker"]
    env = dict(os.environ) | {k: str(v) for k, v in service["environment"].items()} | FAST_ENV | {
        "HVBTA_DATABASE_URL": module_postgres_url, "HVBTA_QUEUE_URL": redis_url, "HVBTA_QUEUE_NAME": f"{redis_prefix}-compose",
        "HVBTA_WORKER_HEALTH_FILE": str(tmp_path / "health"), "PYTHONPATH": str(ROOT)}
    health = [sys.executable, *service["healthcheck"]["test"][2:]]
    assert subprocess.run(health, env=env, capture_output=True, timeout=30).returncode == 1  # nothing runs yet
    command = [sys.executable, "-m", "app.cli", *service["command"][1:]]
    proc = subprocess.Popen(command, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_until(lambda: proc.poll() is not None
                   or subprocess.run(health, env=env, capture_output=True, timeout=30).returncode == 0,
                   what="the worker to be healthy", every=0.3)
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        proc.send_signal(signal.SIGTERM)  # docker stop
        assert proc.wait(timeout=30) == 0
        assert '"message": "worker ' in proc.stderr.read()  # HVBTA_LOG_FORMAT=json: one object per line
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
