"""Helpers of the web tests: the demo scan, a scripted analyst, waiting for a job, a live uvicorn."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

from rootscope.lm.backend import Backend
from rootscope.lm.default import TINY_DIR

DEMO = Path(__file__).resolve().parents[2] / "src" / "rootscope" / "data" / "demo_root.ply"
GOOD = (
    "Evidence: root count [[root_count]] and total root length [[total_length]].\n"
    "Reasoning: the roots are counted on the skeleton.\n"
    "Answer: [[root_count]]"
)


class Scripted(Backend):
    """A backend that streams a fixed answer in pieces; ``model_dir`` the tiny model's (its reference)."""

    name = "scripted"
    model_dir = TINY_DIR

    def __init__(self, answer: str = GOOD, delay: float = 0.0):
        self.answer = answer
        self.delay = delay
        self.prompts: list = []

    def generate(self, prompt, *, max_new_tokens=256, stop=None, temperature=0.0):
        self.prompts.append(prompt)
        for i in range(0, len(self.answer), 5):
            if self.delay:
                time.sleep(self.delay)
            yield self.answer[i : i + 5]


def wait_job(client, jid: str, timeout: float = 120) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        j = client.get(f"/api/jobs/{jid}").json()
        if j["status"] in ("done", "failed"):
            return j
        time.sleep(0.1)
    raise AssertionError(f"job {jid} did not finish in {timeout} s")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveServer:
    """uvicorn serving an app in a thread on a free loopback port."""

    def __init__(self, app):
        import uvicorn

        self.app = app
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self):
        self.thread.start()
        end = time.monotonic() + 30
        while not self.server.started:
            if time.monotonic() > end:
                raise AssertionError("uvicorn did not start")
            time.sleep(0.05)
        return self

    def __exit__(self, *exc):
        self.server.should_exit = True
        self.thread.join(10)
