"""Robot and task pages are bound to the site's revision: an ETag, 304, and kept answers sent again only while they hold."""

from __future__ import annotations

import pytest

from app.api.auth import SiteHead
from app.api.cache import Answer, Answers, etag_matches
from tests.api.harness import Api, make_api


def _tasks(api: Api, site: dict, n: int) -> None:
    tasks = [{"name": f"t{i}", "location": [i % 10, i // 10 + 6]} for i in range(n)]
    response = api.client.post(f"/v1/sites/{site['id']}/tasks/bulk", json={"tasks": tasks}, headers=api.admin)
    assert response.status_code == 201, response.text


def test_a_page_is_sent_again_until_the_site_changes(api: Api):
    site = api.import_table1(api.admin)
    url = f"/v1/sites/{site['id']}/tasks"
    answers: Answers = api.app.state.answers
    first = api.client.get(url, headers=api.admin)
    assert first.status_code == 200 and first.headers["cache-control"] == "private, no-cache"
    etag = first.headers["etag"]
    assert etag.startswith('W/"')
    hits = answers.hits
    again = api.client.get(url, headers=api.admin)
    assert again.content == first.content and answers.hits == hits + 1
    assert again.headers["content-type"] == "application/json" and again.headers["etag"] == etag
    task_id = first.json()["data"][0]["id"]
    assert api.client.patch(f"{url}/{task_id}", json={"priority": 7}, headers=api.admin).status_code == 200
    changed = api.client.get(url, headers=api.admin)
    assert changed.json()["data"][0]["priority"] == 7 and changed.headers["etag"] != etag
    assert answers.hits == hits + 1  # the kept answer no longer held: the route answered
    filtered = api.client.get(url, params={"status": "done"}, headers=api.admin).json()
    assert filtered["total"] == 0


def test_if_none_match_gets_304_from_the_route_and_from_the_cache(api: Api):
    """A client that kept the page asks with its ETag: 304 and no body, whether the page was kept here or
    not (the route answers for a query nothing was kept for); a stale ETag gets the new page."""
    site = api.import_table1(api.admin)
    url = f"/v1/sites/{site['id']}/robots"
    first = api.client.get(url, headers=api.admin)
    etag = first.headers["etag"]
    answers: Answers = api.app.state.answers
    hits = answers.hits
    for params, sent_again in (({"limit": 50}, 0), ({}, 1)):  # the same page: the route (nothing kept), then the cache
        answer = api.client.get(url, params=params, headers=api.admin | {"If-None-Match": etag})
        assert answer.status_code == 304 and answer.content == b"" and answer.headers["etag"] == etag
        assert answer.headers["cache-control"] == "private, no-cache" and answers.hits == hits + sent_again
    listed = api.client.get(url, headers=api.admin | {"If-None-Match": f'"other", {etag}'})
    assert listed.status_code == 304
    robot_id = first.json()["data"][0]["id"]
    assert api.client.patch(f"{url}/{robot_id}", json={"name": "renamed"}, headers=api.admin).status_code == 200
    stale = api.client.get(url, headers=api.admin | {"If-None-Match": etag})
    assert stale.status_code == 200 and stale.json()["data"][0]["name"] == "renamed" and stale.headers["etag"] != etag


def test_a_kept_answer_goes_only_to_callers_who_may_see_the_site(api: Api):
    """Another manager asking for the same URL gets the route's 404, a missing or unknown key the route's
    401, a revoked key 401; the owner and an admin get the kept answer."""
    owner = api.key("manager", "owner")
    site = api.site(owner)
    url = f"/v1/sites/{site['id']}/tasks"
    first = api.client.get(url, headers=owner)
    assert first.status_code == 200
    answers: Answers = api.app.state.answers
    hits = answers.hits
    stranger = api.key("manager", "stranger")
    for headers, status in ((stranger, 404), ({}, 401), ({"Authorization": owner["Authorization"] + "x"}, 401)):
        refused = api.client.get(url, headers=headers)
        assert refused.status_code == status and refused.headers["content-type"] == "application/problem+json"
    assert answers.hits == hits
    for headers in (owner, api.admin):
        again = api.client.get(url, headers=headers)
        assert again.status_code == 200 and again.content == first.content
    assert answers.hits == hits + 2
    me = api.client.get("/v1/keys/me", headers=owner).json()
    assert api.client.delete(f"/v1/keys/{me['key_id']}", headers=api.admin).status_code == 204
    refused = api.client.get(url, headers=owner)
    assert refused.status_code == 401 and refused.headers["content-type"] == "application/problem+json"
    assert answers.hits == hits + 2


def test_a_deleted_site_is_not_answered_from_the_cache(api: Api):
    site = api.site(api.admin)
    url = f"/v1/sites/{site['id']}/robots"
    assert api.client.get(url, headers=api.admin).status_code == 200
    assert api.client.delete(f"/v1/sites/{site['id']}", headers=api.admin).status_code == 204
    gone = api.client.get(url, headers=api.admin)
    assert gone.status_code == 404 and gone.headers["content-type"] == "application/problem+json"


def test_a_bad_query_is_never_kept(api: Api):
    site = api.site(api.admin)
    url = f"/v1/sites/{site['id']}/tasks"
    for _ in range(2):
        refused = api.client.get(url, params={"limit": 0}, headers=api.admin)
        assert refused.status_code == 422 and refused.json()["errors"][0]["field"] == "query.limit"


def test_a_stale_answer_costs_one_head_query(api: Api, monkeypatch: pytest.MonkeyPatch):
    """The head query read to check a kept answer is the one the routes use for the request."""
    site = api.site(api.admin)
    url = f"/v1/sites/{site['id']}/tasks"
    assert api.client.get(url, headers=api.admin).status_code == 200
    _tasks(api, site, 3)  # a new revision: the kept answer no longer holds
    reader = api.app.state.head_reader
    reads: list[int | None] = []
    read = reader.read

    async def counted(token: str | None, site_id: int | None):
        reads.append(site_id)
        return await read(token, site_id)

    monkeypatch.setattr(reader, "read", counted)
    page = api.client.get(url, headers=api.admin)
    assert page.status_code == 200 and page.json()["total"] == 3
    assert reads == [site["id"]]


def test_the_cache_can_be_turned_off(api_sqlite: Api, tmp_path):
    with make_api("sqlite", api_sqlite.url, api_sqlite.engine, tmp_path, page_cache_bytes=0) as uncached:
        site = uncached.import_table1(uncached.admin)
        url = f"/v1/sites/{site['id']}/robots"
        for _ in range(2):
            page = uncached.client.get(url, headers=uncached.admin)
            assert [r["name"] for r in page.json()["data"]] == ["A", "B", "C"]
        assert uncached.app.state.answers.hits == 0
        again = uncached.client.get(url, headers=uncached.admin | {"If-None-Match": page.headers["etag"]})
        assert again.status_code == 304


def test_answers_are_bounded_in_bytes():
    answers = Answers(max_bytes=800)

    def answer(size: int) -> Answer:
        return Answer(SiteHead(1, None, 1, None), 'W/"x"', (), b"x" * size)

    for k in range(10):
        answers.put(k, answer(100))
    assert [k for k in range(10) if answers.get(k) is not None] == list(range(2, 10))  # the newest 8 stay
    answers.put("big", answer(101))  # over an eighth: not kept
    assert answers.get("big") is None
    answers.put(5, answer(50))  # a new answer for a key replaces the old one
    assert answers.get(5) == answer(50)
    answers.put("more", answer(100))
    assert answers.get(2) is None and answers.get(3) is not None  # 750 + 100 > 800: the oldest goes


def test_etag_comparison_is_weak_and_takes_lists():
    assert etag_matches('W/"a"', 'W/"a"') and etag_matches('"a"', 'W/"a"') and etag_matches("*", 'W/"a"')
    assert etag_matches('"b", W/"a"', 'W/"a"')
    assert not etag_matches('"b"', 'W/"a"') and not etag_matches(None, 'W/"a"') and not etag_matches("", 'W/"a"')


def test_a_large_page_is_kept_gzipped_for_gzip_clients(api: Api):
    """A page from GZIP_MIN_BYTES on: a client that accepts gzip gets it compressed (``Vary: Accept-Encoding``),
    and the compressed answer is kept, so it is compressed once; a plain client gets the plain page."""
    from app.api.main import GZIP_MIN_BYTES

    site = api.site(api.admin)
    _tasks(api, site, 40)
    url = f"/v1/sites/{site['id']}/tasks"
    answers: Answers = api.app.state.answers
    plain = api.client.get(url, params={"limit": 100}, headers=api.admin | {"Accept-Encoding": "identity"})
    assert len(plain.content) >= GZIP_MIN_BYTES and "content-encoding" not in plain.headers
    assert plain.headers["vary"] == "Accept-Encoding"
    hits = answers.hits
    packed = [api.client.get(url, params={"limit": 100}, headers=api.admin | {"Accept-Encoding": "gzip"}) for _ in range(3)]
    assert answers.hits == hits + 2  # the first was compressed by the middleware, the others sent again
    for answer in packed:
        assert answer.headers["content-encoding"] == "gzip" and answer.headers["vary"] == "Accept-Encoding"
        assert answer.content == plain.content and answer.json()["total"] == 40  # httpx decodes gzip
        assert answer.headers["etag"] == plain.headers["etag"]
    assert int(packed[-1].headers["content-length"]) < len(plain.content) // 3
    task_id = plain.json()["data"][0]["id"]
    assert api.client.patch(f"{url}/{task_id}", json={"priority": 7}, headers=api.admin).status_code == 200
    changed = api.client.get(url, params={"limit": 100}, headers=api.admin | {"Accept-Encoding": "gzip"})
    assert changed.headers["content-encoding"] == "gzip" and changed.json()["data"][0]["priority"] == 7


def test_a_failing_head_query_leaves_the_answer_to_the_routes(api: Api, monkeypatch: pytest.MonkeyPatch):
    """The database unreachable while a kept answer is checked: nothing is sent from the cache, and the
    routes answer the failure as every other (a 500 problem document); once it is back, the page is served."""
    site = api.site(api.admin)
    url = f"/v1/sites/{site['id']}/tasks"
    assert api.client.get(url, headers=api.admin).status_code == 200
    answers: Answers = api.app.state.answers
    hits = answers.hits
    reader = api.app.state.head_reader

    async def down(token: str | None, site_id: int | None):
        raise RuntimeError("the database is down")

    monkeypatch.setattr(reader, "read", down)
    failed = api.client.get(url, headers=api.admin)
    assert failed.status_code == 500 and failed.headers["content-type"] == "application/problem+json"
    assert answers.hits == hits
    monkeypatch.undo()
    assert api.client.get(url, headers=api.admin).status_code == 200 and answers.hits == hits + 1
