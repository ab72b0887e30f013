"""The HTTP side: litellm, imported lazily and offline, and the client of one plan.

:class:`LLMClient` holds the model's :class:`~app.llm.config.LLMConfig`, the answer cache and one
plan's budget and counters, shared by the scoring stage and the adjudicator
(:mod:`app.llm.stage`). :meth:`LLMClient.complete` is the only place that calls litellm.

**Offline.** litellm is imported on first use (:func:`litellm_module`), after
``LITELLM_LOCAL_MODEL_COST_MAP=True`` and ``LITELLM_OFFLINE_MODE=true`` are set (unless already
set), so neither the import nor a completion fetches anything; the only network traffic is the
configured model's API. Importing this module does not import litellm.

**Retries.** A request answered 429 or 5xx, or whose connection failed, is retried up to
``retries`` times after ``retry_backoff_s``, doubled each time (a provider's ``Retry-After``, in
seconds or as an HTTP date, of up to :data:`~app.llm.retry.MAX_RETRY_WAIT_S` seconds is
honoured: :mod:`app.llm.retry`); each retry is one more call of the budget, and none is made
when the budget is used up. Timeouts and other errors (400, 401, 404…) are not retried: a
timeout already cost ``timeout_s``, and a refused request would be refused again. litellm's own
retries are off, so every HTTP request is one call of the budget.

**Budget.** At most ``max_calls_per_plan`` HTTP requests per plan (:meth:`LLMClient.take_call`),
corrections, retries and adjudications included. Cached answers cost nothing.

**Usage** per plan and purpose (``score``, ``adjudication``): calls, failed calls, corrections,
retries, cache hits, prompt and completion tokens, cost (litellm's ``completion_cost`` from its
local cost map; ``cost_known`` is false when any call's model is not in the map).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from app.engine.profiles import Scenario

from .cache import AnswerCache, CachedAnswer, MemoryAnswerCache
from .config import LLMConfig
from .retry import retry_after_s, retry_wait_s

log = logging.getLogger("hvbta.llm")

# why a cell was not scored by the LLM (an LLMError's kind is one of the first five)
FALLBACK_KINDS = ("timeout", "rate_limited", "provider_error", "invalid_reply", "budget", "not_asked")


class LLMError(RuntimeError):
    """An LLM request or reply that could not be used; ``kind`` is one of :data:`FALLBACK_KINDS`."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


def _import_litellm() -> ModuleType:
    """litellm, imported on first use with its local cost map and offline mode (no fetches)."""
    os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")
    os.environ.setdefault("LITELLM_OFFLINE_MODE", "true")
    import litellm

    litellm.suppress_debug_info = True
    # litellm's own handlers print INFO records to stdout (which would corrupt
    # `--format json` output): keep its loggers at WARNING and let records reach the
    # process's handlers (stderr) like every other library's.
    for name in ("LiteLLM", "LiteLLM Router", "LiteLLM Proxy"):
        lib_log = logging.getLogger(name)
        lib_log.handlers.clear()
        lib_log.setLevel(logging.WARNING)
        lib_log.propagate = True
    return litellm


_litellm_lock = threading.Lock()
_litellm_module: ModuleType | None = None


def litellm_module() -> ModuleType:
    """The lazily imported litellm module (once per process, thread-safe)."""
    global _litellm_module
    with _litellm_lock:
        if _litellm_module is None:
            _litellm_module = _import_litellm()
        return _litellm_module


def _retryable(litellm: ModuleType, exc: BaseException) -> bool:
    """A rate limit, a 5xx or a failed connection: worth asking again. Not a timeout."""
    if isinstance(exc, (litellm.Timeout, TimeoutError)):
        return False
    if isinstance(exc, (litellm.RateLimitError, litellm.APIConnectionError)):
        return True
    status = getattr(exc, "status_code", None)
    return isinstance(status, int) and status >= 500


def _error_kind(litellm: ModuleType, exc: BaseException) -> str:
    if isinstance(exc, (litellm.Timeout, TimeoutError)):
        return "timeout"
    if isinstance(exc, litellm.RateLimitError):
        return "rate_limited"
    return "provider_error"


def _short(exc: BaseException, limit: int = 300) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:limit]}"


@dataclass
class Usage:
    """Counters of one plan for one purpose (``score`` or ``adjudication``)."""

    calls: int = 0
    failed_calls: int = 0
    corrections: int = 0
    retries: int = 0
    cache_hits: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost_usd: float = 0.0
    cost_unknown_calls: int = 0
    cost_saved_usd: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return {"calls": self.calls, "failed_calls": self.failed_calls, "corrections": self.corrections,
                "retries": self.retries, "cache_hits": self.cache_hits, "prompt_tokens": self.prompt_tokens,
                "completion_tokens": self.completion_tokens, "total_tokens": self.prompt_tokens + self.completion_tokens,
                "cost_usd": round(self.cost_usd, 8), "cost_known": self.cost_unknown_calls == 0,
                "cost_saved_usd": round(self.cost_saved_usd, 8)}

    def add(self, other: Usage) -> Usage:
        return Usage(*(getattr(self, f) + getattr(other, f) for f in self.__dataclass_fields__))


@dataclass(frozen=True)
class Reply:
    """One completed request: the reply text, its tokens and cost (None: unknown)."""

    text: str
    prompt_tokens: int
    completion_tokens: int
    cost_usd: float | None
    seconds: float


class LLMClient:
    """The model, the cache and one plan's budget and counters, shared by the two hooks.

    ``complete`` is the only place that calls litellm. Thread-safe.
    """

    def __init__(self, config: LLMConfig, cache: AnswerCache | None = None):
        if not isinstance(config, LLMConfig):
            raise TypeError(f"config: expected LLMConfig, got {type(config).__name__}")
        self.config = config
        self.cache: AnswerCache = cache if cache is not None else MemoryAnswerCache()
        self._lock = threading.Lock()
        self.new_plan(None)

    # ---- one plan

    def new_plan(self, scenario: Scenario | None) -> None:
        """Start a plan: budget and counters reset; the scenario is kept for adjudication prompts."""
        with self._lock:
            self.scenario = scenario
            self.calls_left = self.config.max_calls_per_plan
            self.usage: dict[str, Usage] = {"score": Usage(), "adjudication": Usage()}
            self.adjudications: list[dict[str, Any]] = []
            self.cache_errors: list[str] = []
            self.budget_refusals = 0

    def take_call(self) -> bool:
        """Take one request from the plan's budget; False when it is used up."""
        with self._lock:
            if self.calls_left <= 0:
                self.budget_refusals += 1
                return False
            self.calls_left -= 1
            return True

    def count(self, purpose: str, **add: float) -> None:
        with self._lock:
            u = self.usage[purpose]
            for name, value in add.items():
                setattr(u, name, getattr(u, name) + value)

    # ---- cache, never failing the plan

    def cache_get(self, keys: Sequence[str]) -> dict[str, CachedAnswer]:
        if not keys:
            return {}
        try:
            return dict(self.cache.get_many(list(keys)))
        except Exception as exc:  # noqa: BLE001 - a broken cache costs calls, never the plan
            log.warning("LLM cache lookup failed: %s", _short(exc))
            with self._lock:
                self.cache_errors.append(f"get: {_short(exc)}")
            return {}

    def cache_put(self, entries: Mapping[str, CachedAnswer]) -> None:
        if not entries:
            return
        try:
            self.cache.put_many(entries)
        except Exception as exc:  # noqa: BLE001
            log.warning("LLM cache write failed: %s", _short(exc))
            with self._lock:
                self.cache_errors.append(f"put: {_short(exc)}")

    # ---- one request

    def response_format(self, schema: Mapping[str, Any]) -> dict[str, Any]:
        """A JSON schema where litellm says the model supports one, else JSON mode."""
        litellm = litellm_module()
        try:
            if litellm.supports_response_schema(model=self.config.model):
                return {"type": "json_schema", "json_schema": dict(schema)}
        except Exception as exc:  # noqa: BLE001 - unknown model: JSON mode
            log.debug("litellm cannot tell whether %s supports a JSON schema: %s", self.config.model, _short(exc))
        return {"type": "json_object"}

    def complete(self, messages: Sequence[Mapping[str, str]], schema: Mapping[str, Any], purpose: str) -> Reply:
        """One HTTP request (the caller has taken it from the budget). Raises :class:`LLMError`."""
        litellm = litellm_module()
        cfg = self.config
        kwargs: dict[str, Any] = {
            "model": cfg.model, "messages": [dict(m) for m in messages], "timeout": cfg.timeout_s,
            "max_retries": 0, "num_retries": 0, "temperature": cfg.temperature, "drop_params": True,
            "response_format": self.response_format(schema),
        }
        if cfg.api_base:
            kwargs["api_base"] = cfg.api_base
        if cfg.api_key:
            kwargs["api_key"] = cfg.api_key
        attempt = 0
        while True:
            self.count(purpose, calls=1)
            t0 = time.perf_counter()  # the answered request's own time, without earlier attempts and waits
            try:
                response = litellm.completion(**kwargs)
                break
            except Exception as exc:  # noqa: BLE001 - every provider failure becomes a flagged fallback
                self.count(purpose, failed_calls=1)
                kind = _error_kind(litellm, exc)
                if attempt < cfg.retries and _retryable(litellm, exc) and self.take_call():
                    wait = retry_wait_s(cfg.retry_backoff_s, attempt, retry_after_s(exc))
                    attempt += 1
                    log.info("LLM %s request failed (%s), retry %d of %d in %.1f s: %s",
                             purpose, kind, attempt, cfg.retries, wait, _short(exc))
                    self.count(purpose, retries=1)
                    time.sleep(wait)
                    continue
                log.warning("LLM %s request failed (%s): %s", purpose, kind, _short(exc))
                raise LLMError(kind, _short(exc)) from None
        seconds = time.perf_counter() - t0
        try:
            text = response.choices[0].message.content
        except (AttributeError, IndexError, TypeError):
            text = None
        usage = getattr(response, "usage", None)
        pt = int(getattr(usage, "prompt_tokens", 0) or 0)
        ct = int(getattr(usage, "completion_tokens", 0) or 0)
        try:
            cost: float | None = float(litellm.completion_cost(completion_response=response))
        except Exception:  # noqa: BLE001 - a model missing from the local cost map: cost unknown
            cost = None
        self.count(purpose, prompt_tokens=pt, completion_tokens=ct, cost_usd=cost or 0.0,
                   cost_unknown_calls=1 if cost is None else 0)
        return Reply(text or "", pt, ct, cost, seconds)

    def usage_json(self) -> dict[str, Any]:
        with self._lock:
            total = self.usage["score"].add(self.usage["adjudication"])
            return {"usage": total.to_json(), "usage_by_purpose": {k: v.to_json() for k, v in self.usage.items()}}


__all__ = ["FALLBACK_KINDS", "LLMClient", "LLMError", "Reply", "Usage", "litellm_module"]
