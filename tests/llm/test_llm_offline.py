"""Nothing reaches the network: litellm is imported lazily, offline, and talks only to api_base."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap

from tests.conftest import ROOT, service_missing

# Runs in a fresh interpreter: an audit hook records every socket connection and name lookup from
# the start, then the engine is imported, litellm loaded and a whole plan made against a local server.
SCRIPT = textwrap.dedent("""
    import json, socket, sys
    seen = []
    def hook(event, args):
        if event == "socket.connect":
            seen.append(("connect", repr(args[1])))
        elif event == "socket.getaddrinfo":
            seen.append(("getaddrinfo", repr(args[0])))
    sys.addaudithook(hook)

    import app.engine.pipeline
    from app.llm import client, stage as llm_stage
    lazy = "litellm" not in sys.modules          # importing the engine and the client does not import litellm
    from tests.llm.fake_llm import FakeLLMServer, scores, anchoring_scores
    from tests.llm.conftest import config_for, storm_document
    from app.engine.profiles import load_scenario
    server = FakeLLMServer().start()
    server.reset(scores(anchoring_scores))
    client.litellm_module()
    import os
    env = {k: os.environ.get(k) for k in ("LITELLM_LOCAL_MODEL_COST_MAP", "LITELLM_OFFLINE_MODE")}
    stage, adjudicator = llm_stage.make_hooks(config_for(server))
    doc = app.engine.pipeline.run_plan(load_scenario(storm_document()), llm=stage, adjudicator=adjudicator).to_json()
    import time; time.sleep(0.5)                  # anything litellm does in the background after a completion
    server.stop()
    print(json.dumps({"lazy": lazy, "env": env, "seen": seen, "port": server.url.rsplit(":", 1)[1].split("/")[0],
                      "assignment": doc["assignment"], "cost": doc["llm"]["report"]["usage"]["cost_usd"]}))
""")


INET = re.compile(r"sa_family=AF_INET6?, [^}]*")
LOOPBACK = re.compile(r'inet_addr\("127\.0\.0\.1"\)|inet_pton\(AF_INET6, "::1"')


def test_litellm_makes_no_outbound_call_at_import_or_completion(tmp_path):
    """Python-level sockets (an audit hook) and, under strace, every socket of the process,
    native code included (litellm fetches its remote cost map from Rust, past Python's sockets)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("LITELLM_", "HVBTA_", "OPENAI_"))}
    env["PYTHONPATH"] = str(ROOT)
    strace = shutil.which("strace")
    trace = tmp_path / "trace"
    command = [sys.executable, "-c", SCRIPT]
    if strace:
        command = [strace, "-f", "-qq", "--seccomp-bpf", "-e", "trace=connect,sendto,sendmsg", "-o", str(trace), *command]
    out = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=180, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["lazy"] is True
    assert report["env"] == {"LITELLM_LOCAL_MODEL_COST_MAP": "True", "LITELLM_OFFLINE_MODE": "true"}
    assert report["assignment"] == {"heavy-anchor": ["Anchor modules"]} and report["cost"] > 0  # the local cost map
    connects = [target for kind, target in report["seen"] if kind == "connect"]
    lookups = {target for kind, target in report["seen"] if kind == "getaddrinfo"}
    assert connects and all(t == f"('127.0.0.1', {report['port']})" for t in connects), report["seen"]
    assert lookups <= {"'127.0.0.1'"}, report["seen"]
    assert "Failed to fetch" not in out.stderr
    if not strace:
        service_missing("strace", "cannot watch the native code's sockets (apt-get install strace)")
    calls = [m.group(0) for m in INET.finditer(trace.read_text())]
    assert calls, "strace saw no socket call at all: the trace is not working"
    outside = [c for c in calls if not LOOPBACK.search(c)]
    assert outside == [], outside
