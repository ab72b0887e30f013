"""``hvbta demo``: the quickstart. API, a worker and the viewer on the embedded default, two plans.

It migrates the SQLite database in the data directory (fresh or from an earlier run),
starts the API (``hvbta serve``'s children: the API, one plan worker, the viewer when
installed) with API keys off and on this machine only, imports two bundled scenarios
(the paper's Table I and a generated construction site of 30 robots and 60 tasks),
requests a plan for each over HTTP, follows them over Server-Sent Events, prints who
does what with the sum of costs and the makespan, and the URLs of the dashboard, the
API docs and the viewer. Then it keeps serving until Ctrl-C. Logs go to stderr at
WARNING unless ``HVBTA_LOG_LEVEL`` says otherwise.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import click

from app.config import PROJECT_ROOT

SCENARIOS = ("table-1.json", "construction-30x60.json")
DATA = PROJECT_ROOT / "app" / "engine" / "data"
LOOPBACK = ("127.0.0.1", "localhost", "::1")
SHOW_ROBOTS = 8
SHOW_TASKS = 4
START_TIMEOUT_S = 90.0


@dataclass
class DemoRun:
    """The demo's HTTP part, run in a thread while the main thread supervises the children."""

    base: str
    time_limit: float
    lines: list[str] = field(default_factory=list)
    plans: list[dict[str, Any]] = field(default_factory=list)
    error: str | None = None
    done: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        try:
            self._run()
        except Exception as exc:  # noqa: BLE001 - reported by the main thread
            self.error = f"{type(exc).__name__}: {exc}"
        finally:
            self.done.set()

    def _run(self) -> None:
        import httpx

        with httpx.Client(base_url=self.base, timeout=30) as client:
            _wait_healthy(client)
            for name in SCENARIOS:
                document = json.loads((DATA / name).read_text())
                site = _ok(client.post("/v1/sites/import", json=document), 201)
                plan = _ok(client.post(f"/v1/sites/{site['id']}/plans", json={"options": {"time_limit_s": self.time_limit}}), 202)
                _follow(client, plan["id"], self.time_limit * 2 + 60)
                plan = _ok(client.get(f"/v1/plans/{plan['id']}"), 200)
                self.plans.append(plan)
                self.lines += summary(site, document, plan)


def _ok(response: Any, status: int) -> dict[str, Any]:
    if response.status_code != status:
        raise RuntimeError(f"{response.request.method} {response.request.url.path} answered {response.status_code}: {response.text[:500]}")
    return response.json()


def _wait_healthy(client: Any) -> None:
    import httpx

    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        try:
            if client.get("/v1/health", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            raise RuntimeError(f"the API did not answer /v1/health within {START_TIMEOUT_S:g} s")
        time.sleep(0.2)


def _follow(client: Any, plan_id: int, timeout: float) -> None:
    """Read the plan's events until its final status (bounded by ``timeout``)."""
    deadline = time.monotonic() + timeout
    with client.stream("GET", f"/v1/plans/{plan_id}/events", timeout=timeout) as stream:
        for line in stream.iter_lines():
            if line.startswith("data:") and json.loads(line[5:]).get("status") in ("succeeded", "failed", "cancelled"):
                return
            if time.monotonic() > deadline:
                break
    raise RuntimeError(f"plan {plan_id} did not finish within {timeout:g} s")


def summary(site: dict[str, Any], document: dict[str, Any], plan: dict[str, Any]) -> list[str]:
    """A few lines on one plan: outcome, who does what, sum of costs and makespan."""
    result = plan.get("result") or {}
    seconds = (result.get("metrics") or {}).get("stage_seconds", {}).get("total")
    took = f" in {seconds:.2f} s" if isinstance(seconds, int | float) else ""
    lines = [f"{site['name']} (site {site['id']}, {len(document['robots'])} robots × {len(document['tasks'])} tasks): "
             f"plan {plan['id']} {plan['status'].upper() if plan['status'] != 'succeeded' else 'succeeded'}{took}"]
    if plan["status"] != "succeeded":
        lines.append(f"  {(plan.get('error') or {}).get('detail', 'no detail')}")
        return lines
    assignment: dict[str, list[str]] = result.get("assignment") or {}
    for robot, tasks in list(assignment.items())[:SHOW_ROBOTS]:
        more = f" (+{len(tasks) - SHOW_TASKS} more)" if len(tasks) > SHOW_TASKS else ""
        lines.append(f"  {robot} → {' → '.join(tasks[:SHOW_TASKS])}{more}")
    if len(assignment) > SHOW_ROBOTS:
        lines.append(f"  … and {len(assignment) - SHOW_ROBOTS} more robots (GET /v1/plans/{plan['id']})")
    idle = [u["robot"] for u in result.get("unassigned_robots") or []]
    if idle:
        lines.append(f"  idle: {', '.join(idle[:SHOW_ROBOTS])}{' …' if len(idle) > SHOW_ROBOTS else ''}")
    left = result.get("unassigned_tasks") or []
    if left:
        lines.append(f"  unassigned tasks: {len(left)} (reasons in the plan)")
    metrics = result.get("metrics") or {}
    lines.append(f"  sum of costs {metrics.get('sum_of_costs')}, makespan {metrics.get('makespan')}")
    return lines


@click.command()
@click.option("--data-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Where the demo's SQLite database and queue live (default HVBTA_DATA_DIR, ./var); fresh or reused.")
@click.option("--host", default="127.0.0.1", show_default=True, help="Address of the API (this machine only).")
@click.option("--port", type=click.IntRange(1, 65535), default=None, help="Port of the API (default HVBTA_PORT, 8000).")
@click.option("--viewer-port", type=click.IntRange(1, 65535), default=None,
              help="Port of the viewer (default HVBTA_VIEWER_PORT, 8080).")
@click.option("--viewer/--no-viewer", default=True, show_default=True, help="Also run `hvbta viewer`.")
@click.option("--time-limit", type=click.FloatRange(0.1, 3600), default=30.0, show_default=True,
              help="Seconds for each plan's path stage.")
def demo(data_dir: Path | None, host: str, port: int | None, viewer_port: int | None,
         viewer: bool, time_limit: float) -> None:
    """Run the quickstart: API, worker and viewer on the embedded default, two plans, their summary."""
    from app.cli.db import quiet_alembic
    from app.cli.serve import children, viewer_wanted
    from app.cli.worker import quiet_huey, settings_or_exit
    from app.db import migrate
    from app.jobs.supervisor import Supervisor, env_with, port_problem
    from app.logs import configure_logging

    if host not in LOOPBACK:
        raise click.BadParameter("the demo runs without API keys (HVBTA_AUTH=off), so it only listens on this "
                                 f"machine: use one of {', '.join(LOOPBACK)}", param_hint="--host")
    base_settings = settings_or_exit()
    data = (data_dir or base_settings.data_dir).resolve()
    if data.exists() and not data.is_dir():
        raise click.BadParameter(f"{data} is not a directory", param_hint="--data-dir")
    port = port or base_settings.port
    viewer_port = viewer_port or base_settings.viewer_port
    overrides = {"HVBTA_DATA_DIR": str(data), "HVBTA_DATABASE_URL": "", "HVBTA_QUEUE_URL": "", "HVBTA_AUTH": "off",
                 "HVBTA_HOST": host, "HVBTA_PORT": str(port), "HVBTA_VIEWER_HOST": host,
                 "HVBTA_VIEWER_PORT": str(viewer_port)}
    env = env_with(overrides | {"HVBTA_LOG_LEVEL": os.environ.get("HVBTA_LOG_LEVEL", "WARNING")})
    settings = base_settings.model_copy(update={"data_dir": data, "database_url": "", "queue_url": "", "auth": "off",
                                                "host": host, "port": port, "viewer_host": host, "viewer_port": viewer_port,
                                                "log_level": env["HVBTA_LOG_LEVEL"]})
    configure_logging(settings)
    quiet_huey(settings.log_level)

    try:
        data.mkdir(parents=True, exist_ok=True)
        with quiet_alembic():
            migrate(settings.effective_database_url)
    except Exception as exc:  # noqa: BLE001
        raise click.ClickException(f"cannot prepare the demo database in {data}: {type(exc).__name__}: {exc}") from None
    problem = port_problem(host, port)
    if problem:
        raise click.ClickException(f"{problem}: choose another with --port")
    start_viewer, viewer_note = viewer_wanted(settings, viewer)

    say = click.echo
    say(f"HVBTA demo: embedded SQLite database and huey queue in {data} (no API keys: this machine only)")
    say("starting the API, a plan worker" + (" and the viewer" if start_viewer else "") + " …")
    run = DemoRun(base=f"http://{host}:{port}", time_limit=time_limit)
    reported = False

    def tick(supervisor: Supervisor) -> None:
        nonlocal reported
        if reported or not run.done.is_set():
            return
        reported = True
        if run.error:
            say(f"demo failed: {run.error}", err=True)
            supervisor.exit_code = 1
            supervisor.signals.append(signal.SIGTERM)
            return
        say("")
        for line in run.lines:
            say(line)
        say("")
        say(f"Dashboard  http://{host}:{port}/")
        say(f"API docs   http://{host}:{port}/v1/docs")
        say(f"Viewer     {viewer_note}")
        urls = [f"http://{host}:{port}/v1/plans/{plan['id']}" for plan in run.plans]
        say(f"Plans      {', '.join(urls)}")
        say("Serving until Ctrl-C.")
        sys.stdout.flush()

    kids = children(settings, host=host, port=port, workers=1, plan_workers=1, viewer=start_viewer, env=env)
    supervisor = Supervisor(kids, stop_timeout=settings.shutdown_grace_seconds + 15, on_tick=tick)
    threading.Thread(target=run.run, name="demo", daemon=True).start()
    code = supervisor.run()
    say("demo stopped")
    sys.exit(code)
