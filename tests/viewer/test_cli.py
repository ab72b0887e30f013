"""``hvbta viewer``: every wrong option and setting is named and starts nothing (the running viewer is in test_browser)."""

from __future__ import annotations

import socket
import threading

import pytest
from click.testing import CliRunner

from app.cli import main
from app.config import get_settings


@pytest.fixture
def run(monkeypatch, tmp_path):
    monkeypatch.setenv("HVBTA_DATABASE_URL", f"sqlite:///{tmp_path / 'none.db'}")
    get_settings.cache_clear()

    def invoke(*args: str, **env: str):
        for key, value in env.items():
            monkeypatch.setenv(key, value)
        get_settings.cache_clear()
        threads = threading.active_count()
        result = CliRunner().invoke(main, ["viewer", *args])
        assert threading.active_count() == threads, "a server was left running"
        return result

    yield invoke
    get_settings.cache_clear()


@pytest.mark.parametrize(
    ("args", "env", "needle"),
    [
        (["--port", "70000"], {}, "--port"),
        (["--port", "http"], {}, "--port"),
        (["--host", "no-such-host.invalid"], {}, "--host"),
        (["--host", "192.0.2.1", "--port", "0"], {}, "--host"),  # TEST-NET: not an address of this machine
        (["--colour"], {}, "--colour"),
        ([], {"HVBTA_VIEWER_PORT": "99999"}, "HVBTA_VIEWER_PORT"),
        ([], {"HVBTA_VIEWER_PORT": "eighty"}, "HVBTA_VIEWER_PORT"),
        ([], {"HVBTA_VIEWER_POLL_SECONDS": "0"}, "HVBTA_VIEWER_POLL_SECONDS"),
        ([], {"HVBTA_VIEWER_URL": "ftp://viewer.example.com"}, "HVBTA_VIEWER_URL"),
        ([], {"HVBTA_VIEWER_URL": "https://viewer.example.com/?a=1"}, "HVBTA_VIEWER_URL"),
    ],
)
def test_bad_options_and_settings_are_named(run, args, env, needle):
    result = run(*args, **env)
    assert result.exit_code == 2, result.output
    assert needle in result.output


def test_a_port_in_use_is_named_not_silently_replaced(run):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = run("--port", str(port))
    assert result.exit_code == 2
    assert "--port" in result.output and f"port {port} on 127.0.0.1 is not free" in result.output


def test_help_says_how_to_expose_it_safely(run):
    result = run("--help")
    assert result.exit_code == 0 and "reverse proxy" in result.output
