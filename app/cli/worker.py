"""``hvbta worker``: run plans from the queue (embedded huey on SQLite, or Redis at scale).

One process per plan at a time: ``--concurrency N`` starts N worker processes and keeps
them running (a dead one is started again). SIGTERM lets a running plan finish within
``HVBTA_SHUTDOWN_GRACE_SECONDS`` and then hands it back; SIGINT (Ctrl-C) hands it back
at the next checkpoint. See ``docs/jobs.md``.
"""

from __future__ import annotations

import logging
import sys

import click

from app.config import Settings, get_settings


def settings_or_exit() -> Settings:
    """The Settings, or a usage error naming the ``HVBTA_*`` variable that is wrong."""
    from pydantic import ValidationError

    try:
        return get_settings()
    except ValidationError as exc:
        problems = "; ".join(f"HVBTA_{'_'.join(str(p) for p in e['loc']).upper() or 'SETTINGS'}: "
                             f"{e['msg'].removeprefix('Value error, ')}" for e in exc.errors())
        raise click.UsageError(f"bad configuration: {problems}") from None


def quiet_huey(level: str) -> None:
    """huey's own start-up chatter only at DEBUG."""
    if level.upper() != "DEBUG":
        logging.getLogger("huey").setLevel(logging.WARNING)


@click.command()
@click.option("--concurrency", type=click.IntRange(1, 64), default=None,
              help="Worker processes (default HVBTA_WORKER_CONCURRENCY, 1); each runs one plan at a time.")
def worker(concurrency: int | None) -> None:
    """Take plans from the queue and run them (HVBTA_QUEUE_URL; empty: huey on SQLite in the data directory)."""
    from app.cli.db import ensure_schema
    from app.logs import configure_logging

    settings = settings_or_exit()
    configure_logging(settings)
    quiet_huey(settings.log_level)
    from app.llm.setup import LLMSettingsError, check_llm_settings

    try:
        check_llm_settings(settings)
    except LLMSettingsError as exc:
        raise click.UsageError(f"bad configuration: {exc}") from None
    count = concurrency if concurrency is not None else max(settings.worker_concurrency, 1)
    ensure_schema(False)
    if count > 1:
        from app.jobs.supervisor import Child, Supervisor, hvbta_command

        children = [Child(f"worker-{k + 1}", hvbta_command("worker", "--concurrency", "1")) for k in range(count)]
        sys.exit(Supervisor(children, stop_timeout=settings.shutdown_grace_seconds + 15).run())

    from app.jobs.queue import QueueError
    from app.jobs.worker import PlanWorker, WorkerError

    try:
        PlanWorker(settings).run()
    except (WorkerError, QueueError) as exc:
        raise click.ClickException(str(exc)) from None
