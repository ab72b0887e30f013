"""The ``hvbta`` command.

Subcommands are loaded lazily: ``hvbta mapf solve`` never imports FastAPI, and
``hvbta --help`` starts fast. Each entry of :data:`COMMANDS` / :data:`BENCHMARKS`
names ``module:attribute`` of a click command.
"""

from __future__ import annotations

import difflib
import importlib

import click

COMMANDS: dict[str, str] = {
    "serve": "app.cli.serve:serve",
    "worker": "app.cli.worker:worker",
    "viewer": "app.cli.viewer:viewer",
    "migrate": "app.cli.db:migrate",
    "keys": "app.cli.keys:keys",
    "demo": "app.cli.demo:demo",
    "plan": "app.cli.plan:plan",
    "assign": "app.cli.assign:assign",
    "mapf": "app.cli.mapf:mapf",
    "scenario": "app.cli.scenario:scenario",
    "bench": "app.cli:bench",
}

BENCHMARKS: dict[str, str] = {
    "api": "app.bench.api:command",
    "assign": "app.bench.assign:command",
    "mapf": "app.bench.mapf:command",
    "worker": "app.bench.worker:command",
    "viewer": "app.bench.viewer:command",
    "eval": "app.bench.eval:command",
    "schedule": "app.bench.schedule:command",
    "llm": "app.bench.llm:command",
}


class SuggestingGroup(click.Group):
    """A click group that answers a mistyped command with the near ones (``Did you mean 'plan'?``)."""

    def resolve_command(self, ctx: click.Context, args: list[str]) -> tuple[str | None, click.Command | None, list[str]]:
        name = args[0] if args else ""
        if name and not name.startswith("-") and self.get_command(ctx, name) is None:
            near = difflib.get_close_matches(name, self.list_commands(ctx), n=3, cutoff=0.5)
            hint = f" Did you mean {' or '.join(repr(n) for n in near)}?" if near else ""
            ctx.fail(f"No such command {name!r}.{hint} Commands: {', '.join(self.list_commands(ctx))}.")
        return super().resolve_command(ctx, args)


class LazyGroup(SuggestingGroup):
    """A click group whose subcommands are imported when first used."""

    def __init__(self, *args, lazy: dict[str, str], **kwargs):
        super().__init__(*args, **kwargs)
        self.lazy = lazy

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(self.lazy))

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name in self.lazy:
            module_name, attr = self.lazy[name].split(":")
            return getattr(importlib.import_module(module_name), attr)
        return super().get_command(ctx, name)


@click.group(cls=LazyGroup, lazy=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="hvbta")
def main() -> None:
    """Hybrid Voting-Based Task Assignment: assign construction robots to tasks and plan their paths."""


@click.group(cls=LazyGroup, lazy=BENCHMARKS)
def bench() -> None:
    """Benchmarks that print a table (ratios are measured in the same run)."""
