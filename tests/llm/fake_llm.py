"""A local OpenAI-compatible chat-completions server for the LLM tests (127.0.0.1, a free port).

``POST /v1/chat/completions`` records every request (``server.requests``: the JSON body, the
path, the headers) and answers with ``server.behaviour(body)``, a :class:`Reply`. Behaviours
for the tests are built by the functions below: canned scores computed from the prompt's JSON
document (:func:`scores`), an adjudication choice, and the failure modes — a timeout, HTTP
500, 429, garbage text, a score of 7, a reply for the wrong robot. ``max_in_flight`` is the
largest number of requests it was answering at once.
"""

from __future__ import annotations

import json
import re
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

ScoreFn = Callable[[dict[str, Any], dict[str, Any]], tuple[float, str, float]]
_BLOCK = re.compile(r"```json\n(.*?)\n```", re.DOTALL)


@dataclass
class Reply:
    """What the server sends: ``content`` in a chat completion (status 200), or an error status;
    ``headers`` are added to the response (e.g. ``Retry-After``)."""

    content: str | None = None
    status: int = 200
    delay_s: float = 0.0
    error: str = ""
    headers: dict[str, str] = field(default_factory=dict)


def prompt_document(body: dict[str, Any]) -> dict[str, Any]:
    """The JSON document of a prompt (the first user message's ```json block)."""
    for m in body["messages"]:
        if m["role"] == "user":
            found = _BLOCK.search(m["content"])
            if found:
                return json.loads(found.group(1))
    raise ValueError("no JSON document in the prompt")


def is_correction(body: dict[str, Any]) -> bool:
    return len(body["messages"]) > 2


# --------------------------------------------------------------------------- behaviours


def scores(fn: ScoreFn, adjudicate: str = "A") -> Callable[[dict[str, Any]], Reply]:
    """Valid answers: each robot scored by ``fn(task, robot)``; adjudications choose ``adjudicate``."""
    def behaviour(body: dict[str, Any]) -> Reply:
        doc = prompt_document(body)
        if doc["question"] == "adjudication":
            return Reply(json.dumps({"choice": adjudicate, "rationale": f"{adjudicate} keeps the anchoring rig on the storm work",
                                     "confidence": 0.8}))
        entries = []
        for robot in doc["robots"]:
            score, rationale, confidence = fn(doc["task"], robot)
            entries.append({"robot": robot["name"], "score": score, "rationale": rationale, "confidence": confidence})
        return Reply(json.dumps({"scores": entries}))
    return behaviour


def anchoring_scores(task: dict[str, Any], robot: dict[str, Any]) -> tuple[float, str, float]:
    """The canned model of the storm example: heavy robots with anchoring equipment anchor best."""
    caps = robot["capabilities"]
    weight = float(caps.get("weight_kg", 0) or 0)
    if caps.get("anchoring") is True:
        score = min(0.99, 0.8 + weight / 50_000)
        return round(score, 4), f"{robot['name']} has anchoring equipment and weighs {weight:g} kg", 0.9
    return 0.1, f"{robot['name']} cannot anchor modules against a storm", 0.85


def constant(score: float) -> Callable[[dict[str, Any]], Reply]:
    return scores(lambda task, robot: (score, "canned", 0.5))


def timeout(delay_s: float) -> Callable[[dict[str, Any]], Reply]:
    return lambda body: Reply(json.dumps({"scores": []}), delay_s=delay_s)


def http_error(status: int, message: str) -> Callable[[dict[str, Any]], Reply]:
    return lambda body: Reply(status=status, error=message)


def garbage(body: dict[str, Any]) -> Reply:
    return Reply("Sure! The heavy robot looks best, I would say about 0.9.")


def out_of_range(body: dict[str, Any]) -> Reply:
    doc = prompt_document(body)
    return Reply(json.dumps({"scores": [{"robot": r["name"], "score": 7, "rationale": "very good", "confidence": 0.9}
                                        for r in doc["robots"]]}))


def wrong_robot(body: dict[str, Any]) -> Reply:
    doc = prompt_document(body)
    return Reply(json.dumps({"scores": [{"robot": r["name"] + "-2", "score": 0.9, "rationale": "fine", "confidence": 0.9}
                                        for r in doc["robots"]]}))


def garbage_then(good: Callable[[dict[str, Any]], Reply]) -> Callable[[dict[str, Any]], Reply]:
    """Garbage first, ``good`` for the correction."""
    return lambda body: good(body) if is_correction(body) else garbage(body)


# --------------------------------------------------------------------------- the server


class FakeLLMServer:
    """The server (see the module docstring); ``url`` is the ``api_base`` for litellm."""

    def __init__(self) -> None:
        self.requests: list[dict[str, Any]] = []
        self.behaviour: Callable[[dict[str, Any]], Reply] = constant(0.5)
        self.in_flight = 0
        self.max_in_flight = 0
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"
            disable_nagle_algorithm = True  # no delayed-ACK stall between the headers and the body
            wbufsize = 1 << 16  # one write per response (flushed after each request)

            def log_message(self, *args: Any) -> None:
                pass

            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length") or 0)
                body = json.loads(self.rfile.read(length) or b"{}")
                with server._lock:
                    server.requests.append({"path": self.path, "body": body,
                                            "headers": {k.lower(): v for k, v in self.headers.items()}})
                    server.in_flight += 1
                    server.max_in_flight = max(server.max_in_flight, server.in_flight)
                try:
                    reply = server.behaviour(body)
                    if reply.delay_s:
                        server._stopping.wait(reply.delay_s)
                    self._send(reply, body)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (its timeout)
                finally:
                    with server._lock:
                        server.in_flight -= 1

            def _send(self, reply: Reply, body: dict[str, Any]) -> None:
                if reply.status != 200:
                    data = json.dumps({"error": {"message": reply.error, "type": "server_error", "code": reply.status}})
                else:
                    prompt = sum(len(m["content"]) for m in body["messages"])
                    content = reply.content or ""
                    data = json.dumps({
                        "id": f"chatcmpl-{len(server.requests)}", "object": "chat.completion", "created": 1_700_000_000,
                        "model": body.get("model", ""),
                        "choices": [{"index": 0, "finish_reason": "stop",
                                     "message": {"role": "assistant", "content": content}}],
                        "usage": {"prompt_tokens": prompt // 4, "completion_tokens": max(len(content) // 4, 1),
                                  "total_tokens": prompt // 4 + max(len(content) // 4, 1)},
                    })
                raw = data.encode()
                self.send_response(reply.status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(raw)))
                for name, value in reply.headers.items():
                    self.send_header(name, value)
                self.end_headers()
                self.wfile.write(raw)

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, name="fake-llm", daemon=True)

    @property
    def url(self) -> str:
        host, port = self._httpd.server_address[:2]
        return f"http://{host}:{port}/v1"

    def start(self) -> FakeLLMServer:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stopping.set()
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5)

    def reset(self, behaviour: Callable[[dict[str, Any]], Reply] | None = None) -> None:
        with self._lock:
            self.requests.clear()
            self.in_flight = 0
            self.max_in_flight = 0
        self.behaviour = behaviour or constant(0.5)

    def documents(self) -> list[dict[str, Any]]:
        """The JSON documents of the recorded prompts (first requests and corrections alike)."""
        return [prompt_document(r["body"]) for r in self.requests]
