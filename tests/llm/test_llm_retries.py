"""Retries of rate-limited and failed requests: how many, what they cost, what is not retried."""

from __future__ import annotations

import threading
import time
from datetime import UTC, datetime, timedelta
from email.utils import format_datetime
from types import SimpleNamespace
from typing import Any

import pytest

from app.config import Settings
from app.llm import client as client_module
from app.llm.retry import (
    MAX_RETRY_WAIT_S,
    parse_retry_after,
    retry_after_s,
    retry_wait_s,
)
from app.llm.setup import llm_config
from tests.llm import fake_llm
from tests.llm.conftest import MODEL, storm_document
from tests.llm.fake_llm import anchoring_scores
from tests.llm.test_llm_plan import cell, plan

FAST = {"retries": 2, "retry_backoff_s": 0.01}


def failing_first(times: int, status: int, headers: dict[str, str] | None = None) -> Any:
    """``status`` (with ``headers``) for the first ``times`` requests, then good anchoring scores."""
    good = fake_llm.scores(anchoring_scores)
    seen = {"n": 0}
    lock = threading.Lock()

    def behaviour(body: dict[str, Any]) -> fake_llm.Reply:
        with lock:
            seen["n"] += 1
            n = seen["n"]
        if n <= times:
            return fake_llm.Reply(status=status, error="busy, try again", headers=dict(headers or {}))
        return good(body)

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


NOW = datetime(2026, 10, 21, 7, 28, 0, tzinfo=UTC)


def test_retry_after_is_read_from_the_failed_answer():
    def error(headers: Any) -> Exception:
        exc = Exception("rate limited")
        exc.response = SimpleNamespace(headers=headers)  # type: ignore[attr-defined]
        return exc

    assert retry_after_s(error({"retry-after": "2"})) == 2.0
    assert retry_after_s(error({"retry-after": "0.5"})) == 0.5
    assert retry_after_s(error({"retry-after": "Wed, 21 Oct 2026 07:28:12 GMT"}), NOW) == 12.0
    assert retry_after_s(error({})) is None
    assert retry_after_s(error(None)) is None
    assert retry_after_s(Exception("no response")) is None


def test_retry_after_in_seconds_or_as_an_http_date():
    assert parse_retry_after("120", NOW) == 120.0
    assert parse_retry_after(" 0.5 ", NOW) == 0.5
    assert parse_retry_after(3, NOW) == 3.0
    assert parse_retry_after("Wed, 21 Oct 2026 07:28:30 GMT", NOW) == 30.0  # the IMF-fixdate of RFC 9110
    assert parse_retry_after("Wednesday, 21-Oct-26 07:28:30 GMT", NOW) == 30.0  # obsolete RFC 850 form
    assert parse_retry_after("Wed Oct 21 07:28:30 2026", NOW) == 30.0  # obsolete asctime form (GMT)
    assert parse_retry_after("Wed, 21 Oct 2026 09:28:30 +0200", NOW) == 30.0  # an offset is applied
    assert parse_retry_after("Wed, 21 Oct 2026 07:28:30 GMT", NOW.replace(tzinfo=None)) == 30.0  # a naive clock: UTC
    assert parse_retry_after("Wed, 21 Oct 2026 08:28:00 GMT", NOW) == 3600.0  # parsed as asked; capped later


def test_retry_after_now_past_or_negative_asks_for_no_wait():
    assert parse_retry_after("Wed, 21 Oct 2026 07:28:00 GMT", NOW) == 0.0
    assert parse_retry_after("Tue, 20 Oct 2026 07:28:00 GMT", NOW) == 0.0
    assert parse_retry_after("Thu, 01 Jan 1970 00:00:00 GMT", NOW) == 0.0
    assert parse_retry_after("-5", NOW) == 0.0
    assert parse_retry_after("0", NOW) == 0.0


@pytest.mark.parametrize("garbage", [None, "", "  ", "soon", "12 monkeys", "nan", "inf", "-inf", "1e999",
                                     "Wed, 32 Oct 2026 07:28:00 GMT", "Wed, 21 Oct 2026 25:00:00 GMT", "GMT", True,
                                     ["2"]])
def test_an_unreadable_retry_after_is_ignored(garbage):
    assert parse_retry_after(garbage, NOW) is None
    assert retry_wait_s(1.0, 1, parse_retry_after(garbage, NOW)) == 2.0  # the backoff alone


def test_retry_after_dates_are_measured_from_the_current_time_by_default():
    soon = format_datetime(datetime.now(UTC) + timedelta(seconds=20), usegmt=True)
    assert 15.0 <= (parse_retry_after(soon) or 0.0) <= 20.0


@pytest.fixture()
def waits(monkeypatch) -> list[float]:
    """The client's waits before retries, recorded instead of slept."""
    recorded: list[float] = []
    monkeypatch.setattr(client_module, "time", SimpleNamespace(perf_counter=time.perf_counter, sleep=recorded.append))
    return recorded


def in_seconds(seconds: float) -> str:
    return format_datetime(datetime.now(UTC) + timedelta(seconds=seconds), usegmt=True)


@pytest.mark.parametrize(("header", "low", "high"), [
    (lambda: in_seconds(20), 15.0, 20.0),  # a date: its distance from now (whole seconds)
    (lambda: "7", 7.0, 7.0),  # seconds
    (lambda: in_seconds(3600), MAX_RETRY_WAIT_S, MAX_RETRY_WAIT_S),  # capped
    (lambda: in_seconds(-3600), FAST["retry_backoff_s"], FAST["retry_backoff_s"]),  # past: no wait asked, the backoff
    (lambda: "later, maybe", FAST["retry_backoff_s"], FAST["retry_backoff_s"]),  # unreadable: the backoff
])
def test_the_servers_retry_after_sets_the_wait(server, waits, header, low, high):
    server.reset(failing_first(1, 429, headers={"Retry-After": header()}))
    out = plan(server, storm_document(), **FAST)
    assert len(server.requests) == 2
    assert cell(out, "heavy-anchor", "Anchor modules")["source"] == "llm"
    assert len(waits) == 1 and low <= waits[0] <= high, waits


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
