"""Answers kept between plans: the cache interface, an in-memory cache and the content key.

One entry per robot–task pair, keyed by the SHA-256 of the model, the prompt version, the site
context and the exact task and robot content of the prompt (not positions or statuses, so
re-planning after robots moved pays nothing); adjudications are keyed by their whole prompt.
A cached entry records the call's tokens and cost shared evenly over the pairs of its prompt.
The service's cache is a database table (:class:`app.llm.database.DatabaseAnswerCache`).
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol


@dataclass(frozen=True)
class CachedAnswer:
    """One cached answer: a pair's score (``response = {score, rationale, confidence}``) or an
    adjudication (``{choice, rationale, confidence}``), with the content it answers (``request``)
    and its share of the call's tokens and cost."""

    model: str
    prompt_version: str
    request: dict[str, Any]
    response: dict[str, Any]
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost_usd: float | None = None


class AnswerCache(Protocol):
    """Where answers are kept between plans (the service: a database table, see app.llm.database)."""

    kind: str

    def get_many(self, keys: Sequence[str]) -> dict[str, CachedAnswer]: ...

    def put_many(self, entries: Mapping[str, CachedAnswer]) -> None: ...


class MemoryAnswerCache:
    """An in-process :class:`AnswerCache` (a dict; thread-safe)."""

    kind = "memory"

    def __init__(self) -> None:
        self._data: dict[str, CachedAnswer] = {}
        self._lock = threading.Lock()

    def get_many(self, keys: Sequence[str]) -> dict[str, CachedAnswer]:
        with self._lock:
            return {k: self._data[k] for k in keys if k in self._data}

    def put_many(self, entries: Mapping[str, CachedAnswer]) -> None:
        with self._lock:
            for k, v in entries.items():
                self._data.setdefault(k, v)

    def __len__(self) -> int:
        return len(self._data)


def content_key(*parts: Any) -> str:
    """SHA-256 (hex) of the canonical JSON of ``parts`` (sorted keys, no whitespace)."""
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), ensure_ascii=False, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


__all__ = ["AnswerCache", "CachedAnswer", "MemoryAnswerCache", "content_key"]
