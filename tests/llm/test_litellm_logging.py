"""litellm's log records never reach stdout (they would corrupt `--format json`)."""

from __future__ import annotations

import logging

from app.llm import client


def test_litellm_loggers_are_quiet_and_propagate_to_our_handlers():
    logging.getLogger().setLevel(logging.INFO)  # as `hvbta worker` / `serve` configure it
    client._import_litellm()
    for name in ("LiteLLM", "LiteLLM Router", "LiteLLM Proxy"):
        lib_log = logging.getLogger(name)
        assert lib_log.handlers == []
        assert lib_log.getEffectiveLevel() == logging.WARNING
        assert lib_log.propagate
