"""The static checks pass (types of ``app/``, lint of the code and the tests): each tool runs as CI would, from the repository root with
the configuration in pyproject.toml, and its report is the failure message.

A check is one command in :data:`CHECKS`; another tool is one more entry there. Every command
runs the tool from this interpreter's environment (``python -m``) and reads only local files.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

CHECKS: dict[str, list[str]] = {
    # the files, the engine's strict flags and the overrides are [tool.mypy] in pyproject.toml
    "mypy": [sys.executable, "-m", "mypy"],
    # the rules and the line length are [tool.ruff] in pyproject.toml
    "ruff": [sys.executable, "-m", "ruff", "check", "app", "tests", "migrations", "scripts"],
}
TIMEOUT_S = 600  # a cold run of mypy (no .mypy_cache) took 85 s on the 2-core machine


def run_check(command: list[str]) -> subprocess.CompletedProcess[str]:
    """``command`` from the repository root, its output captured."""
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "NO_COLOR": "1", "MYPY_FORCE_COLOR": "0"}
    return subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=TIMEOUT_S,
                          stdin=subprocess.DEVNULL, check=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CHECKS))
def test_static_check_passes(name: str) -> None:
    result = run_check(CHECKS[name])
    report = (result.stdout + result.stderr).strip()
    if result.returncode != 0:
        pytest.fail(f"{name} failed (exit {result.returncode}):\n{report}", pytrace=False)
