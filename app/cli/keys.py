"""``hvbta keys``: create, list and revoke API keys."""

from __future__ import annotations

import json

import click

from app.cli import SuggestingGroup
from app.cli.db import ensure_schema


@click.group(cls=SuggestingGroup)
def keys() -> None:
    """API keys (roles: admin, manager)."""


@keys.command()
@click.option("--name", required=True, help="Who or what the key is for.")
@click.option("--role", type=click.Choice(["admin", "manager"]), required=True,
              help="admin: everything, including keys; manager: the sites it creates.")
def create(name: str, role: str) -> None:
    """Create a key and print it (once: only its hash is stored)."""
    from app.apikeys import create_key
    from app.config import get_settings
    from app.db import engine_from_settings, session_scope

    if not name.strip():
        raise click.BadParameter("must not be empty", param_hint="--name")
    if len(name.strip()) > 200:
        raise click.BadParameter("at most 200 characters", param_hint="--name")
    ensure_schema()
    engine = engine_from_settings(get_settings())
    with session_scope(engine) as session:
        row, key = create_key(session, name, role)
    engine.dispose()
    click.echo(f"created key {row.id} '{row.name}' ({row.role}); store it now, it cannot be shown again:", err=True)
    click.echo(key)


@keys.command("list")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
def list_(fmt: str) -> None:
    """List the keys (never the keys themselves)."""
    from sqlmodel import col, select

    from app.config import get_settings
    from app.db import engine_from_settings, session_scope
    from app.models import ApiKey, ApiKeyPublic

    ensure_schema()
    engine = engine_from_settings(get_settings())
    with session_scope(engine) as session:
        rows = [ApiKeyPublic.model_validate(r) for r in session.exec(select(ApiKey).order_by(col(ApiKey.id)))]
    engine.dispose()
    if fmt == "json":
        click.echo(json.dumps([r.model_dump(mode="json") for r in rows], indent=2))
        return
    for r in rows:
        state = "revoked" if r.revoked else "active"
        click.echo(f"{r.id:>4}  {r.prefix}…  {r.role:<8} {state:<8} {r.name}")


@keys.command()
@click.argument("key_id", type=click.IntRange(min=1))
def revoke(key_id: int) -> None:
    """Revoke key KEY_ID (it stops working at once)."""
    from app.apikeys import revoke_key
    from app.config import get_settings
    from app.db import engine_from_settings, session_scope

    ensure_schema()
    engine = engine_from_settings(get_settings())
    with session_scope(engine) as session:
        row = revoke_key(session, key_id)
    engine.dispose()
    if row is None:
        raise click.BadParameter(f"there is no key {key_id}", param_hint="KEY_ID")
    click.echo(f"revoked key {key_id} '{row.name}'")
