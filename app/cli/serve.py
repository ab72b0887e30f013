"""``hvbta serve``: the API, plan workers and the viewer together (the embedded default).

With ``--plan-workers 0 --no-viewer`` it is the API alone, in this process (what the
``api`` service of docker-compose runs). Otherwise this process supervises children
(:mod:`app.jobs.supervisor`): the API (``hvbta serve --plan-workers 0 --no-viewer``),
the plan workers (``hvbta worker``) and ``hvbta viewer``; so CPU-bound planning never runs
in the API's event loop. It prints the dashboard's, the API docs' and the viewer's URLs once.
Ctrl-C or SIGTERM stops them all cleanly (a running plan is handed back or finished, see
``docs/jobs.md``).
"""

from __future__ import annotations

import sys

import click

from app.config import Settings

DEFAULT_API_WORKERS = 2
"""API processes of ``hvbta serve``: with two, ``hvbta bench api`` answered ×1.4–3 the requests a
second of one on the 2-core test machine (docs/api.md, Benchmark); each has its own caches, which
stay correct across processes (docs/api.md, the read path)."""


def children(settings: Settings, *, host: str, port: int, workers: int, plan_workers: int,
             viewer: bool, env: dict[str, str] | None = None) -> list:
    """The API, ``plan_workers`` workers and (``viewer``) the viewer, as supervisor children."""
    from app.jobs.supervisor import Child, hvbta_command

    api = Child("api", hvbta_command("serve", "--host", host, "--port", str(port), "--workers", str(workers),
                                     "--plan-workers", "0", "--no-viewer", "--no-migrate"), env=env, critical=True)
    out = [api] + [Child(f"worker-{k + 1}", hvbta_command("worker", "--concurrency", "1"), env=env)
                   for k in range(plan_workers)]
    if viewer:
        out.append(Child("viewer", hvbta_command("viewer"), env=env))
    return out


def viewer_wanted(settings: Settings, requested: bool) -> tuple[bool, str]:
    """``(start it, why not)``: the viewer runs when asked for, installed, and its port is free."""
    from app.jobs.supervisor import port_problem

    if not requested:
        return False, "not started (--no-viewer)"
    if settings.viewer_port == 0:
        return True, "on a free port (see its `hvbta viewer: serving …` line)"
    problem = port_problem(settings.viewer_host, settings.viewer_port)
    if problem:
        return False, f"not started: {problem} (set HVBTA_VIEWER_PORT)"
    return True, settings.effective_viewer_url or ""


def urls_text(host: str, port: int, viewer_note: str, plan_workers: int) -> str:
    """The lines ``hvbta serve`` prints once: where the dashboard, the API docs and the viewer are."""
    shown = "127.0.0.1" if host in ("0.0.0.0", "::", "") else (f"[{host}]" if ":" in host else host)
    base = f"http://{shown}:{port}"
    return "\n".join([f"HVBTA serving with {plan_workers} plan worker(s) (Ctrl-C stops everything):",
                      f"  Dashboard  {base}/", f"  API docs   {base}/v1/docs", f"  Viewer     {viewer_note}"])


@click.command()
@click.option("--host", default=None, help="Address to bind (default HVBTA_HOST, 127.0.0.1).")
@click.option("--port", type=click.IntRange(1, 65535), default=None, help="Port (default HVBTA_PORT, 8000).")
@click.option("--workers", type=click.IntRange(1, 64), default=DEFAULT_API_WORKERS, show_default=True,
              help="API processes (2: measured faster than 1 on 2 cores, see docs/api.md).")
@click.option("--plan-workers", type=click.IntRange(0, 64), default=None,
              help="Plan worker processes beside the API (default HVBTA_WORKER_CONCURRENCY, 1; 0: none).")
@click.option("--viewer/--no-viewer", default=True, show_default=True, help="Also run `hvbta viewer`.")
@click.option("--migrate/--no-migrate", "auto_migrate", default=None,
              help="Migrate the database on start (default: yes for the embedded SQLite, no otherwise).")
def serve(host: str | None, port: int | None, workers: int, plan_workers: int | None,
          viewer: bool, auto_migrate: bool | None) -> None:
    """Serve the REST API under /v1 and the dashboard at /, with plan workers and the viewer."""
    from app.cli.db import ensure_schema
    from app.cli.worker import quiet_huey, settings_or_exit
    from app.logs import configure_logging

    settings = settings_or_exit()
    configure_logging(settings)
    quiet_huey(settings.log_level)
    ensure_schema(auto_migrate)
    host = host or settings.host
    port = port or settings.port
    n_workers = settings.worker_concurrency if plan_workers is None else plan_workers
    if n_workers == 0 and not viewer:
        import uvicorn

        uvicorn.run("app.api.main:app_from_environment", factory=True, host=host, port=port, workers=workers,
                    log_config=None, access_log=False)
        return

    from app.jobs.supervisor import Supervisor, port_problem

    problem = port_problem(host, port)
    if problem:
        raise click.ClickException(f"{problem}: choose another with --port or HVBTA_PORT")
    start_viewer, viewer_note = viewer_wanted(settings, viewer)
    click.echo(urls_text(host, port, viewer_note, n_workers))
    supervisor = Supervisor(children(settings, host=host, port=port, workers=workers, plan_workers=n_workers,
                                     viewer=start_viewer),
                            stop_timeout=settings.shutdown_grace_seconds + 15)
    sys.exit(supervisor.run())
