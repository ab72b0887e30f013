"""``hvbta migrate``: bring the database to the newest schema (Alembic upgrade)."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager

import click

from app.config import get_settings


@contextmanager
def quiet_alembic() -> Iterator[None]:
    """Alembic's INFO lines (one per migration step, and its context) only at DEBUG: at INFO a
    start-up says nothing about migrating unless something goes wrong."""
    logger = logging.getLogger("alembic")
    before = logger.level
    if not logging.getLogger().isEnabledFor(logging.DEBUG):
        logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        logger.setLevel(before)


def ensure_schema(migrate: bool | None = None) -> None:
    """Migrate the database (default: only the embedded SQLite), else require it migrated.

    Raises :class:`click.ClickException` naming the fix when the database lags.
    """
    from app.db import current_revision, engine_from_settings, head_revision
    from app.db import migrate as upgrade

    settings = get_settings()
    if settings.is_sqlite if migrate is None else migrate:
        try:
            with quiet_alembic():
                upgrade(settings.effective_database_url)
        except Exception as exc:  # noqa: BLE001
            raise click.ClickException(f"cannot migrate the database: {type(exc).__name__}: {exc}") from None
        return
    engine = engine_from_settings(settings)
    try:
        current = current_revision(engine)
    except Exception as exc:  # noqa: BLE001 - report any connection failure plainly
        raise click.ClickException(f"cannot reach the database ({type(exc).__name__}: {exc})") from None
    finally:
        engine.dispose()
    head = head_revision()
    if current != head:
        raise click.ClickException(f"the database is at revision {current or 'none'}, not {head}: run `hvbta migrate`")


@click.command()
@click.option("--revision", default="head", show_default=True, help="Alembic revision to upgrade to.")
def migrate(revision: str) -> None:
    """Upgrade the database (HVBTA_DATABASE_URL) to the newest schema."""
    from alembic.util.exc import CommandError

    from app.db import current_revision, engine_from_settings
    from app.db import migrate as upgrade

    settings = get_settings()
    url = settings.effective_database_url
    try:
        with quiet_alembic():
            upgrade(url, revision)
    except CommandError as exc:
        raise click.ClickException(f"--revision: {exc}") from None
    except Exception as exc:  # noqa: BLE001
        raise click.ClickException(f"cannot migrate {_safe(url)}: {type(exc).__name__}: {exc}") from None
    engine = engine_from_settings(settings)
    try:
        click.echo(f"database {_safe(url)} is at revision {current_revision(engine)}")
    finally:
        engine.dispose()


def _safe(url: str) -> str:
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)
