"""``hvbta viewer``: the 3D plan viewer (viser) on the sites and plans in the database.

Reads with a read-only connection (it never changes data), so it runs beside any number
of API and worker processes; a browser tab shows the sites of the API key whose dashboard
link opened it (:mod:`app.viewer.door`); new succeeded plans appear within
``HVBTA_VIEWER_POLL_SECONDS``. Once listening it writes one line to stderr,
``hvbta viewer: serving http://HOST:PORT/`` (with ``--port 0``, the port it got), and runs
until SIGINT or SIGTERM. Exit codes: 0 stopped, 2 a bad option or setting (named).
"""

from __future__ import annotations

import logging
import signal
import threading
from types import FrameType

import click
from pydantic import ValidationError

_OPTION = {"host": "--host", "port": "--port"}


def _settings():  # -> app.config.Settings
    from app.config import get_settings

    try:
        return get_settings()
    except ValidationError as exc:
        problems = [f"HVBTA_{str(e['loc'][0]).upper()}: {e['msg']}" for e in exc.errors(include_url=False)]
        raise click.UsageError("; ".join(problems)) from None


@click.command("viewer")
@click.option("--host", default=None,
              help="Address to listen on [default: HVBTA_VIEWER_HOST, 127.0.0.1]. Browsers sign in with the dashboard's "
                   "viewer link; it answers only to loopback names, this address and HVBTA_VIEWER_URL's host. "
                   "To share it, put it behind a reverse proxy with TLS.")
@click.option("--port", type=click.IntRange(0, 65535), default=None,
              help="Port [default: HVBTA_VIEWER_PORT, 8080]; 0 takes any free port (printed).")
def viewer(host: str | None, port: int | None) -> None:
    """Serve the 3D plan viewer: site, robots, tasks and paths over time, per browser tab."""
    from app.logs import configure_logging
    from app.viewer.client import ViewerError
    from app.viewer.server import Viewer
    from app.viewer.store import PlanStore, engine_for

    settings = _settings()
    configure_logging(settings)
    logging.getLogger("websockets").setLevel(logging.WARNING)  # not a line per browser connection
    engine = engine_for(settings)
    view = Viewer(PlanStore(engine), host=settings.viewer_host if host is None else host,
                  port=settings.viewer_port if port is None else port, poll_seconds=settings.viewer_poll_seconds,
                  auth=settings.auth == "on", public_url=settings.viewer_url)
    try:
        view.start()
    except ViewerError as exc:
        engine.dispose()
        option = _OPTION.get(exc.field or "")
        if option:
            raise click.BadParameter(str(exc), param_hint=option) from None
        raise click.ClickException(str(exc)) from None
    stopping = threading.Event()

    def stop(signum: int, _frame: FrameType | None) -> None:
        stopping.set()

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    click.echo(f"hvbta viewer: serving {view.url}", err=True)
    try:
        while not stopping.wait(0.5):
            pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        view.stop()
        engine.dispose()
