"""A server killed in the middle of a job loses nothing: after a restart the job runs again and finishes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from fastapi.testclient import TestClient
from web_helpers import DEMO, free_port, wait_job

from rootscope.web.app import create_app
from rootscope.web.config import ServeConfig

httpx = pytest.importorskip("httpx")


def start(data, port):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "rootscope.cli", "serve", "--data", str(data), "--port", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    end = time.monotonic() + 60
    while time.monotonic() < end:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1).status_code == 200:
                return proc
        except httpx.TransportError:
            time.sleep(0.1)
    proc.kill()
    raise AssertionError(f"the server did not start: {proc.stderr.read().decode()[-2000:]}")


def test_a_job_interrupted_by_a_kill_finishes_after_the_restart(tmp_path):
    from rootscope import load
    from rootscope.io import write_point_cloud_ply

    scan = tmp_path / "small_root.ply"  # a third of the demo's points: a job of about a second
    cloud = load(DEMO)
    write_point_cloud_ply(cloud.points[::3], scan, units=str(cloud.units))
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    server = start(tmp_path / "data", port)
    try:
        r = httpx.post(f"{url}/api/upload", files=[("files", ("small_root.ply", scan.read_bytes()))])
        jid = r.json()["jobs"][0]["job"]
        end = time.monotonic() + 60
        while httpx.get(f"{url}/api/jobs/{jid}").json()["stage"].split(" ")[0] != "skeletonizing":
            assert time.monotonic() < end
            time.sleep(0.02)
        server.send_signal(signal.SIGKILL)  # no shutdown, no cleanup: as a power cut
        server.wait(10)
    finally:
        server.kill()
    # the restart: a new server on the same data folder (in this process: the same code as
    # `rootscope serve`, a second start less to wait for)
    app = create_app(ServeConfig(data_dir=tmp_path / "data"))
    with TestClient(app) as client:
        job = wait_job(client, jid)
        assert job["status"] == "done" and job["attempts"] == 2, job
        plants = client.get("/api/plants").json()
        assert len(plants) == 1 and plants[0]["traits"]["root_count"]["value"] > 10
        assert set(plants[0]["downloads"]) == {"rsml", "csv", "ply", "json", "png", "cloud"}
        assert not list((tmp_path / "data" / "outputs").rglob("*.partial"))
