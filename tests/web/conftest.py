"""Servers for the web tests: an app on a data folder with the demo scan processed once,
a scripted analyst for the route tests and the tiny shipped analyst for the live ones."""

from __future__ import annotations

import importlib.util

import pytest
from web_helpers import DEMO, LiveServer, Scripted, wait_job

from rootscope.lm.default import TINY_DIR

if not all(importlib.util.find_spec(m) for m in ("fastapi", "uvicorn", "python_multipart", "httpx")):
    # the [web] extra is not installed: nothing here can run (make setup installs it)
    collect_ignore_glob = ["test_*.py"]


@pytest.fixture(scope="session")
def tiny_backend():
    """The tiny shipped analyst, loaded once, on one torch thread (two threads on two shared
    cores spin against each other: ~1.5 s per answer instead of ~10 s)."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("transformers")
    if not (TINY_DIR / "config.json").is_file():
        pytest.skip("the tiny analyst is not installed")
    from rootscope.lm.backend import LocalBackend

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield LocalBackend(TINY_DIR)
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def served_app(tmp_path_factory):
    """(TestClient, app, plant id of the demo scan, the text of its job's progress events) on a
    fresh data folder: the demo scan is uploaded and its progress followed once for every test."""
    from fastapi.testclient import TestClient

    from rootscope.web.app import create_app
    from rootscope.web.config import ServeConfig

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


@pytest.fixture(scope="session")
def live(tmp_path_factory, tiny_backend, served_app):
    """A live server with the tiny analyst and the demo plant (its RSML, the scan's result, is
    uploaded: seconds faster than the scan): (LiveServer, plant id)."""
    import httpx

    from rootscope.web.app import create_app
    from rootscope.web.config import ServeConfig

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
