"""``hvbta serve`` with its worker child and ``hvbta demo`` (the quickstart), as real processes."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from click.testing import CliRunner

from app.cli import main
from app.config import get_settings
from app.db import migrate
from tests.conftest import ROOT, wait_until
from tests.jobs.conftest import FAST_ENV, table1


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def children_of(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (Linux /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] if Path(f"/proc/{pid}").exists() else "X"
    return state != "Z"


class Proc:
    def __init__(self, args: list[str], env: dict[str, str], log: Path) -> None:
        self.log = log
        self._out = log.open("w")
        self.process = subprocess.Popen([sys.executable, "-m", "app.cli", *args], env=env, cwd=ROOT,
                                        stdout=self._out, stderr=subprocess.STDOUT)

    def text(self) -> str:
        self._out.flush()
        return self.log.read_text()

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)
        self._out.close()


@pytest.fixture
def run(tmp_path: Path):
    made: list[Proc] = []

    def start(*args: str, **env: str) -> Proc:
        base = dict(os.environ) | FAST_ENV | {"HVBTA_DATA_DIR": str(tmp_path / "var"), "PYTHONPATH": str(ROOT)}
        base.pop("HVBTA_DATABASE_URL", None)
        base.pop("HVBTA_QUEUE_URL", None)
        proc = Proc(list(args), base | env, tmp_path / f"proc-{len(made)}.log")
        made.append(proc)
        return proc

    yield start
    for proc in made:
        proc.close()


@pytest.mark.slow
def test_serve_runs_the_api_and_a_worker_and_stops_them_on_ctrl_c(run):
    port = free_port()
    serve = run("serve", "--port", str(port), "--no-viewer", HVBTA_AUTH="off")
    base = f"http://127.0.0.1:{port}"

    def healthy() -> bool:
        try:
            return httpx.get(f"{base}/v1/health", timeout=30).status_code == 200
        except httpx.HTTPError:
            return serve.process.poll() is not None and pytest.fail(serve.text())
    wait_until(healthy, what="the API", every=0.2)
    kids = children_of(serve.process.pid)
    assert len(kids) == 2  # the API and one plan worker, each its own process
    site = httpx.post(f"{base}/v1/sites/import", json=table1(), timeout=30).json()
    plan = httpx.post(f"{base}/v1/sites/{site['id']}/plans", json={}, timeout=30).json()
    done = wait_until(lambda: (p := httpx.get(f"{base}/v1/plans/{plan['id']}", timeout=30).json())["status"]
                      in ("succeeded", "failed") and p, what="the plan", every=0.1)
    assert done["status"] == "succeeded" and done["worker_id"].split(":")[1] in {str(k) for k in kids}
    serve.process.send_signal(signal.SIGINT)
    assert serve.process.wait(timeout=30) == 0
    assert not [k for k in kids if alive(k)]
    assert "worker" in serve.text() and "stopped" in serve.text()


def test_serve_on_a_port_in_use_says_so(run):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        serve = run("serve", "--port", str(port), "--no-viewer")
        assert serve.process.wait(timeout=60) == 1
    assert f"port {port} on 127.0.0.1 is already in use" in serve.text() and "--port" in serve.text()


@pytest.mark.slow
def test_demo_on_an_existing_data_directory_prints_the_summary_and_stops_on_ctrl_c(run, tmp_path: Path):
    data = tmp_path / "demo"
    migrate(f"sqlite:///{data / 'hvbta.db'}", "0002")  # a data directory from an older version
    port, viewer_port = free_port(), free_port()
    demo = run("demo", "--data-dir", str(data), "--port", str(port), "--viewer-port", str(viewer_port))
    wait_until(lambda: "Serving until Ctrl-C." in demo.text() or demo.process.poll() is not None,
               what="the demo's summary", timeout=120, every=0.2)
    out = demo.text()
    assert "Serving until Ctrl-C." in out, out
    assert "table-1 (site 1, 3 robots × 2 tasks): plan 1 succeeded" in out, out
    assert "  A → Place Wall Panel" in out and "  C → Transport Module" in out
    assert "(site 2, 30 robots × 60 tasks): plan 2 succeeded" in out, out
    assert out.count("sum of costs") == 2 and out.count("makespan") == 2
    assert f"Dashboard  http://127.0.0.1:{port}/" in out and f"API docs   http://127.0.0.1:{port}/v1/docs" in out
    assert f"Viewer     http://127.0.0.1:{viewer_port}/" in out  # hvbta viewer exists: the demo runs it
    assert httpx.get(f"http://127.0.0.1:{viewer_port}/", timeout=10).status_code == 200
    plans = [httpx.get(f"http://127.0.0.1:{port}/v1/plans/{i}", timeout=30).json() for i in (1, 2)]
    assert [p["status"] for p in plans] == ["succeeded", "succeeded"]
    kids = children_of(demo.process.pid)
    demo.process.send_signal(signal.SIGINT)
    assert demo.process.wait(timeout=30) == 0
    assert "demo stopped" in demo.text() and not [k for k in kids if alive(k)]
    assert (data / "queue.db").exists()


@pytest.fixture
def cli_env(tmp_path, monkeypatch):
    monkeypatch.setenv("HVBTA_DATA_DIR", str(tmp_path / "var"))
    monkeypatch.delenv("HVBTA_DATABASE_URL", raising=False)
    get_settings.cache_clear()
    yield tmp_path
    get_settings.cache_clear()


@pytest.mark.parametrize(("args", "needle"), [
    (["demo", "--host", "0.0.0.0"], "--host"),
    (["demo", "--port", "0"], "--port"),
    (["demo", "--viewer-port", "70000"], "--viewer-port"),
    (["demo", "--time-limit", "0"], "--time-limit"),
    (["serve", "--plan-workers", "-1"], "--plan-workers"),
    (["serve", "--plan-workers", "65"], "--plan-workers"),
])
def test_bad_serve_and_demo_options_are_named(cli_env, args: list[str], needle: str):
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2 and needle in result.output, result.output


def test_demo_on_a_port_in_use_or_a_file_as_data_directory_says_so(cli_env, tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = CliRunner().invoke(main, ["demo", "--data-dir", str(tmp_path / "d"), "--port", str(port)])
    assert result.exit_code == 1 and f"port {port} on 127.0.0.1 is already in use" in result.output, result.output
    (tmp_path / "file").write_text("x")
    result = CliRunner().invoke(main, ["demo", "--data-dir", str(tmp_path / "file")])
    assert result.exit_code == 2 and "--data-dir" in result.output, result.output
