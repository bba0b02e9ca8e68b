"""Servers for the web tests: an app on a data folder with the demo scan processed once,
a scripted analyst for the route tests and the tiny shipped analyst for the live ones."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("fastapi")
pytest.importorskip("python_multipart")

from fastapi.testclient import TestClient  # noqa: E402

from rootscope.lm.backend import Backend  # noqa: E402
from rootscope.lm.default import TINY_DIR  # noqa: E402
from rootscope.web.app import create_app  # noqa: E402
from rootscope.web.config import ServeConfig  # noqa: E402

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


@pytest.fixture(scope="session")
def tiny_backend():
    """The tiny shipped analyst, loaded once, on one torch thread (two threads on two shared
    cores spin against each other: ~1.5 s per answer instead of ~10 s)."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("transformers")
    if not (TINY_DIR / "config.json").is_file():
        pytest.skip("the tiny analyst is not installed")
    from rootscope.lm.backend import LocalBackend

    torch.set_num_threads(1)
    return LocalBackend(TINY_DIR)


@pytest.fixture(scope="session")
def served_app(tmp_path_factory):
    """(TestClient, app, plant id of the demo scan, the text of its job's progress events) on a
    fresh data folder: the demo scan is uploaded and its progress followed once for every test."""
    data = tmp_path_factory.mktemp("serve")
    app = create_app(ServeConfig(data_dir=data, model=str(TINY_DIR)))
    app.state.analysts._backend = Scripted()
    with TestClient(app) as client:
        r = client.post("/api/upload", files=[("files", ("demo_root.ply", DEMO.read_bytes()))])
        assert r.status_code == 202, r.text
        jid = r.json()["jobs"][0]["job"]
        with client.stream("GET", f"/api/jobs/{jid}/events") as s:
            events = "".join(s.iter_text())
        job = wait_job(client, jid)
        assert job["status"] == "done", job
        yield client, app, job["plants"][0], events


@pytest.fixture
def served(served_app):
    """(TestClient, app, plant id of the processed demo scan)."""
    return served_app[:3]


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


@pytest.fixture(scope="session")
def live(tmp_path_factory, tiny_backend, served_app):
    """A live server with the tiny analyst and the demo plant (its RSML, the scan's result, is
    uploaded: seconds faster than the scan): (LiveServer, plant id)."""
    import httpx

    pytest.importorskip("uvicorn")
    app = create_app(ServeConfig(data_dir=tmp_path_factory.mktemp("live"), model=str(TINY_DIR)))
    app.state.analysts._backend = tiny_backend
    with LiveServer(app) as server:
        with httpx.Client(base_url=server.url, timeout=60) as c:
            rsml = served_app[0].get(f"/api/plants/{served_app[2]}/files/rsml").content
            r = c.post("/api/upload", files=[("files", ("demo_root.rsml", rsml))])
            assert r.status_code == 202, r.text
            job = wait_job(c, r.json()["jobs"][0]["job"])
        assert job["status"] == "done", job
        yield server, job["plants"][0]
