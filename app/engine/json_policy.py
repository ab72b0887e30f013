"""The input policy for JSON documents: what any document handed to the product may hold.

One rule for every way in (API bodies, scenario files, the CLI), and the same on
SQLite and PostgreSQL, so a document one database stores is one the other stores too:

* nested at most :data:`MAX_DEPTH` arrays or objects deep (a deeper value cannot be
  written back out, and is never a profile);
* numbers finite (no ``NaN``, ``Infinity``, ``-Infinity``, nor a literal like ``1e999``
  that only reads as infinity) and integers within ±2^53 (:data:`MAX_SAFE_INTEGER`,
  the range every JSON reader holds exactly, RFC 7493);
* text (values and keys) without NUL characters and without unpaired UTF-16
  surrogates (``"\\ud800"``): PostgreSQL stores neither, and a surrogate is not text.

:func:`problems` lists the violations of an already parsed value with their
locations; :func:`loads` parses JSON text and refuses violations (and nesting too
deep for the parser) with :class:`PolicyError`. The size of a document is bounded by
whoever reads it (``HVBTA_MAX_BODY_BYTES`` for the API).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

MAX_DEPTH = 64
MAX_SAFE_INTEGER = 2**53
MAX_PROBLEMS = 20
Location = tuple[str | int, ...]


class PolicyError(ValueError):
    """A document that breaks the input policy; ``problems`` is ``[(location, message)]``."""

    def __init__(self, problems: list[tuple[Location, str]]) -> None:
        self.problems = problems
        from .profiles import field_path

        super().__init__("; ".join(f"{field_path(loc) or 'document'}: {msg}" for loc, msg in problems[:5]))


def text_problem(text: str) -> str | None:
    """Why ``text`` cannot be stored, or None."""
    if text.isascii():
        return "contains a NUL character (\\u0000)" if "\x00" in text else None
    if "\x00" in text:
        return "contains a NUL character (\\u0000)"
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return "contains an unpaired UTF-16 surrogate (not text)"
    return None


def number_problem(value: float) -> str | None:
    """Why the number ``value`` cannot be stored, or None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, float):
        return None if math.isfinite(value) else f"{value} is not a finite number (NaN and Infinity are refused)"
    if isinstance(value, int) and abs(value) > MAX_SAFE_INTEGER:
        return "an integer beyond ±2^53 (9007199254740992) is refused"
    return None


def _walk(value: Any, max_depth: int) -> Iterator[tuple[Location, str]]:
    stack: list[tuple[Any, Location]] = [(value, ())]
    while stack:
        node, loc = stack.pop()
        if isinstance(node, str):
            problem = text_problem(node)
        elif isinstance(node, (int, float)):
            problem = number_problem(node)
        elif isinstance(node, Mapping):
            if len(loc) >= max_depth:
                yield loc, f"nested deeper than {max_depth} levels"
                continue
            children = []
            for key, child in node.items():
                key_problem = text_problem(key) if isinstance(key, str) else None
                if key_problem:
                    yield loc, f"the key {key!a} {key_problem}"
                    continue
                children.append((child, loc + (key,)))
            stack.extend(reversed(children))
            continue
        elif isinstance(node, Sequence) and not isinstance(node, (bytes, bytearray)):
            if len(loc) >= max_depth:
                yield loc, f"nested deeper than {max_depth} levels"
                continue
            stack.extend(reversed([(child, loc + (k,)) for k, child in enumerate(node)]))
            continue
        else:
            problem = None
        if problem:
            yield loc, problem


def problems(value: Any, *, max_depth: int = MAX_DEPTH, limit: int = MAX_PROBLEMS) -> list[tuple[Location, str]]:
    """The first ``limit`` violations of the policy in the parsed ``value``, in document order."""
    found = []
    for item in _walk(value, max_depth):
        found.append(item)
        if len(found) >= limit:
            break
    return found


def check(value: Any, *, max_depth: int = MAX_DEPTH) -> Any:
    """``value`` itself if it keeps the policy; else :class:`PolicyError`."""
    found = problems(value, max_depth=max_depth)
    if found:
        raise PolicyError(found)
    return value


def loads(text: str | bytes, *, max_depth: int = MAX_DEPTH) -> Any:
    """Parse JSON ``text`` and :func:`check` it. Malformed JSON raises ``json.JSONDecodeError``;
    nesting too deep for the parser itself is a :class:`PolicyError` at the document's root."""
    try:
        value = json.loads(text)
    except RecursionError:
        raise PolicyError([((), f"nested deeper than {max_depth} levels")]) from None
    except UnicodeDecodeError:
        raise PolicyError([((), "is not UTF-8 text (JSON must be)")]) from None
    except ValueError as exc:
        if isinstance(exc, json.JSONDecodeError):
            raise
        # Python refuses integers of more than 4300 digits while parsing
        raise PolicyError([((), f"{exc}")]) from None
    return check(value, max_depth=max_depth)

