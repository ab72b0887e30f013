"""What the ``hvbta`` commands say on a terminal: one progress bar on stderr for long commands (also with
``--format json`` and ``--out``, never into a pipe), ``bench eval`` as one bar with a count and the time
left, Alembic quiet at INFO, ``hvbta serve`` naming its URLs once, "did you mean" for a mistyped command
and ``mapf solve`` on a scenario pointing to ``hvbta plan``. Real processes; a pseudo-terminal (``pty``)
stands for the terminal where one is needed."""

from __future__ import annotations

import json
import logging
import os
import pty
import re
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, TABLE_1, wait_until

WAIT_S = 120.0
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def hvbta(*args: str, env: dict[str, str], terminal: bool, cwd: Path) -> tuple[int, str, str]:
    """Run ``hvbta ARGS``: stdout into a pipe, stderr into a pseudo-terminal (``terminal``) or a pipe."""
    master = slave = None
    if terminal:
        master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", *args], cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=slave if terminal else subprocess.PIPE)
    err = b""
    if terminal:
        os.close(slave)
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                try:
                    chunk = os.read(master, 65536)
                except OSError:  # the other end closed: the process is done
                    break
                if not chunk:
                    break
                err += chunk
            elif proc.poll() is not None:
                break
        os.close(master)
        out = proc.stdout.read()
    else:
        out, err = proc.communicate(timeout=WAIT_S)
    proc.wait(timeout=WAIT_S)
    return proc.returncode, out.decode(), ANSI.sub("", err.decode(errors="replace").replace("\r", "\n"))


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    base = {k: v for k, v in os.environ.items() if not k.startswith("HVBTA_")}
    return base | {"HVBTA_DATA_DIR": str(tmp_path / "var"), "PYTHONPATH": str(ROOT), "COLUMNS": "140",
                   "HVBTA_LOG_LEVEL": "INFO"}


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["json", "table"])
def test_plan_shows_one_progress_bar_on_a_terminal_whatever_the_format(env, tmp_path, fmt):
    code, out, err = hvbta("plan", str(TABLE_1), "--format", fmt, env=env, terminal=True, cwd=tmp_path)
    assert code == 0, err
    assert "plan" in err and "100%" in err and "paths" in err, err
    if fmt == "json":
        assert json.loads(out)["status"] == "succeeded"  # stdout stays the document alone
    written = tmp_path / "plan.json"
    code, out, err = hvbta("plan", str(TABLE_1), "--out", str(written), env=env, terminal=True, cwd=tmp_path)
    assert code == 0 and out == "" and "100%" in err and json.loads(written.read_text())["status"] == "succeeded"


@pytest.mark.slow
def test_no_progress_into_a_pipe(env, tmp_path):
    code, out, err = hvbta("plan", str(TABLE_1), "--format", "table", env=env, terminal=False, cwd=tmp_path)
    assert code == 0 and "Plan succeeded" in out
    assert err == "", err


@pytest.mark.slow
def test_bench_eval_is_one_bar_with_a_count_and_the_time_left(env, tmp_path):
    out_dir = tmp_path / "eval"
    code, out, err = hvbta("bench", "eval", "--quick", "--no-llm", "--sizes", "3x4,4x5", "--seeds", "1",
                           "--methods", "hybrid,greedy,optimal", "--no-schedule", "--out", str(out_dir), env=env,
                           terminal=True, cwd=tmp_path)
    assert code == 0, err
    assert "6 plans, 2 sizes × 1 seeds" in out
    assert "…" not in err.replace("left", "")  # no status line per plan any more
    assert re.search(r"bench eval .*6/6 plans", err), err
    assert "left" in err and re.search(r"\d/6 plans", err)


def test_a_mistyped_command_says_which_one_was_meant(env, tmp_path):
    code, out, err = hvbta("pln", str(TABLE_1), env=env, terminal=False, cwd=tmp_path)
    assert code == 2 and "No such command 'pln'. Did you mean 'plan'?" in err, err
    code, out, err = hvbta("mapf", "slove", "x", env=env, terminal=False, cwd=tmp_path)
    assert code == 2 and "Did you mean 'solve'?" in err, err
    code, out, err = hvbta("zzzz", env=env, terminal=False, cwd=tmp_path)
    assert code == 2 and "No such command 'zzzz'. Commands: assign, bench" in err, err


def test_mapf_solve_on_a_scenario_points_to_hvbta_plan(env, tmp_path):
    code, out, err = hvbta("mapf", "solve", str(TABLE_1), env=env, terminal=False, cwd=tmp_path)
    assert code == 2, err
    assert "is a scenario document" in err and f"hvbta plan {TABLE_1}" in err, err


@pytest.mark.parametrize(("level", "spoken"), [(logging.INFO, False), (logging.DEBUG, True)])
def test_alembic_is_quiet_at_info_and_speaks_at_debug(tmp_path, monkeypatch, caplog, level, spoken):
    from app.cli.db import ensure_schema
    from app.config import get_settings

    monkeypatch.setenv("HVBTA_DATA_DIR", str(tmp_path / "var"))
    monkeypatch.delenv("HVBTA_DATABASE_URL", raising=False)
    get_settings.cache_clear()
    (tmp_path / "var").mkdir()
    caplog.set_level(level)  # the root logger, as configure_logging sets it from HVBTA_LOG_LEVEL
    try:
        ensure_schema(True)
    finally:
        get_settings.cache_clear()
    steps = [r for r in caplog.records if r.name.startswith("alembic") and "Running upgrade" in r.getMessage()]
    assert bool(steps) is spoken, [r.getMessage() for r in caplog.records]
    assert logging.getLogger("alembic").level == logging.NOTSET  # put back as it was


@pytest.mark.slow
def test_serve_prints_the_dashboard_docs_and_viewer_urls_once(env, tmp_path):
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    log = tmp_path / "serve.log"
    with log.open("w") as sink:
        proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--no-viewer",
                                 "--plan-workers", "1"], cwd=tmp_path, env=env, stdout=sink, stderr=subprocess.STDOUT)
        try:
            def printed() -> bool:
                assert proc.poll() is None, log.read_text()
                return "API docs" in log.read_text()

            wait_until(printed, what="hvbta serve to print its addresses", timeout=WAIT_S, every=0.1)
        finally:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=60)
    text = log.read_text()
    assert text.count(f"Dashboard  http://127.0.0.1:{port}/\n") == 1, text
    assert text.count(f"API docs   http://127.0.0.1:{port}/v1/docs\n") == 1
    assert "Viewer     not started (--no-viewer)" in text
    assert "Running upgrade" not in text and "alembic" not in text.lower(), text


def test_pipeline_events_in_words():
    from app.cli.progress import pipeline_text

    assert pipeline_text({"stage": "suitability", "fraction": 0.0, "event": "start"}) == "suitability"
    assert pipeline_text({"stage": "paths", "event": "search", "round": 2, "rounds": 13,
                          "search": {"nodes_expanded": 1204}}) == "paths round 3/13 · 1,204 nodes"
    assert pipeline_text({"stage": "paths", "event": "window", "time": 140, "done": 23, "tasks": 60}) == \
        "paths step 140 · 23/60 tasks"


def test_progress_is_silent_off_a_terminal(tmp_path):
    from app.cli.progress import Progress

    with (tmp_path / "err").open("w") as stream, Progress("plan", total=3, stream=stream) as bar:
        assert not bar.enabled
        bar.advance("one")
        bar.fraction(0.5, "half")
    assert (tmp_path / "err").read_text() == ""
