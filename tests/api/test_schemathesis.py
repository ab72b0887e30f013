"""``schemathesis run --checks all`` against a running server on each database: zero failures.

Every check schemathesis has (server errors, status codes and content types as
declared, response schemas, positive data accepted and negative data rejected,
405 with ``Allow`` for undeclared methods, headers, …) over every operation, with a
bounded number of examples and a fixed seed. The server runs in this process on a
real port (uvicorn), with an admin key; key revocation is left out (it would revoke
the key the run uses). ``schemathesis.toml`` beside this file says which answers
schema-valid data may get: 422 too, for the site's rules that JSON Schema cannot state.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.api.harness import Api, serve_in_thread

MAX_EXAMPLES = 8
CONFIG = Path(__file__).with_name("schemathesis.toml")


@pytest.mark.slow
def test_schemathesis_checks_all_find_nothing(api: Api, tmp_path):
    with serve_in_thread(api.app) as base:
        run = subprocess.run(
            [sys.executable, "-m", "schemathesis.cli", "--config-file", str(CONFIG), "run", f"{base}/v1/openapi.json",
             "--checks", "all",
             "--max-examples", str(MAX_EXAMPLES), "--seed", "1", "--no-color", "--generation-database", "none",
             "--request-timeout", "60", "--exclude-operation-id", "keys-revoke",
             "-H", f"Authorization: {api.admin['Authorization']}"],
            capture_output=True, text=True, timeout=1500, cwd=tmp_path)
    assert run.returncode == 0, run.stdout[-20000:] + run.stderr[-3000:]
