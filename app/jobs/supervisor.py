"""Child processes of ``hvbta serve``, ``hvbta demo`` and ``hvbta worker --concurrency N``.

A :class:`Supervisor` starts each :class:`Child` as its own process (its own session,
so a terminal's Ctrl-C reaches the supervisor only, which passes it on exactly once;
on Linux a child also gets SIGTERM if the supervisor dies, so none is left behind).

* A child marked ``critical`` (the API) that exits stops everything; the supervisor
  exits with its code.
* Any other child that exits is started again after a pause that doubles from
  :data:`RESTART_MIN_S` to :data:`RESTART_MAX_S` (reset once it has run
  :data:`STABLE_S`).
* SIGINT or SIGTERM to the supervisor is passed to every child; a second signal is
  passed on too (a worker then hands its plan back at once). Children still running
  ``stop_timeout`` seconds later are killed.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import FrameType

from app.config import PROJECT_ROOT

log = logging.getLogger("hvbta.supervisor")
RESTART_MIN_S = 1.0
RESTART_MAX_S = 30.0
STABLE_S = 30.0
POLL_S = 0.1


def hvbta_command(*args: str) -> list[str]:
    """``python -m app.cli ARGS`` with this interpreter (works without the ``hvbta`` script on PATH)."""
    return [sys.executable, "-m", "app.cli", *args]


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


@dataclass
class Child:
    """A process to keep running: ``argv`` with ``env`` (None: the supervisor's)."""

    name: str
    argv: Sequence[str]
    env: Mapping[str, str] | None = None
    critical: bool = False
    process: subprocess.Popen[bytes] | None = field(default=None, init=False)
    started_at: float = field(default=0.0, init=False)
    restart_at: float | None = field(default=None, init=False)
    backoff: float = field(default=RESTART_MIN_S, init=False)
    restarts: int = field(default=0, init=False)

    def start(self) -> None:
        env = dict(self.env if self.env is not None else os.environ)
        # the children run this very code, wherever the supervisor was started from
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(PROJECT_ROOT), env.get("PYTHONPATH", "")) if p)
        self.process = subprocess.Popen(
            list(self.argv), env=env, start_new_session=True,
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,  # noqa: PLW1509
        )
        self.started_at = time.monotonic()
        self.restart_at = None
        log.info("started %s (pid %s)", self.name, self.process.pid)

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def signal(self, signum: int) -> None:
        if self.running and self.process is not None:
            try:
                self.process.send_signal(signum)
            except ProcessLookupError:
                pass


class Supervisor:
    """Run ``children`` until one critical child exits or a signal arrives (module docstring)."""

    def __init__(self, children: Sequence[Child], *, stop_timeout: float = 30.0,
                 on_tick: Callable[[Supervisor], None] | None = None) -> None:
        self.children = list(children)
        self.stop_timeout = stop_timeout
        self.on_tick = on_tick
        self.signals: list[int] = []
        self._passed = 0
        self.exit_code = 0

    def start(self) -> None:
        for child in self.children:
            child.start()

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        self.signals.append(signum)

    def _pass_signals(self) -> None:
        while self._passed < len(self.signals):
            signum = self.signals[self._passed]
            self._passed += 1
            log.info("%s: passing it to %s", signal.Signals(signum).name, ", ".join(c.name for c in self.children if c.running))
            for child in self.children:
                child.signal(signum)

    def watch(self) -> bool:
        """One look at the children; False when the supervisor should stop."""
        now = time.monotonic()
        for child in self.children:
            if child.process is None or child.running:
                if child.running and now - child.started_at > STABLE_S:
                    child.backoff = RESTART_MIN_S
                continue
            code = child.process.returncode
            if child.critical:
                log.error("%s exited with code %s: stopping", child.name, code)
                self.exit_code = code or 1
                return False
            if child.restart_at is None:
                child.restart_at = now + child.backoff
                log.warning("%s exited with code %s; starting it again in %.0f s", child.name, code, child.backoff)
                child.backoff = min(child.backoff * 2, RESTART_MAX_S)
            elif now >= child.restart_at:
                child.restarts += 1
                child.start()
        return True

    def run(self) -> int:
        """Start the children, supervise them, stop them; returns the exit code."""
        handlers = {sig: signal.signal(sig, self._on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.start()
            while not self.signals and self.watch():
                if self.on_tick is not None:
                    self.on_tick(self)
                time.sleep(POLL_S)
            self.stop()
        finally:
            for sig, handler in handlers.items():
                signal.signal(sig, handler)
        return self.exit_code

    def stop(self) -> None:
        """Pass the signal on (SIGTERM if none came), wait up to ``stop_timeout``, kill what is left."""
        if not self.signals:
            self.signals.append(signal.SIGTERM)
        deadline = time.monotonic() + self.stop_timeout
        while any(c.running for c in self.children):
            self._pass_signals()
            if time.monotonic() >= deadline:
                for child in self.children:
                    if child.running and child.process is not None:
                        log.warning("%s did not stop within %.0f s: killing it", child.name, self.stop_timeout)
                        child.process.kill()
                break
            time.sleep(POLL_S)
        for child in self.children:
            if child.process is not None:
                try:
                    child.process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    pass


def port_problem(host: str, port: int) -> str | None:
    """Why nothing can listen on ``host:port`` (in use, not an address here), or None if it is free."""
    import socket

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        return f"{host} is not an address of this machine ({exc})"
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds
        try:
            sock.bind(address)
        except OSError as exc:
            if exc.errno in (98, 48):  # EADDRINUSE (Linux, macOS)
                return f"port {port} on {host} is already in use (another hvbta serve or demo?)"
            return f"cannot listen on {host}:{port}: {exc.strerror or exc}"
    return None


def env_with(overrides: Mapping[str, str | None]) -> dict[str, str]:
    """This process's environment with ``overrides`` (None removes a variable)."""
    env = dict(os.environ)
    for key, value in overrides.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


__all__ = ["Child", "Supervisor", "env_with", "hvbta_command", "port_problem"]
