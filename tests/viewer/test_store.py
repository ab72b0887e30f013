"""Reading sites and plans for the viewer: the catalog, plan documents, read-only engines, polling."""

from __future__ import annotations

import pytest
from sqlalchemy import text
from sqlalchemy.exc import OperationalError

from app.db import create_db_engine, migrate
from app.viewer.scene import build_scene
from app.viewer.server import Viewer
from app.viewer.store import PlanStore, StoreUnavailable, read_only_engine
from tests.conftest import wait_until
from tests.viewer.conftest import add_plan


@pytest.fixture
def store(seeded_db):
    engine = read_only_engine(seeded_db.url)
    yield PlanStore(engine)
    engine.dispose()


def test_the_catalog_lists_sites_and_only_succeeded_plans_newest_first(seeded_db, store, table1):
    add_plan(seeded_db.url, seeded_db.site_id, status="queued")
    failed = add_plan(seeded_db.url, seeded_db.site_id, status="failed", result={"status": "failed"})
    newer = add_plan(seeded_db.url, seeded_db.site_id, result=table1[1])
    catalog = store.catalog()
    assert [(s.id, s.name) for s in catalog.sites] == [(seeded_db.site_id, "table-1")]
    assert [p.id for p in catalog.plans[seeded_db.site_id]] == [newer, seeded_db.plan_id]
    assert catalog.latest_plan().id == newer and failed not in catalog.plan_ids()
    assert catalog.sites[0].label == f"#{seeded_db.site_id} table-1"
    assert catalog.plans[seeded_db.site_id][0].label.startswith(f"plan #{newer} · ")
    snapshot, result = store.plan(seeded_db.plan_id)
    assert result["status"] == "succeeded" and snapshot["site"]["name"] == "table-1"
    assert build_scene(snapshot, result).horizon > 0
    assert store.plan(seeded_db.plan_id) is store.plan(seeded_db.plan_id)  # cached: a succeeded plan never changes
    for bad in (failed, 10_000):
        with pytest.raises(KeyError, match="not a succeeded plan"):
            store.plan(bad)
    doc = store.site_document(seeded_db.site_id)
    assert [r["name"] for r in doc["robots"]] == ["A", "B", "C"] and build_scene(doc).status is None
    with pytest.raises(KeyError, match="does not exist"):
        store.site_document(999)


def test_the_viewer_engine_cannot_write(seeded_db, store):
    with store.engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM plans")).scalar() == 1
        with pytest.raises(OperationalError, match="readonly|read-only|query_only"):
            conn.execute(text("DELETE FROM plans"))
    writer = create_db_engine(seeded_db.url)
    with writer.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM plans")).scalar() == 1
    writer.dispose()


@pytest.mark.postgres
def test_the_viewer_engine_cannot_write_on_postgres(postgres_url):
    migrate(postgres_url)
    engine = read_only_engine(postgres_url)
    try:
        assert PlanStore(engine).catalog().sites is not None
        with engine.connect() as conn, pytest.raises(Exception, match="read-only transaction"):
            conn.execute(text("DELETE FROM plans"))
    finally:
        engine.dispose()


def test_a_missing_or_unmigrated_database_is_reported_and_never_created(tmp_path):
    path = tmp_path / "none.db"
    engine = read_only_engine(f"sqlite:///{path}")
    with pytest.raises(StoreUnavailable, match="no database file .* yet"):
        PlanStore(engine).catalog()
    assert not path.exists()
    empty = tmp_path / "empty.db"
    create_db_engine(f"sqlite:///{empty}").connect().close()
    engine = read_only_engine(f"sqlite:///{empty}")
    with pytest.raises(StoreUnavailable, match="hvbta migrate"):
        PlanStore(engine).catalog()
    engine.dispose()


def test_polling_sees_new_plans_and_keeps_the_last_catalog_when_the_database_fails(seeded_db, store, table1):
    viewer = Viewer(store, port=0, poll_seconds=60)  # not started: poll() is called by hand
    viewer.poll()
    assert viewer.catalog.plan_ids() == {seeded_db.plan_id} and viewer.problem is None
    viewer.poll()  # unchanged
    new = add_plan(seeded_db.url, seeded_db.site_id, result=table1[1])
    viewer.poll()
    assert viewer.catalog.plan_ids() == {seeded_db.plan_id, new}
    seeded_db.path.unlink()
    viewer.poll()
    assert "no database file" in viewer.problem and viewer.catalog.plan_ids() == {seeded_db.plan_id, new}


def test_viewer_arguments_are_checked(store):
    with pytest.raises(ValueError, match="poll_seconds"):
        Viewer(store, poll_seconds=0)
    with pytest.raises(ValueError, match="fps"):
        Viewer(store, fps=-1)


def test_a_reused_plan_id_is_not_served_from_the_cache(seeded_db, store, table1):
    """SQLite gives the id of a deleted last plan to the next one: the next catalog forgets the old documents."""
    from sqlalchemy import delete

    from app.db import create_db_engine, session_scope
    from app.models import Plan, utcnow

    pid = add_plan(seeded_db.url, seeded_db.site_id, result=table1[1])
    store.plan(pid)  # cached
    engine = create_db_engine(seeded_db.url)
    try:
        with session_scope(engine) as session:
            session.exec(delete(Plan).where(Plan.id == pid))  # type: ignore[call-overload]
    finally:
        engine.dispose()
    deleted_at = utcnow()  # after the first plan's finish time
    wait_until(lambda: utcnow() > deleted_at, what="the clock to pass the first plan's finish time")  # the new one differs
    again = add_plan(seeded_db.url, seeded_db.site_id, result=dict(table1[1], marker="the new plan"))
    assert again == pid  # SQLite reused the id
    store.catalog()
    _, result = store.plan(pid)
    assert result.get("marker") == "the new plan"
