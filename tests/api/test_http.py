"""Idempotency-Key on POSTs, and problem+json for every kind of HTTP error."""

from __future__ import annotations

import pytest

from tests.api.harness import Api
from tests.api.test_sites import problem


def test_retry_with_the_same_key_returns_the_first_answer(api: Api):
    me = api.key("manager")
    headers = me | {"Idempotency-Key": "create-north-1"}
    body = {"name": "north", "width": 4, "height": 4}
    first = api.client.post("/v1/sites", json=body, headers=headers)
    again = api.client.post("/v1/sites", json=body, headers=headers)
    assert first.status_code == again.status_code == 201
    assert again.json() == first.json() and again.headers["idempotent-replayed"] == "true"
    assert api.client.get("/v1/sites", headers=me).json()["total"] == 1
    other = problem(api.client.post("/v1/sites", json=body | {"width": 5}, headers=headers), 422)
    assert other["errors"] == [{"field": "header.idempotency-key", "message": "already used with another request"}]
    elsewhere = problem(api.client.post("/v1/sites/import", json={"site": body}, headers=headers), 422)
    assert elsewhere["errors"][0]["field"] == "header.idempotency-key"
    someone_else = api.key("manager") | {"Idempotency-Key": "create-north-1"}
    assert api.client.post("/v1/sites", json=body, headers=someone_else).status_code == 201
    assert api.client.get("/v1/sites", headers=me).json()["total"] == 1


def test_a_rejected_request_is_replayed_too_and_a_401_is_not_recorded(api: Api):
    me = api.key("manager")
    headers = me | {"Idempotency-Key": "k"}
    bad = {"name": "x", "width": 0, "height": 1}
    assert api.client.post("/v1/sites", json=bad, headers=headers).status_code == 422
    replay = api.client.post("/v1/sites", json=bad, headers=headers)
    assert replay.status_code == 422 and replay.headers["idempotent-replayed"] == "true"
    assert replay.headers["content-type"] == "application/problem+json"
    unauth = {"Authorization": "Bearer hvbta_wrong", "Idempotency-Key": "k2"}
    assert api.client.post("/v1/sites", json={"name": "a", "width": 1, "height": 1}, headers=unauth).status_code == 401
    assert api.client.post("/v1/sites", json={"name": "a", "width": 1, "height": 1}, headers=unauth).status_code == 401


def test_idempotency_records_expire(api: Api, tmp_path):
    from datetime import timedelta

    from sqlmodel import Session, select

    from app.models import IdempotencyRecord, utcnow
    from tests.api.harness import make_api

    headers = api.admin | {"Idempotency-Key": "old"}
    assert api.client.post("/v1/sites", json={"name": "a", "width": 1, "height": 1}, headers=headers).status_code == 201
    with Session(api.engine) as session:
        record = session.exec(select(IdempotencyRecord).where(IdempotencyRecord.key == "old")).one()
        record.created_at = utcnow() - timedelta(hours=2)
        session.add(record)
        session.commit()
    with make_api(api.backend, api.url, api.engine, tmp_path, idempotency_ttl_hours=1) as short:
        again = short.client.post("/v1/sites", json={"name": "b", "width": 1, "height": 1}, headers=headers)
    assert again.status_code == 201 and "idempotent-replayed" not in again.headers and again.json()["name"] == "b"


@pytest.mark.parametrize("key", ["", "x" * 256])
def test_bad_idempotency_keys(api: Api, key: str):
    body = problem(api.client.post("/v1/sites", json={"name": "a", "width": 1, "height": 1},
                                   headers=api.admin | {"Idempotency-Key": key}), 422)
    assert body["errors"][0]["field"] == "header.idempotency-key"


def test_http_errors_are_problems(api: Api):
    assert problem(api.client.get("/v1/nothing-here", headers=api.admin), 404)["detail"] == "no route GET /v1/nothing-here"
    problem(api.client.put("/v1/sites", headers=api.admin), 405)
    bad_json = problem(api.client.post("/v1/sites", content=b"{not json", headers=api.admin | {"content-type": "application/json"}), 422)
    assert "not valid JSON" in bad_json["errors"][0]["message"]
    json_header = api.admin | {"content-type": "application/json"}
    not_utf8 = problem(api.client.post("/v1/sites", content=b'{"name": "\xff"}', headers=json_header), 422)
    assert "UTF-8" in not_utf8["errors"][0]["message"] or "JSON" in not_utf8["errors"][0]["message"]
    no_body = problem(api.client.post("/v1/sites", headers=api.admin), 422)
    assert no_body["errors"][0]["message"] == "a JSON body is required"
    assert problem(api.client.get("/v1/sites/abc", headers=api.admin), 422)["errors"][0]["field"] == "path.site_id"


def test_dashboard_placeholder_and_docs(api: Api):
    page = api.client.get("/")
    assert page.status_code == 200 and "dashboard" in page.text.lower()
    assert api.client.get("/v1/docs").status_code == 200


def test_a_retry_while_the_first_still_runs_is_a_conflict(api: Api):
    from sqlmodel import Session

    from app.api.middleware import caller_scope
    from app.models import IdempotencyRecord

    who = caller_scope({"headers": [(b"authorization", api.admin["Authorization"].encode())]})
    with Session(api.engine) as session:
        session.add(IdempotencyRecord(scope=who, key="busy", request_hash="x" * 64, status_code=0, content_type="", body=b""))
        session.commit()
    body = problem(api.client.post("/v1/sites", json={"name": "a"}, headers=api.admin | {"Idempotency-Key": "busy"}), 422)
    assert body["errors"][0]["message"] == "already used with another request"


def test_in_progress_record_answers_409_until_abandoned(api: Api):
    import hashlib
    from datetime import timedelta

    from sqlmodel import Session, select

    from app.api.middleware import caller_scope
    from app.models import IdempotencyRecord, utcnow

    raw = b'{"name": "a", "width": 1, "height": 1}'
    digest = hashlib.sha256(b"\n".join([b"POST", b"/v1/sites", b"", raw])).hexdigest()
    who = caller_scope({"headers": [(b"authorization", api.admin["Authorization"].encode())]})
    with Session(api.engine) as session:
        session.add(IdempotencyRecord(scope=who, key="running", request_hash=digest, status_code=0, content_type="", body=b""))
        session.commit()
    headers = api.admin | {"Idempotency-Key": "running", "content-type": "application/json"}
    body = problem(api.client.post("/v1/sites", content=raw, headers=headers), 409)
    assert "still being processed" in body["detail"]
    with Session(api.engine) as session:  # the first attempt's process died long ago
        record = session.exec(select(IdempotencyRecord).where(IdempotencyRecord.key == "running")).one()
        record.created_at = utcnow() - timedelta(minutes=10)
        session.add(record)
        session.commit()
    retried = api.client.post("/v1/sites", content=raw, headers=headers)
    assert retried.status_code == 201 and "idempotent-replayed" not in retried.headers
    assert api.client.post("/v1/sites", content=raw, headers=headers).headers["idempotent-replayed"] == "true"


def test_a_lost_race_on_a_unique_name_is_a_conflict(api: Api, monkeypatch):
    from app import documents

    site = api.import_table1(api.admin)
    monkeypatch.setattr(documents, "_check_new_robots", lambda *args, **kwargs: [])  # as if a concurrent insert won
    body = problem(api.client.post(f"/v1/sites/{site['id']}/robots", json={"name": "A", "start": [4, 4]}, headers=api.admin), 409)
    assert "concurrent" in body["detail"]
    monkeypatch.undo()
    assert api.client.get(f"/v1/sites/{site['id']}/robots", headers=api.admin).json()["total"] == 3


def test_unexpected_errors_are_500_problems(api_sqlite: Api, caplog):
    def boom() -> None:
        raise RuntimeError("kaput")

    api_sqlite.app.add_api_route("/v1/boom", boom, tags=["test"])
    api_sqlite.app.router.routes.insert(0, api_sqlite.app.router.routes.pop())  # before the static mount at /
    response = api_sqlite.client.get("/v1/boom")
    body = problem(response, 500)
    assert "kaput" not in response.text and body["type"] == "urn:hvbta:problem:internal"
    assert any("unhandled error" in r.getMessage() for r in caplog.records)


def test_health_is_503_when_the_database_is_unreachable(tmp_path):
    from fastapi.testclient import TestClient

    from app.api import create_app
    from app.config import Settings
    from app.db import create_db_engine

    url = "postgresql+psycopg://nobody@127.0.0.1:1/none"
    engine = create_db_engine(url)
    with TestClient(create_app(Settings(database_url=url, data_dir=tmp_path), engine=engine)) as client:
        body = problem(client.get("/v1/health"), 503)
    engine.dispose()
    assert "unreachable" in body["detail"]


@pytest.mark.parametrize("path", ["/v1/keys", "/v1/sites"])
def test_a_revoked_key_gets_no_replay(api: Api, path: str):
    role = "admin" if path == "/v1/keys" else "manager"
    caller = api.key(role, "soon revoked")
    body = {"name": "minted", "role": "admin"} if path == "/v1/keys" else {"name": "north", "width": 4, "height": 4}
    headers = caller | {"Idempotency-Key": "k1"}
    assert api.client.post(path, json=body, headers=headers).status_code == 201
    me = api.client.get("/v1/keys/me", headers=caller).json()["key_id"]
    assert api.client.delete(f"/v1/keys/{me}", headers=api.admin).status_code == 204
    again = api.client.post(path, json=body, headers=headers)
    problem(again, 401)
    assert "idempotent-replayed" not in again.headers and "key" not in again.json()


def test_a_new_key_is_never_stored_nor_replayed(api: Api):
    from sqlmodel import Session, select

    from app.models import IdempotencyRecord

    headers = api.admin | {"Idempotency-Key": "mint-1"}
    first = api.client.post("/v1/keys", json={"name": "minted once", "role": "admin"}, headers=headers)
    assert first.status_code == 201 and first.headers["cache-control"] == "no-store"
    secret = first.json()["key"]
    with Session(api.engine) as session:
        bodies = [r.body for r in session.exec(select(IdempotencyRecord))]
    assert bodies and not any(secret.encode() in body or secret[6:].encode() in body for body in bodies)
    again = problem(api.client.post("/v1/keys", json={"name": "minted once", "role": "admin"}, headers=headers), 409)
    assert f"(id {first.json()['id']})" in again["detail"] and secret not in str(again)
    keys = api.client.get("/v1/keys", params={"limit": 1000}, headers=api.admin).json()["data"]
    assert [k["name"] for k in keys].count("minted once") == 1


def test_the_connection_stays_usable_after_a_500(api_sqlite: Api):
    import socket

    from tests.api.harness import serve_in_thread

    def boom() -> None:
        raise RuntimeError("kaput")

    api_sqlite.app.add_api_route("/v1/boom", boom, tags=["test"])
    api_sqlite.app.router.routes.insert(0, api_sqlite.app.router.routes.pop())
    with serve_in_thread(api_sqlite.app) as base:
        host, port = base.removeprefix("http://").split(":")
        with socket.create_connection((host, int(port)), timeout=10) as sock:
            reader = sock.makefile("rb")

            def ask(path: str) -> tuple[int, dict[str, str], bytes]:
                sock.sendall(f"GET {path} HTTP/1.1\r\nHost: {host}\r\n\r\n".encode())
                status = int(reader.readline().split()[1])
                headers = {}
                while (line := reader.readline()) not in (b"\r\n", b""):
                    name, _, value = line.decode().partition(":")
                    headers[name.strip().lower()] = value.strip()
                return status, headers, reader.read(int(headers.get("content-length", 0)))

            status, headers, body = ask("/v1/boom")
            assert status == 500 and b"internal" in body and headers.get("connection") != "close"
            status, _, body = ask("/v1/health")  # the same connection
            assert status == 200 and b'"ok"' in body
        import httpx

        with httpx.Client(base_url=base) as client:
            assert client.get("/v1/boom").status_code == 500
            assert client.get("/v1/health").status_code == 200
