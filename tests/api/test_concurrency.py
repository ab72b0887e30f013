"""A site's rules hold under concurrent writes: real parallel requests against a running server, both databases.

Each race is tried several times (the requests of a try start together at a barrier);
after every try the site must still pass its own validation (export and plan work).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator

import httpx
import pytest

from tests.api.harness import Api, serve_in_thread

TRIES = 8


@pytest.fixture
def server(api: Api) -> Iterator[tuple[Api, str]]:
    with serve_in_thread(api.app) as base:
        yield api, base


def together(base: str, headers: dict[str, str], calls: list[Callable[[httpx.Client], httpx.Response]]) -> list[int]:
    """Run ``calls`` at once, each on its own connection; their status codes."""
    barrier = threading.Barrier(len(calls))
    statuses: list[int] = [0] * len(calls)

    def run(k: int) -> None:
        with httpx.Client(base_url=base, headers=headers, timeout=60) as client:
            client.get("/v1/health")  # connected before the start
            barrier.wait()
            statuses[k] = calls[k](client).status_code

    threads = [threading.Thread(target=run, args=(k,)) for k in range(len(calls))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return statuses


def assert_valid(api: Api, base: str, site_id: int) -> dict:
    with httpx.Client(base_url=base, headers=api.admin, timeout=60) as client:
        export = client.get(f"/v1/sites/{site_id}/export")
        assert export.status_code == 200, export.text
        assert client.post("/v1/sites/import", json=export.json()).status_code == 201  # the site passes its rules
        return export.json()


def test_two_patches_moving_two_robots_to_one_cell(server):
    api, base = server
    doc = {"site": {"name": "race", "width": 20, "height": 20},
           "robots": [{"name": "A", "start": [0, 0]}, {"name": "B", "start": [1, 0]}]}
    site = api.client.post("/v1/sites/import", json=doc, headers=api.admin).json()
    robots = api.client.get(f"/v1/sites/{site['id']}/robots", headers=api.admin).json()["data"]
    for k in range(TRIES):
        cell = [k + 2, 5]
        statuses = together(base, api.admin, [
            lambda c, r=r, cell=cell: c.patch(f"/v1/sites/{site['id']}/robots/{r['id']}", json={"start": cell})
            for r in robots])
        assert sorted(statuses) == [200, 422], statuses
        starts = [r["start"] for r in assert_valid(api, base, site["id"])["robots"]]
        assert starts.count(cell) == 1, starts


def test_twenty_posts_onto_one_cell(server):
    api, base = server
    site = api.client.post("/v1/sites", json={"name": "crowd", "width": 30, "height": 30}, headers=api.admin).json()
    for k in range(2):
        statuses = together(base, api.admin, [
            lambda c, n=n, k=k: c.post(f"/v1/sites/{site['id']}/robots", json={"name": f"R{k}-{n}", "start": [k, k]})
            for n in range(20)])
        assert sorted(statuses) == [201] + [422] * 19, statuses
    assert len(assert_valid(api, base, site["id"])["robots"]) == 2


def test_two_patches_making_a_dependency_cycle(server):
    api, base = server
    doc = {"site": {"name": "cycle", "width": 10, "height": 10}, "tasks": []}
    site = api.client.post("/v1/sites/import", json=doc, headers=api.admin).json()
    url = f"/v1/sites/{site['id']}/tasks"
    for k in range(TRIES):
        one, two = (api.client.post(url, json={"name": f"T{k}{n}", "location": [n, k]}, headers=api.admin).json()
                    for n in (1, 2))
        statuses = together(base, api.admin, [
            lambda c, a=one, b=two: c.patch(f"{url}/{a['id']}", json={"depends_on": [b["name"]]}),
            lambda c, a=two, b=one: c.patch(f"{url}/{a['id']}", json={"depends_on": [b["name"]]})])
        assert sorted(statuses) == [200, 422], statuses
        assert_valid(api, base, site["id"])


def test_a_name_taken_by_a_concurrent_request(server):
    api, base = server
    site = api.client.post("/v1/sites", json={"name": "names", "width": 30, "height": 30}, headers=api.admin).json()
    statuses = together(base, api.admin, [
        lambda c, n=n: c.post(f"/v1/sites/{site['id']}/tasks", json={"name": "same", "location": [n, 0]})
        for n in range(10)])
    assert sorted(statuses) == [201] + [422] * 9, statuses
    assert len(assert_valid(api, base, site["id"])["tasks"]) == 1
