"""HVBTA: Hybrid Voting-Based Task Assignment for robotic modular construction."""

from __future__ import annotations

import functools
from importlib.metadata import PackageNotFoundError, version


@functools.cache
def app_version() -> str:
    """The installed package's version (``0+unknown`` in a checkout that is not installed)."""
    try:
        return version("hvbta")
    except PackageNotFoundError:
        return "0+unknown"
