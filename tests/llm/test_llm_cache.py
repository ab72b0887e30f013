"""The database answer cache (llm_answers, migration 0002) and llm_hooks, the one entry point."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import Engine, func
from sqlmodel import Session, select

from app.config import Settings
from app.db import create_db_engine, migrate
from app.engine.pipeline import PlanOptions, run_plan
from app.engine.profiles import load_scenario
from app.llm.cache import CachedAnswer, MemoryAnswerCache
from app.llm.database import DatabaseAnswerCache
from app.llm.prompts import SCORE_PROMPT_VERSION
from app.llm.setup import LLMSettingsError, llm_hooks
from app.llm.stage import LLMAdjudicator, LLMScorer
from app.models import LLMAnswer
from tests.llm import fake_llm
from tests.llm.conftest import MODEL, storm_document
from tests.llm.fake_llm import FakeLLMServer, anchoring_scores
from tests.llm.test_llm_plan import ADJUDICATION_SCENARIO, CLOSE, cell


def settings_for(server: FakeLLMServer, **changes: Any) -> Settings:
    values: dict[str, Any] = {"llm_model": MODEL, "llm_api_base": server.url, "llm_api_key": "test-key",
                              "_env_file": None}
    values.update(changes)
    return Settings(**values)


@pytest.fixture()
def sqlite_engine(tmp_path: Path) -> Engine:
    url = f"sqlite:///{tmp_path / 'hvbta.db'}"
    migrate(url)
    engine = create_db_engine(url)
    yield engine
    engine.dispose()


def rows(engine: Engine) -> int:
    with Session(engine) as s:
        return s.exec(select(func.count()).select_from(LLMAnswer)).one()


def run(server: FakeLLMServer, engine: Engine | None, doc: dict[str, Any], options: PlanOptions | None = None) -> dict[str, Any]:
    stage, adjudicator = llm_hooks(settings_for(server), engine)  # one pair per plan
    return json.loads(json.dumps(run_plan(load_scenario(doc), options, llm=stage, adjudicator=adjudicator).to_json()))


def test_a_second_identical_plan_makes_no_request(server, sqlite_engine):
    server.reset(fake_llm.scores(anchoring_scores))
    first = run(server, sqlite_engine, storm_document())
    assert len(server.requests) == 1 and rows(sqlite_engine) == 3  # one row per robot–task pair
    assert first["llm"]["report"]["cache"] == "database"
    server.reset(fake_llm.scores(anchoring_scores))
    second = run(server, sqlite_engine, storm_document())
    assert server.requests == []
    assert second["assignment"] == first["assignment"] == {"heavy-anchor": ["Anchor modules"]}
    assert second["suitability"]["scores"] == first["suitability"]["scores"]
    heavy = cell(second, "heavy-anchor", "Anchor modules")
    assert heavy["source"] == "llm" and heavy["cached"] is True and heavy["model"] == MODEL
    assert heavy["rationale"] == cell(first, "heavy-anchor", "Anchor modules")["rationale"] and heavy["confidence"] == 0.9
    rep = second["llm"]["report"]
    assert (rep["cached_cells"], rep["usage"]["calls"], rep["usage"]["cache_hits"], rep["usage"]["total_tokens"]) == (3, 0, 3, 0)
    saved = rep["usage"]["cost_saved_usd"]
    assert saved == pytest.approx(first["llm"]["report"]["usage"]["cost_usd"], rel=1e-6) and saved > 0
    # robots that moved and a task that started are the same question: still no request
    moved = storm_document()
    moved["robots"][1]["start"] = [6, 3]
    moved["tasks"][0]["status"] = "in_progress"
    server.reset(fake_llm.scores(anchoring_scores))
    run(server, sqlite_engine, moved)
    assert server.requests == []
    # one robot's profile changed: only that robot is asked again
    changed = storm_document()
    changed["robots"][2]["description"] = "Welds steel joints and sets anchor bolts."
    server.reset(fake_llm.scores(anchoring_scores))
    out = run(server, sqlite_engine, changed)
    assert [[r["name"] for r in d["robots"]] for d in server.documents()] == [["welder"]]
    assert out["llm"]["report"]["cached_cells"] == 2 and rows(sqlite_engine) == 4


def test_adjudications_are_cached_too(server, sqlite_engine):
    server.reset(fake_llm.scores(anchoring_scores, adjudicate="B"))
    first = run(server, sqlite_engine, ADJUDICATION_SCENARIO, CLOSE)
    assert len(server.requests) == 1
    server.reset(fake_llm.scores(anchoring_scores, adjudicate="A"))  # would choose otherwise: the cache answers
    second = run(server, sqlite_engine, ADJUDICATION_SCENARIO, CLOSE)
    assert server.requests == [] and second["assignment"] == first["assignment"] == {"p": ["t2"], "q": ["t1"]}
    assert second["llm"]["report"]["adjudications"][0]["cached"] is True


def test_a_broken_cache_costs_requests_not_the_plan(server, tmp_path):
    engine = create_db_engine(f"sqlite:///{tmp_path / 'empty.db'}")  # never migrated: no llm_answers table
    server.reset(fake_llm.scores(anchoring_scores))
    out = run(server, engine, storm_document())
    engine.dispose()
    assert out["status"] == "succeeded" and out["assignment"] == {"heavy-anchor": ["Anchor modules"]}
    assert len(server.requests) == 1
    errors = out["llm"]["report"]["cache_errors"]
    assert errors[0].startswith("get: OperationalError") and errors[1].startswith("put: OperationalError")


def test_llm_hooks_without_a_model_or_an_engine(server):
    assert llm_hooks(Settings(_env_file=None)) == (None, None)  # the default: no model, no LLM
    stage, adjudicator = llm_hooks(settings_for(server))
    assert isinstance(stage, LLMScorer) and isinstance(adjudicator, LLMAdjudicator)
    assert stage.client is adjudicator.client and isinstance(stage.client.cache, MemoryAnswerCache)
    c = stage.client.config
    assert (c.model, c.api_base, c.api_key, c.timeout_s, c.max_concurrency, c.max_calls_per_plan, c.max_robots_per_prompt) \
        == (MODEL, server.url, "test-key", 30.0, 4, 50, 12)


def test_llm_hooks_name_a_model_litellm_does_not_know(server):
    with pytest.raises(LLMSettingsError, match=r"^HVBTA_LLM_MODEL: 'gpt-nonsense-9' names no provider litellm knows"):
        llm_hooks(settings_for(server, llm_model="gpt-nonsense-9"))


def _entry(score: float) -> CachedAnswer:
    return CachedAnswer(MODEL, SCORE_PROMPT_VERSION, {"task": {"name": "t"}}, {"score": score, "rationale": "r",
                                                                               "confidence": 1.0}, 10, 2, 0.001)


def check_cache(engine: Engine) -> None:
    cache = DatabaseAnswerCache(engine)
    keys = [f"{k:064x}" for k in range(700)]  # more than one query's chunk
    cache.put_many({k: _entry(0.25) for k in keys})
    cache.put_many({keys[0]: _entry(0.75)})  # the same question answered again (a racing plan): the first stays
    got = cache.get_many(keys + ["f" * 64])
    assert len(got) == 700 and got[keys[0]] == _entry(0.25) and got[keys[-1]].cost_usd == 0.001


def test_the_database_cache_on_sqlite(sqlite_engine):
    check_cache(sqlite_engine)


@pytest.mark.postgres
def test_the_database_cache_on_postgresql(postgres_url):
    migrate(postgres_url)
    engine = create_db_engine(postgres_url)
    try:
        check_cache(engine)
    finally:
        with engine.begin() as conn:
            conn.execute(LLMAnswer.__table__.delete())
        engine.dispose()
