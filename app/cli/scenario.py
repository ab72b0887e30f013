"""``hvbta scenario``: generate construction scenarios (see docs/scenarios.md)."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path
from typing import Any

import click
from pydantic import ValidationError

from app.cli import SuggestingGroup
from app.cli.paths import OutputFile
from app.engine.profiles import format_errors, load_scenario
from app.engine.scenarios import KNOBS, LAYOUTS, WORK_PACKAGES, ScenarioError, generate


def dumps_json(doc: dict[str, Any]) -> str:
    """The document as JSON: one site field, robot or task per line, obstacles 16 to a line."""
    def one(value: Any) -> str:
        return json.dumps(value, ensure_ascii=False)

    parts: list[str] = []
    for key, value in doc.items():
        if key == "site" and isinstance(value, dict):
            fields = []
            for k, v in value.items():
                if k == "obstacles" and v:
                    rows = [", ".join(one(c) for c in v[i:i + 16]) for i in range(0, len(v), 16)]
                    fields.append(f'    {one(k)}: [\n      ' + ",\n      ".join(rows) + "\n    ]")
                else:
                    fields.append(f"    {one(k)}: {one(v)}")
            parts.append(f'  {one(key)}: {{\n' + ",\n".join(fields) + "\n  }")
        elif isinstance(value, list) and value:
            parts.append(f"  {one(key)}: [\n" + ",\n".join(f"    {one(item)}" for item in value) + "\n  ]")
        else:
            parts.append(f"  {one(key)}: {one(value)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def dumps_yaml(doc: dict[str, Any]) -> str:
    from app.engine import yaml12

    return yaml12.dump(doc, sort_keys=False, allow_unicode=True, width=120)


@click.group(cls=SuggestingGroup)
def scenario() -> None:
    """Construction scenarios: sites, fleets and work packages."""


@scenario.command("generate")
@click.option("--robots", type=int, required=True, help="Number of robots (1 to 5000).")
@click.option("--tasks", type=int, required=True, help="Number of tasks (1 to 20000).")
@click.option("--seed", type=int, required=True, help="Random seed (≥ 0); the same arguments give the same document.")
@click.option("--layout", type=click.Choice(list(LAYOUTS)), default="block", show_default=True, help="Site layout.")
@click.option("--cell-size-m", type=float, default=None, help=KNOBS["cell_size_m"].capitalize() + ".")
@click.option("--storeys", type=int, default=None, help=KNOBS["storeys"].capitalize() + ".")
@click.option("--walls-per-module", type=int, default=None, help=KNOBS["walls_per_module"].capitalize() + ".")
@click.option("--wind-m-s", type=float, default=None, help=KNOBS["wind_m_s"].capitalize() + ".")
@click.option("--free-text-tasks", type=int, default=None, help=KNOBS["free_text_tasks"].capitalize() + ".")
@click.option("--infeasible-tasks", type=int, default=None, help=KNOBS["infeasible_tasks"].capitalize() + ".")
@click.option("--work-package", type=click.Choice(list(WORK_PACKAGES)), default=None,
              help=KNOBS["work_package"][0].upper() + KNOBS["work_package"][1:] + ".")
@click.option("--name", type=str, default=None, help=KNOBS["name"].capitalize() + ".")
@click.option("--out", "out", type=OutputFile(path_type=Path), default=None,
              help="Write the document here instead of standard output.")
@click.option("--format", "fmt", type=click.Choice(["json", "yaml"]), default=None,
              help="Output format (default: yaml for a .yaml/.yml --out, else json).")
def generate_command(robots: int, tasks: int, seed: int, layout: str, out: Path | None, fmt: str | None, **knobs: Any) -> None:
    """Generate a modular-construction scenario document (validated before it is written)."""
    try:
        doc = generate(robots, tasks, seed, layout, **{k: v for k, v in knobs.items() if v is not None})
    except ScenarioError as exc:
        option = str(exc).split(":", 1)[0]
        hint = f"--{option.replace('_', '-')}" if option.replace("_", "").isalnum() else None
        raise click.BadParameter(str(exc), param_hint=hint) from None
    try:
        load_scenario(doc)
    except ValidationError as exc:  # a generator bug: never write a document the schema refuses
        raise click.ClickException(f"the generated document does not validate: {format_errors(exc)}") from None
    if fmt is None:
        fmt = "yaml" if out is not None and out.suffix.lower() in (".yaml", ".yml") else "json"
    text = dumps_yaml(doc) if fmt == "yaml" else dumps_json(doc)
    if out is None:
        sys.stdout.write(text)
        return
    if not out.parent.is_dir():
        raise click.BadParameter(f"directory {str(out.parent)!r} does not exist", param_hint="--out")
    out.write_text(text, encoding="utf-8")
    site = doc["site"]
    click.echo(
        f"wrote {shlex.quote(str(out))}: {len(doc['robots'])} robots, {len(doc['tasks'])} tasks, "
        f"{site['width']}×{site['height']} cells of {site['cell_size_m']:g} m",
        err=True,
    )
