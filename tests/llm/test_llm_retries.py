"""Retries of rate-limited and failed requests: how many, what they cost, what is not retried."""

from __future__ import annotations

import threading
from types import SimpleNamespace
from typing import Any

import pytest

from app.config import Settings
from app.llm.retry import MAX_RETRY_WAIT_S, retry_after_s, retry_wait_s
from app.llm.setup import llm_config
from tests.llm import fake_llm
from tests.llm.conftest import MODEL, storm_document
from tests.llm.fake_llm import anchoring_scores
from tests.llm.test_llm_plan import cell, plan

FAST = {"retries": 2, "retry_backoff_s": 0.01}


def failing_first(times: int, status: int) -> Any:
    """``status`` for the first ``times`` requests, then good anchoring scores."""
    good = fake_llm.scores(anchoring_scores)
    seen = {"n": 0}
    lock = threading.Lock()

    def behaviour(body: dict[str, Any]) -> fake_llm.Reply:
        with lock:
            seen["n"] += 1
            n = seen["n"]
        return fake_llm.Reply(status=status, error="busy, try again") if n <= times else good(body)

    return behaviour


@pytest.mark.parametrize("status", [429, 500, 503])
def test_a_passing_failure_is_retried_and_the_answer_used(server, status):
    server.reset(failing_first(1, status))
    out = plan(server, storm_document(), **FAST)
    assert len(server.requests) == 2
    assert out["assignment"] == {"heavy-anchor": ["Anchor modules"]}  # the LLM's answer, not the fallback's
    assert cell(out, "heavy-anchor", "Anchor modules")["source"] == "llm"
    u = out["llm"]["report"]["usage"]
    assert (u["calls"], u["failed_calls"], u["retries"]) == (2, 1, 1)
    assert out["llm"]["report"]["fallback_cells"] == 0


def test_a_lasting_failure_is_retried_up_to_the_limit_then_falls_back(server):
    server.reset(fake_llm.http_error(500, "the model crashed"))
    out = plan(server, storm_document(), **FAST)
    assert len(server.requests) == 3  # the request and two retries
    rep = out["llm"]["report"]
    assert rep["fallback_cells_by_kind"] == {"provider_error": 3}
    assert (rep["usage"]["calls"], rep["usage"]["failed_calls"], rep["usage"]["retries"]) == (3, 3, 2)
    assert out["assignment"] == {"survey-drone": ["Anchor modules"]}  # the keyword fallback's


@pytest.mark.parametrize(("behaviour", "overrides", "kind"), [
    (fake_llm.http_error(400, "bad request"), {}, "provider_error"),
    (fake_llm.http_error(401, "wrong key"), {}, "provider_error"),
    (fake_llm.timeout(3.0), {"timeout_s": 0.5}, "timeout"),
])
def test_refusals_and_timeouts_are_not_retried(server, behaviour, overrides, kind):
    server.reset(behaviour)
    out = plan(server, storm_document(), **FAST, **overrides)
    assert len(server.requests) == 1
    assert out["llm"]["report"]["fallback_cells_by_kind"] == {kind: 3}
    assert out["llm"]["report"]["usage"]["retries"] == 0


def test_retries_come_out_of_the_budget(server):
    server.reset(fake_llm.http_error(429, "slow down"))
    out = plan(server, storm_document(), **FAST, max_calls_per_plan=2)
    assert len(server.requests) == 2  # one retry: the budget had one call left, not two
    rep = out["llm"]["report"]
    assert rep["usage"]["retries"] == 1 and rep["fallback_cells_by_kind"] == {"rate_limited": 3}


def test_retries_off(server):
    server.reset(fake_llm.http_error(503, "overloaded"))
    out = plan(server, storm_document(), retries=0)
    assert len(server.requests) == 1 and out["llm"]["report"]["usage"]["retries"] == 0


def test_retry_after_is_read_in_seconds():
    def error(headers: Any) -> Exception:
        exc = Exception("rate limited")
        exc.response = SimpleNamespace(headers=headers)  # type: ignore[attr-defined]
        return exc

    assert retry_after_s(error({"retry-after": "2"})) == 2.0
    assert retry_after_s(error({"retry-after": "0.5"})) == 0.5
    assert retry_after_s(error({"retry-after": "Wed, 21 Oct 2026 07:28:00 GMT"})) is None  # a date: not used
    assert retry_after_s(error({})) is None
    assert retry_after_s(Exception("no response")) is None


def test_the_wait_doubles_honours_retry_after_and_is_capped():
    assert [retry_wait_s(1.0, k, None) for k in range(3)] == [1.0, 2.0, 4.0]
    assert retry_wait_s(1.0, 0, 5.0) == 5.0  # the provider asks for longer
    assert retry_wait_s(1.0, 2, 0.5) == 4.0  # the backoff is longer
    assert retry_wait_s(1.0, 0, 3600.0) == MAX_RETRY_WAIT_S == retry_wait_s(10.0, 5, None)


def test_the_settings_reach_the_config_and_wrong_values_name_the_variable():
    cfg = llm_config(Settings(llm_model=MODEL, llm_retries=5, llm_retry_backoff_seconds=0.25))
    assert (cfg.retries, cfg.retry_backoff_s) == (5, 0.25)
    with pytest.raises(ValueError, match="llm_retries"):
        Settings(llm_model=MODEL, llm_retries=-1)
    with pytest.raises(ValueError, match="llm_retry_backoff_seconds"):
        Settings(llm_model=MODEL, llm_retry_backoff_seconds=float("nan"))
