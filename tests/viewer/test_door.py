"""The viewer's door: foreign Host/Origin refused (DNS rebinding), tabs signed in by the dashboard's
link, each manager shown only their own sites, revoked keys shut out. A real viewer (viser behind
the door) on a seeded SQLite file; browsers are played by HTTP and websocket clients."""

from __future__ import annotations

import asyncio
import concurrent.futures
import http.client
import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import msgspec
import pytest
import viser
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from app.apikeys import create_key, revoke_key
from app.db import create_db_engine, migrate, session_scope
from app.documents import import_scenario
from app.viewer.door import COOKIE, allowed_hosts, host_name, origin_host
from app.viewer.server import Viewer
from app.viewer.store import PlanStore, read_only_engine
from app.viewer.tokens import TokenError, claims, mint, verify
from tests.conftest import TABLE_1, WAIT_S, wait_until
from tests.viewer.conftest import add_plan

CAMERA = msgspec.msgpack.encode({"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, 0.0, 10.0],
                                 "fov": 1.0, "near": 0.01, "far": 1000.0, "image_height": 600, "image_width": 800,
                                 "look_at": [0.0, 0.0, 0.0], "up_direction": [0.0, 0.0, 1.0]})


def run(coroutine):
    """``asyncio.run`` in a thread of its own (Playwright's sync API keeps a loop running in this one)."""
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        return pool.submit(asyncio.run, coroutine).result()


# --------------------------------------------------------------------------- pure parts


def test_tokens_are_signed_with_the_keys_hash_and_expire():
    token, expires = mint(7, "ab" * 32, now=1000.0)
    assert token.startswith("v1.7.1300.") and expires == 1300
    assert verify(token, "ab" * 32, now=1299.0) == claims(token)
    with pytest.raises(TokenError, match="expired"):
        verify(token, "ab" * 32, now=1301.0)
    with pytest.raises(TokenError, match="not valid"):
        verify(token, "cd" * 32, now=1000.0)  # another key's hash
    with pytest.raises(TokenError, match="revoked"):
        verify(token, None, now=1000.0)
    forged = token.replace("v1.7.", "v1.8.")  # another key id with this signature
    with pytest.raises(TokenError, match="not valid"):
        verify(forged, "ab" * 32, now=1000.0)
    for bad in ("", "v1.7.1300", "v2.7.1300." + "a" * 43, token + "x", "v1.0.1300." + "a" * 43):
        with pytest.raises(TokenError, match="malformed"):
            claims(bad)


def test_allowed_hosts_and_header_parsing():
    assert allowed_hosts("127.0.0.1") == {"localhost", "127.0.0.1", "::1"}
    assert allowed_hosts("0.0.0.0", "https://viewer.example.com/hvbta/") == {"localhost", "127.0.0.1", "::1",
                                                                             "viewer.example.com"}
    assert "10.1.2.3" in allowed_hosts("10.1.2.3")
    assert host_name("127.0.0.1:8080") == "127.0.0.1" and host_name("[::1]:8080") == "::1"
    assert host_name("Evil.Example:80") == "evil.example" and host_name(None) is None
    assert origin_host("http://localhost:8000") == "localhost"
    assert origin_host("null") is None and origin_host("file:///x") is None


# --------------------------------------------------------------------------- a running viewer


@dataclass
class Tenants:
    url: str
    keys: dict[str, tuple[int, str]]  # name -> (key id, key hash)
    sites: dict[str, int]  # key name -> its site id
    plans: dict[str, int]


def tenants(path: Path) -> Tenants:
    """Two managers and an admin; each manager owns one site with one succeeded plan."""
    url = f"sqlite:///{path}"
    migrate(url)
    engine = create_db_engine(url)
    keys, sites = {}, {}
    try:
        for name, role in (("north", "manager"), ("south", "manager"), ("boss", "admin")):
            with session_scope(engine) as session:
                row, _ = create_key(session, name, role)
                keys[name] = (int(row.id), row.key_hash)
        for name in ("north", "south"):
            doc = json.loads(TABLE_1.read_text())
            doc["site"]["name"] = f"{name} yard"
            with session_scope(engine) as session:
                site = import_scenario(session, doc, owner_id=keys[name][0], max_grid_side=2048)
                session.flush()
                sites[name] = int(site.id)
    finally:
        engine.dispose()
    return Tenants(url, keys, sites, {name: add_plan(url, site_id) for name, site_id in sites.items()})


@pytest.fixture
def door(tmp_path: Path) -> Iterator[tuple[Viewer, Tenants]]:
    t = tenants(tmp_path / "hvbta.db")
    engine = read_only_engine(t.url)
    viewer = Viewer(PlanStore(engine), port=0, poll_seconds=0.2).start()
    try:
        yield viewer, t
    finally:
        viewer.stop()
        engine.dispose()


def get(viewer: Viewer, path: str, **headers: str) -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", viewer.port, timeout=WAIT_S)
    conn.request("GET", path, headers={"Host": f"127.0.0.1:{viewer.port}", **headers})
    response = conn.getresponse()
    response.read()
    conn.close()
    return response


def sign_in(viewer: Viewer, t: Tenants, name: str) -> str:
    """The session cookie a browser gets by following ``name``'s viewer link."""
    token, _ = mint(*t.keys[name])
    response = get(viewer, f"/?token={token}")
    assert response.status == 303 and response.getheader("Location") == "/"
    cookie = response.getheader("Set-Cookie")
    assert cookie.startswith(f"{COOKIE}=") and "HttpOnly" in cookie and "SameSite=Strict" in cookie
    return cookie.split(";")[0]


def open_tab(viewer: Viewer, *, cookie: str | None, host: str = "127.0.0.1", origin: str | None = None,
             **headers: str):
    """A websocket as viser's client opens it, to ``host`` (the Host header) resolved to 127.0.0.1;
    returns the connection (or raises InvalidStatus)."""
    if origin is not None:
        headers["Origin"] = origin
    if cookie is not None:
        headers["Cookie"] = cookie

    async def go():
        tab = await connect(f"ws://{host}:{viewer.port}", host="127.0.0.1", port=viewer.port,
                            additional_headers=headers, subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                            open_timeout=WAIT_S)
        await tab.send(CAMERA)  # viser takes a tab as connected at its first camera message
        return tab

    return go()


def sessions_after(viewer: Viewer, count: int) -> list:
    """The viewer's tabs, once there are ``count`` of them."""
    wait_until(lambda: len(viewer.sessions) >= count, what=f"{count} tabs")
    return list(viewer.sessions.values())


def test_foreign_hosts_and_origins_are_refused(door):
    viewer, t = door
    cookie = sign_in(viewer, t, "north")
    assert get(viewer, "/", Cookie=cookie).status == 200
    assert get(viewer, "/", Host="evil.example", Cookie=cookie).status == 403  # DNS rebinding: the attacker's name
    assert get(viewer, "/", Origin="http://evil.example", Cookie=cookie).status == 403
    token, _ = mint(*t.keys["north"])
    assert get(viewer, f"/?token={token}", Host=f"evil.example:{viewer.port}").status == 403

    async def refused(**kwargs) -> int:
        with pytest.raises(InvalidStatus) as info:
            await open_tab(viewer, cookie=cookie, **kwargs)
        return info.value.response.status_code

    assert run(refused(host="evil.example")) == 403
    assert run(refused(Host="localhost")) == 403  # two Host headers
    assert run(refused(origin="http://evil.example")) == 403
    assert run(refused(origin="null")) == 403
    assert viewer.sessions == {}


def test_a_tab_needs_the_dashboards_link(door):
    viewer, t = door
    page = get(viewer, "/")
    assert page.status == 401  # the sign-in page, not viser's client
    for bad in ("v1.1.1.x", mint(*t.keys["north"], now=time.time() - 3600)[0],
                mint(t.keys["north"][0], t.keys["south"][1])[0]):
        response = get(viewer, f"/?token={bad}")
        assert response.status == 403 and response.getheader("Set-Cookie") is None

    async def refused() -> int:
        with pytest.raises(InvalidStatus) as info:
            await open_tab(viewer, cookie=f"{COOKIE}=1.99999999999.forged")
        return info.value.response.status_code

    assert run(refused()) == 401
    assert viewer.sessions == {}


def test_two_managers_see_only_their_own_sites_and_an_admin_sees_both(door):
    viewer, t = door

    async def three_tabs():
        tabs = [await open_tab(viewer, cookie=sign_in(viewer, t, name), origin=f"http://localhost:{viewer.port}")
                for name in ("north", "south", "boss")]
        try:
            sessions = await asyncio.to_thread(sessions_after, viewer, 3)
            seen = {s.identity.name: ({e.id for e in s.catalog.sites}, s.site_id, s.plan_id) for s in sessions}
            assert seen["north"] == ({t.sites["north"]}, t.sites["north"], t.plans["north"])
            assert seen["south"] == ({t.sites["south"]}, t.sites["south"], t.plans["south"])
            assert seen["boss"][0] == set(t.sites.values())
            north = next(s for s in sessions if s.identity.name == "north")
            assert north.show(t.sites["south"], t.plans["south"]) is False  # not even by asking
            assert north.site_id == t.sites["north"]
            # a new plan of the south site is never announced to north
            new = add_plan(t.url, t.sites["south"])
            south = next(s for s in sessions if s.identity.name == "south")
            await asyncio.to_thread(wait_until, lambda: south.newer is not None and south.newer.id == new,
                                    what="south to be offered its new plan")
            assert north.newer is None and new not in north.catalog.plan_ids()
            assert south.plan_id == t.plans["south"]  # offered, not switched to: "Follow new plans" is off
        finally:
            for tab in tabs:
                await tab.close()

    run(three_tabs())


def test_a_revoked_key_loses_its_tab_and_its_links(door):
    viewer, t = door
    cookie = sign_in(viewer, t, "north")

    async def one_tab():
        tab = await open_tab(viewer, cookie=cookie)
        try:
            [session] = await asyncio.to_thread(sessions_after, viewer, 1)
            assert session.site_id == t.sites["north"]
            engine = create_db_engine(t.url)
            try:
                with session_scope(engine) as db:
                    revoke_key(db, t.keys["north"][0])
            finally:
                engine.dispose()
            await asyncio.to_thread(wait_until, lambda: session.identity is None and session.catalog.sites == (),
                                    what="the revoked key's tab to lose its sites")
            assert session.scene is None
        finally:
            await tab.close()

    run(one_tab())
    assert get(viewer, "/", Cookie=cookie).status == 401  # its cookie no longer opens the viewer
    token, _ = mint(*t.keys["north"])
    assert get(viewer, f"/?token={token}").status == 403
