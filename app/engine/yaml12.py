"""YAML for scenario, site and MAPF documents, read by the YAML 1.2 core schema.

PyYAML's ``safe_load`` follows YAML 1.1: ``NO`` is ``False``, ``2024-05-01`` a date, ``1:30``
the integer 90. The dashboard reads the same files with js-yaml's ``CORE_SCHEMA`` (YAML 1.2), so
:func:`load` resolves plain scalars by the 1.2 core schema instead: ``null``/``Null``/``NULL``/``~``
and the empty scalar are null; ``true``/``True``/``TRUE`` and the three ``false`` are booleans;
``[-+]?[0-9]+``, ``0o[0-7]+`` and ``0x[0-9a-fA-F]+`` are ints; ``[-+]?(.[0-9]+|[0-9]+(.[0-9]*)?)
([eE][-+]?[0-9]+)?``, ``[-+]?.inf`` and ``.nan`` (three spellings each) are floats; everything
else (``yes``, ``on``, dates, base 60, ``<<``) is a string. No merge keys, no timestamps.

:func:`dump` quotes every string that either YAML 1.1 or 1.2 would read as something else, so
what it writes reads back the same with :func:`load`, with ``yaml.safe_load`` and with js-yaml.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

__all__ = ["Loader", "Dumper", "load", "dump", "YAMLError"]

YAMLError = yaml.YAMLError

# (tag, regexp, first characters) of the YAML 1.2 core schema, section 10.3.2 of the spec.
CORE_RESOLVERS: list[tuple[str, re.Pattern[str], list[str]]] = [
    ("tag:yaml.org,2002:null", re.compile(r"^(?:~|null|Null|NULL|)$"), ["~", "n", "N", ""]),
    ("tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")),
    ("tag:yaml.org,2002:int", re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$"), list("-+0123456789")),
    ("tag:yaml.org,2002:float",
     re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
                r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"),
     list("-+.0123456789")),
]


class Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with the YAML 1.2 core schema's implicit resolvers (and no others)."""

    yaml_implicit_resolvers: dict[str | None, list[tuple[str, re.Pattern[str]]]] = {}


for _tag, _regexp, _first in CORE_RESOLVERS:
    Loader.add_implicit_resolver(_tag, _regexp, _first)


def _construct_int(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> int:
    text = loader.construct_scalar(node)
    if text.startswith("0o"):
        return int(text[2:], 8)
    if text.startswith("0x"):
        return int(text[2:], 16)
    return int(text, 10)  # "012" is 12, not 1.1's octal 10


def _construct_float(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> float:
    text = loader.construct_scalar(node)
    low = text.lower()
    if low.endswith(".inf"):
        return float("-inf") if low.startswith("-") else float("inf")
    if low == ".nan":
        return float("nan")
    return float(text)


Loader.add_constructor("tag:yaml.org,2002:int", _construct_int)
Loader.add_constructor("tag:yaml.org,2002:float", _construct_float)


class Dumper(yaml.SafeDumper):
    """``yaml.SafeDumper`` that also quotes strings the YAML 1.2 core schema would resolve."""


for _tag, _regexp, _first in CORE_RESOLVERS:
    Dumper.add_implicit_resolver(_tag, _regexp, _first)


def load(text: str) -> Any:
    """Parse one YAML document (JSON is YAML too) by the YAML 1.2 core schema."""
    return yaml.load(text, Loader=Loader)  # noqa: S506 - a SafeLoader subclass


def dump(data: Any, **kwargs: Any) -> str:
    """``yaml.safe_dump(data, **kwargs)`` whose output :func:`load` reads back as ``data``."""
    text: str = yaml.dump(data, Dumper=Dumper, **kwargs)
    return text
