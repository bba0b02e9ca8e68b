"""The OpenAI-compatible endpoint on a real uvicorn server (loopback, a free port), with the tiny
analyst: the ``openai`` client itself and ``rootscope chat --backend openai`` against it."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

openai = pytest.importorskip("openai")


def test_openai_client_lists_the_model_and_gets_answers(live):
    server, pid = live
    client = openai.OpenAI(base_url=f"{server.url}/v1", api_key="unused")
    assert [m.id for m in client.models.list()] == ["analyst_tiny"]
    q = [{"role": "user", "content": f"@{pid} How many roots does this plant have?"}]
    reply = client.chat.completions.create(model="analyst_tiny", messages=q)
    text = reply.choices[0].message.content
    assert "Answer:" in text and "[[" not in text  # references rendered to values server-side
    extra = reply.model_extra["rootscope"]
    assert extra["plants"] == [pid] and extra["verdict"] in ("passed", "failed")
    stream = client.chat.completions.create(
        model="analyst_tiny", messages=q[:1], stream=True, extra_body={"plants": [pid]}
    )
    pieces = [c.choices[0].delta.content or "" for c in stream if c.choices]
    assert len([p for p in pieces if p]) > 3 and "".join(pieces) == text  # streamed, same greedy answer


def test_rootscope_chat_backend_openai_against_the_server(live, tmp_path):
    server, pid = live
    import httpx

    rsml = tmp_path / "demo_root.rsml"
    rsml.write_bytes(httpx.get(f"{server.url}/api/plants/{pid}/files/rsml").content)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    env.pop("OPENAI_API_KEY", None)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "rootscope.cli",
            "chat",
            "--backend",
            "openai",
            "--model",
            "analyst_tiny",
            "--base-url",
            f"{server.url}/v1",
            str(rsml),
        ],
        input="What is the total root length of this plant?\n/quit\n",
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert "rootscope chat with" in r.stdout and "Evidence:" in r.stdout and "Answer:" in r.stdout
    answer = r.stdout[r.stdout.index("Evidence:") :]
    assert re.search(r"\d (mm|cm)\b", answer)  # the client rendered the server's [[references]]
