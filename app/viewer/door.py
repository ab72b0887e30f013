"""The viewer's door: who may open the viewer, and as whom.

viser itself has no authentication and accepts any ``Host`` and ``Origin``, so a web page
on another site could reach a viewer on localhost through DNS rebinding, and every tab
would see every tenant's sites. The viewer therefore never exposes viser: viser listens
on a free port of 127.0.0.1, and :class:`Door` listens on the viewer's address and

* refuses any request whose ``Host`` (or, when sent, ``Origin``) names a host the viewer
  does not answer to (:func:`allowed_hosts`: loopback names, the address it listens on and
  the host of ``HVBTA_VIEWER_URL``) with 403;
* signs a browser in with the short-lived token of the dashboard's viewer link
  (``/?token=…``, :mod:`app.viewer.tokens`): the token is checked against the key's row in
  the database (a revoked key's links fail), exchanged for a session cookie
  (``HttpOnly``, ``SameSite=Strict``, 12 h, signed with a secret of this process) and the
  browser is sent on to ``/`` so the token leaves the address bar;
* serves viser's built client (the files of the viser wheel) to signed-in browsers, and
  relays their websocket to viser, telling the viewer which key the new tab belongs to
  (:meth:`claim`), so the tab shows only that key's sites (admins: every site).

With ``HVBTA_AUTH=off`` nobody needs a token (every tab sees every site, as the API
treats every caller as an admin); the Host and Origin checks stay.

The identity of a tab travels beside the relayed connection: the door holds one lock
while it opens the upstream websocket and waits until viser's connect callback has
claimed the pending identity. A process on this machine that connects to viser's
loopback port directly gets no identity (and sees no site).
"""

from __future__ import annotations

import asyncio
import base64
import hashlib
import hmac
import logging
import secrets
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from http import HTTPStatus
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlsplit

from websockets.asyncio.client import connect
from websockets.asyncio.connection import Connection
from websockets.asyncio.server import ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response
from websockets.typing import Subprotocol

from app.viewer.tokens import TokenError, claims, verify

log = logging.getLogger("hvbta.viewer")

COOKIE = "hvbta_viewer"
SESSION_SECONDS = 12 * 3600
HANDOFF_SECONDS = 15.0
MAX_MESSAGE = 50 * 1024 * 1024  # as viser's own server
LOOPBACK = frozenset({"localhost", "127.0.0.1", "::1"})
WILDCARD = frozenset({"", "0.0.0.0", "::"})


@dataclass(frozen=True)
class Identity:
    """Whom a tab shows sites to: an API key (``key_id``) with its role, or everyone (``key_id`` None, auth off)."""

    key_id: int | None
    name: str
    role: str

    def sees(self, owner_id: int | None) -> bool:
        """The API's tenancy rule: admins see every site, managers the sites they created."""
        return self.role == "admin" or (self.key_id is not None and owner_id == self.key_id)


EVERYONE = Identity(None, "anyone (HVBTA_AUTH=off)", "admin")


@dataclass(frozen=True)
class KeyRow:
    """What the door reads of an API key: its stored hash, name and role (live keys only)."""

    key_hash: str
    name: str
    role: str


def allowed_hosts(host: str, public_url: str = "") -> frozenset[str]:
    """The host names the viewer answers to: loopback names, ``host`` (unless a wildcard) and ``public_url``'s host."""
    names = set(LOOPBACK)
    if host.strip("[]") not in WILDCARD:
        names.add(host.strip("[]").lower())
    if public_url:
        name = urlsplit(public_url).hostname
        if name:
            names.add(name.lower())
    return frozenset(names)


def host_name(value: str | None) -> str | None:
    """The host name of a ``Host`` header value (``name``, ``name:port``, ``[::1]:port``), lower case."""
    if not value:
        return None
    try:
        return urlsplit(f"//{value.strip()}").hostname
    except ValueError:
        return None


def origin_host(value: str) -> str | None:
    """The host name of an ``Origin`` header (None for ``null`` or anything but http/https)."""
    try:
        parts = urlsplit(value.strip())
    except ValueError:
        return None
    return parts.hostname if parts.scheme in ("http", "https") else None


def _page(status: HTTPStatus, title: str, text: str, headers: Headers | None = None) -> Response:
    body = (f"<!doctype html><html lang=en><meta charset=utf-8><title>{title} · HVBTA viewer</title>"
            f"<body style='font-family:system-ui,sans-serif;max-width:40rem;margin:3rem auto;line-height:1.5'>"
            f"<h1>{title}</h1><p>{text}</p></body></html>").encode()
    out = Headers(headers or {})
    out["Content-Type"] = "text/html; charset=utf-8"
    out["Content-Length"] = str(len(body))
    out["Cache-Control"] = "no-store"
    return Response(status.value, status.phrase, out, body)


SIGN_IN_TEXT = ("This viewer shows each site manager their own sites. Open it from the dashboard: a plan's page, "
                "<em>Open in the 3D viewer</em>. The link signs this browser in for 12 hours.")
MIME = {".html": "text/html; charset=utf-8", ".js": "application/javascript", ".css": "text/css; charset=utf-8",
        ".svg": "image/svg+xml", ".png": "image/png", ".jpg": "image/jpeg", ".wasm": "application/wasm",
        ".json": "application/json", ".hdr": "application/octet-stream"}


class Door:
    """The viewer's public address in front of viser (see the module docstring). Thread-safe."""

    def __init__(self, *, host: str, port: int, upstream_port: int, client_dir: Path, auth: bool,
                 hosts: frozenset[str], read_key: Callable[[int], KeyRow | None]):
        self.host, self.requested_port, self.upstream_port = host, port, upstream_port
        self.client_dir, self.auth, self.hosts, self.read_key = client_dir, auth, hosts, read_key
        self.port = 0
        self._secret = secrets.token_bytes(32)
        self._handoff: asyncio.Lock | None = None
        self._pending: Identity | None = None
        self._claimed = asyncio.Event()
        self._claim_lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopped: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self._identities: weakref.WeakKeyDictionary[ServerConnection, Identity] = weakref.WeakKeyDictionary()

    # ---- life cycle

    def start(self) -> Door:
        self._thread = threading.Thread(target=self._run, name="hvbta-viewer-door", daemon=True)
        self._thread.start()
        self._ready.wait(30)
        if self._error is not None:
            raise self._error
        if not self._ready.is_set():
            raise RuntimeError("the viewer's door did not start within 30 s")
        return self

    def stop(self) -> None:
        if self._loop is not None and self._stopped is not None:
            self._loop.call_soon_threadsafe(self._stopped.set)
        if self._thread is not None:
            self._thread.join(timeout=10)
            self._thread = None

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # noqa: BLE001 - reported to start()
            self._error = exc
            self._ready.set()

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stopped = asyncio.Event()
        self._handoff = asyncio.Lock()
        async with serve(self._relay, self.host, self.requested_port, process_request=self._request,
                         select_subprotocol=_viser_protocol, compression=None, max_size=MAX_MESSAGE) as server:
            self.port = server.sockets[0].getsockname()[1] if server.sockets else self.requested_port
            self._ready.set()
            await self._stopped.wait()

    # ---- identities

    def claim(self) -> Identity | None:
        """The identity of the tab whose websocket the door is opening now (viser's connect callback calls it,
        from any thread)."""
        with self._claim_lock:
            identity, self._pending = self._pending, None
        if identity is not None and self._loop is not None:
            self._loop.call_soon_threadsafe(self._claimed.set)
        return identity

    def _session_value(self, key_id: int, expires: int) -> str:
        mac = hmac.new(self._secret, f"{key_id}|{expires}".encode(), hashlib.sha256).digest()
        return f"{key_id}.{expires}.{base64.urlsafe_b64encode(mac).decode().rstrip('=')}"

    def _session_key(self, cookie_header: str | None) -> int | None:
        """The key id of a valid, unexpired session cookie, else None."""
        for part in (cookie_header or "").split(";"):
            name, _, value = part.strip().partition("=")
            if name != COOKIE:
                continue
            try:
                key_id, expires, _sig = value.split(".")
                if int(expires) >= time.time() and hmac.compare_digest(value, self._session_value(int(key_id), int(expires))):
                    return int(key_id)
            except ValueError:
                return None
        return None

    def _identity(self, key_id: int) -> Identity | None:
        row = self.read_key(key_id)
        return Identity(key_id, row.name, row.role) if row is not None else None

    # ---- HTTP

    def _foreign(self, request: Request) -> str | None:
        """Why the request comes from a host the viewer does not answer to, or None (one Host, at most one Origin)."""
        hosts = request.headers.get_all("Host")
        if len(hosts) != 1 or host_name(hosts[0]) not in self.hosts:
            return f"Host {', '.join(hosts)!r}"
        origins = request.headers.get_all("Origin")
        if len(origins) > 1 or (origins and origin_host(origins[0]) not in self.hosts):
            return f"Origin {', '.join(origins)!r}"
        return None

    async def _request(self, connection: ServerConnection, request: Request) -> Response | None:
        foreign = self._foreign(request)
        if foreign is not None:
            log.warning("viewer: refused a request with %s (allowed hosts: %s)", foreign, ", ".join(sorted(self.hosts)))
            return _page(HTTPStatus.FORBIDDEN, "Forbidden", "This viewer does not answer to that address.")
        path, _, query = request.path.partition("?")
        if self.auth and "token" in parse_qs(query):
            return await self._sign_in(parse_qs(query)["token"][0])
        identity: Identity | None = EVERYONE
        if self.auth:
            key_id = self._session_key(request.headers.get("Cookie"))
            identity = await asyncio.to_thread(self._identity, key_id) if key_id is not None else None
        if request.headers.get("Upgrade", "").lower() == "websocket":
            if identity is None:
                return _page(HTTPStatus.UNAUTHORIZED, "Sign in first", SIGN_IN_TEXT)
            self._identities[connection] = identity
            return None
        if identity is None:
            return _page(HTTPStatus.UNAUTHORIZED, "Open the viewer from the dashboard", SIGN_IN_TEXT)
        return self._file(path)

    async def _sign_in(self, token: str) -> Response:
        try:
            key_id = claims(token).key_id
            row = await asyncio.to_thread(self.read_key, key_id)
            verify(token, row.key_hash if row is not None else None)
        except TokenError as exc:
            return _page(HTTPStatus.FORBIDDEN, "The viewer link does not work", f"{exc}.")
        expires = int(time.time()) + SESSION_SECONDS
        headers = Headers({"Location": "/", "Set-Cookie": f"{COOKIE}={self._session_value(key_id, expires)}; "
                                                         f"Max-Age={SESSION_SECONDS}; Path=/; HttpOnly; SameSite=Strict"})
        return _page(HTTPStatus.SEE_OTHER, "Signed in", "<a href='/'>Open the viewer</a>", headers)

    def _file(self, path: str) -> Response:
        segments = [s for s in unquote(path).replace("\\", "/").split("/") if s and s != "."]
        if any(s == ".." for s in segments):
            return _page(HTTPStatus.NOT_FOUND, "Not found", "Nothing is here.")
        source = self.client_dir / ("/".join(segments) if segments else "index.html")
        if not source.is_file():
            return _page(HTTPStatus.NOT_FOUND, "Not found", "Nothing is here.")
        body = source.read_bytes()
        headers = Headers({"Content-Type": MIME.get(source.suffix.lower(), "application/octet-stream"),
                           "Content-Length": str(len(body)), "Cache-Control": "no-cache"})
        return Response(HTTPStatus.OK.value, "OK", headers, body)

    # ---- websocket

    async def _relay(self, browser: ServerConnection) -> None:
        identity = self._identities.pop(browser, None)
        if identity is None or self._handoff is None:
            await browser.close(1008, "not signed in")
            return
        protocols = [Subprotocol(browser.subprotocol)] if browser.subprotocol else None
        async with self._handoff:  # one tab at a time, until viser has claimed its identity
            self._claimed = asyncio.Event()
            with self._claim_lock:
                self._pending = identity
            try:
                upstream = await connect(f"ws://127.0.0.1:{self.upstream_port}", subprotocols=protocols,
                                         compression=None, max_size=MAX_MESSAGE, open_timeout=HANDOFF_SECONDS)
            except (TimeoutError, OSError) as exc:
                log.warning("viewer: cannot reach viser: %s", exc)
                await browser.close(1011, "the viewer is not ready")
                return
            # viser calls its connect callback after the tab's first camera message, so the
            # messages flow while the door waits for the claim.
            pump = asyncio.create_task(_pump(browser, upstream))
            claimed = asyncio.create_task(self._claimed.wait())
            await asyncio.wait([pump, claimed], timeout=HANDOFF_SECONDS, return_when=asyncio.FIRST_COMPLETED)
            with self._claim_lock:
                self._pending = None
            taken = claimed.done()
            claimed.cancel()
        if not taken and not pump.done():
            log.warning("viewer: a tab of %s was not taken by viser in time", identity.name)
            pump.cancel()
        await asyncio.gather(pump, return_exceptions=True)


def _viser_protocol(_connection: ServerConnection, offered: Sequence[Subprotocol]) -> Subprotocol | None:
    """viser's client offers ``viser-v<version>``; the door passes it on (viser checks the version)."""
    return next((p for p in offered if p.startswith("viser-v")), None)


async def _pump(a: ServerConnection, b: Connection) -> None:
    """Relay messages both ways until either side closes; then close both."""

    async def copy(src: Connection, dst: Connection) -> None:
        try:
            async for message in src:
                await dst.send(message)
        except ConnectionClosed:
            pass

    tasks = [asyncio.create_task(copy(a, b)), asyncio.create_task(copy(b, a))]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await b.close()
        await a.close()
