"""List pages are cached by the site's revision: every write raises it, so no page is ever stale."""

from __future__ import annotations

from app.api.cache import PageCache
from tests.api.harness import Api, make_api


def test_pages_are_served_from_the_cache_until_the_site_changes(api: Api):
    site = api.import_table1(api.admin)
    url = f"/v1/sites/{site['id']}/tasks"
    cache: PageCache = api.app.state.page_cache
    first = api.client.get(url, headers=api.admin)
    hits = cache.hits
    again = api.client.get(url, headers=api.admin)
    assert again.content == first.content and cache.hits == hits + 1
    assert again.headers["content-type"] == "application/json"
    task_id = first.json()["data"][0]["id"]
    assert api.client.patch(f"{url}/{task_id}", json={"priority": 7}, headers=api.admin).status_code == 200
    changed = api.client.get(url, headers=api.admin).json()
    assert changed["data"][0]["priority"] == 7
    filtered = api.client.get(url, params={"status": "done"}, headers=api.admin).json()
    assert filtered["total"] == 0


def test_cache_can_be_turned_off(api_sqlite: Api, tmp_path):
    with make_api("sqlite", api_sqlite.url, api_sqlite.engine, tmp_path, page_cache_bytes=0) as uncached:
        site = uncached.import_table1(uncached.admin)
        for _ in range(2):
            page = uncached.client.get(f"/v1/sites/{site['id']}/robots", headers=uncached.admin).json()
            assert [r["name"] for r in page["data"]] == ["A", "B", "C"]
        assert uncached.app.state.page_cache.hits == 0


def test_page_cache_is_bounded_in_bytes():
    cache = PageCache(max_bytes=800)
    for k in range(10):
        assert cache.get_or_make(k, lambda k=k: bytes([k]) * 100) == bytes([k]) * 100
    assert sum(len(cache.get_or_make(k, lambda: b"")) for k in range(2, 10)) == 800  # the newest 8 stay
    assert cache.get_or_make(0, lambda: b"made again") == b"made again"
    assert cache.get_or_make("big", lambda: b"x" * 101) == b"x" * 101
    assert cache.get_or_make("big", lambda: b"not kept") == b"not kept"  # over an eighth: not cached


def test_a_large_cached_page_is_gzipped_once_and_its_bytes_kept(api: Api):
    """A page from GZIP_MIN_BYTES on, to a client that accepts gzip: the cached page's gzipped bytes
    (cached beside it, so the next request compresses nothing), ``Vary: Accept-Encoding`` as the
    middleware sets it; the same JSON as the plain answer; a write makes new bytes."""
    from app.api.cache import GZIP_MIN_BYTES, gzipped

    site = api.site(api.admin)
    tasks = [{"name": f"t{i}", "location": [i % 10, i // 10 + 6]} for i in range(40)]
    assert api.client.post(f"/v1/sites/{site['id']}/tasks/bulk", json={"tasks": tasks}, headers=api.admin).status_code == 201
    url = f"/v1/sites/{site['id']}/tasks"
    cache: PageCache = api.app.state.page_cache
    plain = api.client.get(url, params={"limit": 100}, headers=api.admin | {"Accept-Encoding": "identity"})
    assert len(plain.content) >= GZIP_MIN_BYTES and "content-encoding" not in plain.headers
    assert plain.headers["vary"] == "Accept-Encoding"
    packed = [api.client.get(url, params={"limit": 100}, headers=api.admin | {"Accept-Encoding": "gzip"}) for _ in range(2)]
    hits = cache.hits
    third = api.client.get(url, params={"limit": 100}, headers=api.admin | {"Accept-Encoding": "gzip"})
    assert cache.hits == hits + 2  # the page and its gzipped bytes
    for answer in [*packed, third]:
        assert answer.headers["content-encoding"] == "gzip" and answer.headers["vary"] == "Accept-Encoding"
        assert answer.content == plain.content and answer.json()["total"] == 40  # httpx decodes gzip
    assert int(third.headers["content-length"]) == len(gzipped(plain.content)) < len(plain.content) // 3
    task_id = plain.json()["data"][0]["id"]
    assert api.client.patch(f"{url}/{task_id}", json={"priority": 7}, headers=api.admin).status_code == 200
    changed = api.client.get(url, params={"limit": 100}, headers=api.admin | {"Accept-Encoding": "gzip"})
    assert changed.headers["content-encoding"] == "gzip" and changed.json()["data"][0]["priority"] == 7
