"""Strict parsing of the model's replies: every problem named, nothing guessed.

A reply is one JSON object (a single surrounding Markdown code fence is tolerated, nothing else).
A scoring reply is ``{"scores": [{"robot", "score", "rationale", "confidence"}]}`` with exactly
one entry per robot asked, ``score`` and ``confidence`` finite numbers in [0, 1] (not booleans,
not NaN), ``rationale`` a non-empty string; an adjudication reply is ``{"choice": "A" | "B",
"rationale", "confidence"}``. The problems are sent back to the model once (the *correction*,
:mod:`app.llm.stage`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

MAX_RATIONALE = 1000  # characters of a rationale kept


@dataclass(frozen=True)
class Score:
    """One robot's validated answer."""

    score: float
    rationale: str
    confidence: float


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number")


def parse_json_object(text: str | None) -> tuple[dict[str, Any] | None, str | None]:
    """The JSON object of a reply, or (None, problem). One surrounding ``` fence is allowed."""
    if text is None or not text.strip():
        return None, "the reply is empty"
    body = text.strip()
    if body.startswith("```") and body.endswith("```") and body.count("```") == 2:
        body = body[3:-3]
        if body[:4].lower() == "json":
            body = body[4:]
        body = body.strip()
    try:
        value = json.loads(body, parse_constant=_reject_constant)
    except (ValueError, RecursionError) as exc:
        snippet = text.strip()[:60].replace("\n", " ")
        return None, f"the reply is not valid JSON ({exc}; it starts {snippet!r})"
    if not isinstance(value, dict):
        return None, f"the reply is a JSON {type(value).__name__}, not an object"
    return value, None


def _unit_number(value: Any) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
            and 0 <= value <= 1)


def field_problems(entry: Mapping[str, Any], who: str, numbers: tuple[str, ...] = ("score", "confidence")) -> list[str]:
    """Problems of an entry's unit-interval ``numbers`` and its ``rationale``, each starting with ``who``."""
    problems = []
    for name in numbers:
        if name not in entry:
            problems.append(f"{who}: '{name}' is missing")
        elif not _unit_number(entry[name]):
            problems.append(f"{who}: '{name}' must be a number from 0 to 1, got {json.dumps(entry[name])[:40]}")
    rationale = entry.get("rationale")
    if "rationale" not in entry:
        problems.append(f"{who}: 'rationale' is missing")
    elif not isinstance(rationale, str) or not rationale.strip():
        problems.append(f"{who}: 'rationale' must be a non-empty string")
    return problems


def parse_scores(text: str | None, robots: Sequence[str]) -> tuple[dict[str, Score], list[str]]:
    """The valid entries of a scoring reply by robot name, and every problem found.

    Strict (see the module docstring): an entry naming a robot that was not asked, a robot
    named twice, a robot left out, a missing field or an out-of-range value is a problem;
    the robots with valid entries are still returned.
    """
    obj, problem = parse_json_object(text)
    if obj is None:
        return {}, [problem or "the reply is not a JSON object"]
    entries = obj.get("scores")
    if not isinstance(entries, list):
        return {}, ["'scores' must be a list of entries" if "scores" in obj else "'scores' is missing"]
    asked = set(robots)
    seen: dict[str, int] = {}
    valid: dict[str, Score] = {}
    problems: list[str] = []
    for k, entry in enumerate(entries):
        if not isinstance(entry, dict):
            problems.append(f"scores[{k}] is not an object")
            continue
        name = entry.get("robot")
        if not isinstance(name, str):
            problems.append(f"scores[{k}]: 'robot' is missing or not a string")
            continue
        if name not in asked:
            problems.append(f"scores[{k}] is for robot {name!r}, which was not asked about")
            continue
        seen[name] = seen.get(name, 0) + 1
        bad = field_problems(entry, f"robot {name!r}")
        if bad:
            problems += bad
            continue
        valid[name] = Score(float(entry["score"]), entry["rationale"].strip()[:MAX_RATIONALE], float(entry["confidence"]))
    for name, count in seen.items():
        if count > 1:
            problems.append(f"robot {name!r} has {count} entries")
            valid.pop(name, None)
    missing = [n for n in robots if n not in seen]
    if missing:
        problems.append("no entry for robot " + ", ".join(repr(n) for n in missing))
    return valid, problems


def parse_adjudication(text: str | None) -> tuple[tuple[str, str, float] | None, list[str]]:
    """``(choice "A"/"B", rationale, confidence)`` of an adjudication reply, or (None, problems)."""
    obj, problem = parse_json_object(text)
    if obj is None:
        return None, [problem or "the reply is not a JSON object"]
    problems = []
    choice = obj.get("choice")
    if choice not in ("A", "B"):
        problems.append(f"'choice' must be \"A\" or \"B\", got {json.dumps(choice)[:40]}")
    problems += field_problems(obj, "the reply", numbers=("confidence",))
    if problems:
        return None, problems
    return (str(choice), str(obj["rationale"]).strip()[:MAX_RATIONALE], float(obj["confidence"])), []


__all__ = ["MAX_RATIONALE", "Score", "field_problems", "parse_adjudication", "parse_json_object", "parse_scores"]
