"""A test harness around the API: settings, app, client and keys (used by ``tests/api/conftest.py``)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from sqlmodel import Session

from app.api import create_app
from app.apikeys import create_key
from app.config import Settings
from tests.conftest import TABLE_1, wait_until


def table1() -> dict[str, Any]:
    """The paper's Table I as a scenario document (a fresh copy)."""
    return json.loads(TABLE_1.read_text())


@dataclass
class Api:
    """One app on one backend. ``client`` sends with no key; pass ``headers=api.admin`` etc."""

    backend: str
    url: str
    engine: Engine
    settings: Settings
    app: FastAPI
    client: TestClient
    admin: dict[str, str] = field(default_factory=dict)

    def key(self, role: str = "manager", name: str = "test") -> dict[str, str]:
        """Headers with a new key of ``role``."""
        with Session(self.engine) as session:
            _, key = create_key(session, name, role)
        return {"Authorization": f"Bearer {key}"}

    def site(self, headers: dict[str, str], **fields: Any) -> dict[str, Any]:
        """Create a 10×10 site (override any field) and return it (with its obstacles as cells)."""
        body = {"name": "yard", "width": 10, "height": 10, "obstacles": [[5, 5]]} | fields
        response = self.client.post("/v1/sites", json=body, headers=headers, params={"obstacles": "cells"})
        assert response.status_code == 201, response.text
        return response.json()

    def import_table1(self, headers: dict[str, str]) -> dict[str, Any]:
        response = self.client.post("/v1/sites/import", json=table1(), headers=headers)
        assert response.status_code == 201, response.text
        return response.json()


@contextmanager
def make_api(backend: str, url: str, engine: Engine, tmp_path: Path, **settings: Any) -> Iterator[Api]:
    """An app on ``engine`` with ``settings`` overriding the defaults; an admin key made."""
    config = Settings(**({"database_url": url, "data_dir": tmp_path, "auth": "on"} | settings))
    app = create_app(config, engine=engine)
    with TestClient(app, raise_server_exceptions=False) as client:
        harness = Api(backend, url, engine, config, app, client)
        harness.admin = harness.key("admin", "admin")
        yield harness


@contextmanager
def serve_in_thread(app: FastAPI) -> Iterator[str]:
    """Run ``app`` with uvicorn on a free local port in a thread; yields its base URL."""
    import socket
    import threading

    import uvicorn

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_config=None, access_log=False, lifespan="off"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    wait_until(lambda: server.started or not thread.is_alive(), what="uvicorn to start")
    if not server.started:
        raise RuntimeError("uvicorn did not start")
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)
        sock.close()
