"""The viewer process: a viser server behind the viewer's door, one :class:`~app.viewer.session.ClientSession` per tab.

:class:`Viewer` starts viser on a free port of 127.0.0.1 and its :class:`~app.viewer.door.Door`
on ``host:port`` (``hvbta viewer``; defaults ``HVBTA_VIEWER_HOST`` 127.0.0.1 and
``HVBTA_VIEWER_PORT`` 8080): the door refuses foreign ``Host``/``Origin`` headers, signs
browsers in with the dashboard's viewer link and tells each new tab whose sites it shows.
Then two daemon threads run: the **poller** reads the :class:`~app.viewer.store.Catalog`
every ``poll_seconds`` (``HVBTA_VIEWER_POLL_SECONDS``) and hands changes to every tab (new
sites, new succeeded plans, revoked keys), and the **ticker** advances the clocks of the
tabs that play, ``fps`` times a second. The viewer never writes to the database
(:func:`~app.viewer.store.read_only_engine`).
"""

from __future__ import annotations

import errno
import logging
import socket
import threading
import time

import viser

from app.viewer.client import CLIENT_INDEX, ViewerError, quiet_server, stop_quietly
from app.viewer.door import Door, allowed_hosts
from app.viewer.session import ClientSession
from app.viewer.store import Catalog, PlanStore, StoreUnavailable

log = logging.getLogger("hvbta.viewer")

DEFAULT_FPS = 20.0
TITLE = "HVBTA plans"


def check_address(host: str, port: int) -> None:
    """Raise :class:`ViewerError` naming ``host`` or ``port`` if viser could not listen there.

    viser itself, given a port in use, silently takes the next free one, and given a host
    that does not resolve tries a thousand ports; so both are checked first.
    """
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise ViewerError(f"host {host!r} is not an address of this machine ({exc.strerror})", field="host") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as exc:
            if exc.errno == errno.EADDRNOTAVAIL:
                raise ViewerError(f"host {host!r} is not an address of this machine ({exc.strerror})", field="host") from None
            raise ViewerError(f"port {port} on {host} is not free ({exc.strerror})", field="port") from None


class Viewer:
    """The viser viewer of the sites and plans in ``store``."""

    def __init__(self, store: PlanStore, *, host: str = "127.0.0.1", port: int = 8080,
                 poll_seconds: float = 2.0, fps: float = DEFAULT_FPS, auth: bool = True, public_url: str = ""):
        """``auth``: tabs need the dashboard's viewer link (HVBTA_AUTH=on); ``public_url``: HVBTA_VIEWER_URL."""
        if not poll_seconds > 0:
            raise ValueError(f"poll_seconds must be > 0, got {poll_seconds!r}")
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps!r}")
        self.store = store
        self.host, self.requested_port = host, port
        self.poll_seconds, self.fps = poll_seconds, fps
        self.auth, self.hosts = auth, allowed_hosts(host, public_url)
        self.server: viser.ViserServer | None = None
        self.door: Door | None = None
        self.catalog = Catalog()
        self.problem: str | None = None
        self.sessions: dict[int, ClientSession] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    # ---- life cycle

    def start(self) -> Viewer:
        """Listen and start the poller and the ticker. Raises :class:`ViewerError` (bad address, no client build)."""
        check_address(self.host, self.requested_port)
        self._read_catalog()
        server = quiet_server("127.0.0.1", 0)
        door = Door(host=self.host, port=self.requested_port, upstream_port=server.get_port(),
                    client_dir=CLIENT_INDEX.parent, auth=self.auth, hosts=self.hosts, read_key=self.store.key)
        try:
            door.start()
        except OSError as exc:
            stop_quietly(server)
            raise ViewerError(f"port {self.requested_port} on {self.host} was taken while starting ({exc.strerror})",
                              field="port") from None
        self.server, self.door = server, door
        server.gui.configure_theme(show_share_button=False, control_width="medium")
        server.gui.set_panel_label(TITLE)
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)
        for name, target in (("poller", self._poll_loop), ("ticker", self._tick_loop)):
            thread = threading.Thread(target=target, name=f"hvbta-viewer-{name}", daemon=True)
            thread.start()
            self._threads.append(thread)
        log.info("viewer: serving %s", self.url)
        return self

    def stop(self) -> None:
        """Stop the threads and the server. Idempotent."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=5)
        self._threads.clear()
        if self.door is not None:
            self.door.stop()
            self.door = None
        if self.server is not None:
            stop_quietly(self.server)
            self.server = None

    def wait(self) -> None:
        """Block until :meth:`stop` is called (from a signal handler or another thread)."""
        while not self._stop.wait(0.5):
            pass

    @property
    def port(self) -> int:
        assert self.door is not None, "the viewer is not started"
        return self.door.port

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    # ---- clients

    def _connect(self, client: viser.ClientHandle) -> None:
        identity = self.door.claim() if self.door is not None else None
        session = ClientSession(client, self.store, self.catalog, identity=identity, problem=self.problem)
        with self._lock:
            self.sessions[client.client_id] = session
        log.info("viewer: tab %s connected for %s", client.client_id, identity.name if identity else "nobody")

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.sessions.pop(client.client_id, None)

    def _sessions(self) -> list[ClientSession]:
        with self._lock:
            return list(self.sessions.values())

    # ---- threads

    def _read_catalog(self) -> tuple[Catalog, set[int]] | None:
        """Read the catalog; the new one and the new plan ids if it changed, else None."""
        try:
            catalog = self.store.catalog()
            problem = None
        except StoreUnavailable as exc:
            if str(exc) != self.problem:
                log.warning("viewer: %s", exc)
            catalog, problem = self.catalog, str(exc)
        changed = catalog != self.catalog or problem != self.problem
        new_ids = catalog.plan_ids() - self.catalog.plan_ids()
        self.catalog, self.problem = catalog, problem
        return (catalog, new_ids) if changed else None

    def poll(self) -> None:
        """Read the catalog once and hand a change to every tab (the poller calls it)."""
        change = self._read_catalog()
        if change is None:
            return
        catalog, new_ids = change
        for plan_id in sorted(new_ids):
            log.info("viewer: plan %s succeeded", plan_id, extra={"plan_id": plan_id})
        for session in self._sessions():
            try:
                session.on_catalog(catalog, new_ids, problem=self.problem)
            except Exception:
                log.exception("viewer: tab %s could not take the new catalog", session.client.client_id)

    def _poll_loop(self) -> None:
        while not self._stop.wait(self.poll_seconds):
            self.poll()

    def _tick_loop(self) -> None:
        period = 1.0 / self.fps
        last = time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            dt, last = now - last, now
            for session in self._sessions():
                try:
                    session.tick(dt)
                except Exception:
                    log.exception("viewer: tab %s could not advance", session.client.client_id)
