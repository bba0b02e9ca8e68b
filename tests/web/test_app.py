"""Every route of rootscope serve through FastAPI's TestClient (the scripted analyst answers)."""

from __future__ import annotations

import csv
import io
import json
import threading
import time

from fastapi.testclient import TestClient
from web_helpers import DEMO, Scripted, wait_job

from rootscope.lm.default import TINY_DIR
from rootscope.web.app import create_app
from rootscope.web.config import ServeConfig
from rootscope.web.uploads import safe_name


def sse_events(text: str) -> list:
    out = []
    for block in text.strip().split("\n\n"):
        lines = dict(line.split(": ", 1) for line in block.splitlines() if ": " in line)
        out.append((lines.get("event"), json.loads(lines["data"])))
    return out


# ---------------------------------------------------------------------------- uploads and jobs


def test_safe_name_keeps_the_last_component_only():
    assert safe_name("../../etc/passwd") == "passwd"
    assert safe_name("C:\\scans\\maize 1.ply") == "maize 1.ply"
    assert safe_name("..") == "upload"
    assert safe_name(".hidden.ply") == "hidden.ply"
    assert safe_name("a/<script>.ply") == "_script_.ply"
    assert safe_name("x" * 300 + ".laz").endswith(".laz") and len(safe_name("x" * 300 + ".laz")) == 100


def test_upload_runs_the_pipeline_and_records_the_plant(served):
    client, _, pid = served
    p = client.get(f"/api/plants/{pid}").json()
    # the demo scan's known result (rootscope skeleton on the same file): 70 roots, 1612.5 mm
    assert p["traits"]["root_count"]["value"] == 70
    assert abs(p["traits"]["total_length"]["value"] - 1612.52) < 0.5
    assert p["traits"]["total_length"]["unit"] == "mm" and p["traits"]["root_density"]["unit"] == "mm^-2"
    assert len(p["roots"]) == 70 and p["roots"][0]["order"] == 1
    assert set(p["downloads"]) == {"rsml", "csv", "ply", "json", "png", "cloud"}


def test_traversal_names_are_stored_inside_the_data_folder(served):
    client, app, _ = served
    r = client.post("/api/upload", files=[("files", ("../../../evil.rsml", b"<rsml>"))])
    assert r.status_code == 202
    job = r.json()["jobs"][0]
    assert job["filename"] == "evil.rsml" and job["uploaded_as"] == "../../../evil.rsml"
    stored = app.state.config.data_dir / client.get(f"/api/jobs/{job['job']}").json()["upload"]
    assert stored.resolve().is_relative_to(app.state.config.data_dir.resolve())
    assert not (app.state.config.data_dir.parent / "evil.rsml").exists()
    wait_job(client, job["job"])


def test_a_bad_file_fails_its_own_job_with_the_cli_message(served):
    client, _, _ = served
    r = client.post(
        "/api/upload",
        files=[("files", ("broken.ply", b"not a ply at all\n")), ("files", ("notes.docx", b"hello"))],
    )
    assert r.status_code == 202
    jobs = [wait_job(client, j["job"]) for j in r.json()["jobs"]]
    assert [j["status"] for j in jobs] == ["failed", "failed"]
    # the messages `rootscope skeleton` prints, naming the file as uploaded
    assert jobs[0]["error"].startswith("broken.ply: ") and "PLY" in jobs[0]["error"]
    assert jobs[1]["error"].startswith("notes.docx: ") and ".docx" in jobs[1]["error"]
    assert client.get("/api/jobs").json()[0]["status"] == "failed"


def test_oversize_upload_is_413_while_streaming(tmp_path):
    app = create_app(ServeConfig(data_dir=tmp_path, max_upload=1000), start_workers=False)
    with TestClient(app) as client:
        r = client.post("/api/upload", files=[("files", ("big.ply", b"x" * 5000))])
        assert r.status_code == 413 and "limit" in r.json()["detail"]

        def body():  # no Content-Length: the limit is met while the chunks come in
            yield b'--b\r\nContent-Disposition: form-data; name="files"; filename="big.ply"\r\n\r\n'
            for _ in range(10):
                yield b"y" * 500
            yield b"\r\n--b--\r\n"

        r = client.post("/api/upload", content=body(), headers={"Content-Type": "multipart/form-data; boundary=b"})
        assert r.status_code == 413
        assert client.get("/api/jobs").json() == []
        assert not any(p.is_file() for p in (tmp_path / "uploads").rglob("*"))


def test_an_rsml_upload_gives_its_plant_with_the_same_traits(served):
    client, _, pid = served
    rsml = client.get(f"/api/plants/{pid}/files/rsml").content
    r = client.post("/api/upload", files=[("files", ("traced.rsml", rsml))])
    job = wait_job(client, r.json()["jobs"][0]["job"])
    assert job["status"] == "done", job
    p = client.get(f"/api/plants/{job['plants'][0]}").json()
    assert p["kind"] == "rsml" and p["traits"]["root_count"]["value"] == 70
    assert set(p["downloads"]) == {"rsml", "csv", "json", "png"}


def _poly(points) -> str:
    return (
        "<geometry><polyline>"
        + "".join(f'<point x="{x}" y="{y}" z="{z}"/>' for x, y, z in points)
        + ("</polyline></geometry>")
    )


def test_an_rsml_file_of_two_plants_gives_two_plants(served):
    client, _, _ = served
    primary = [(0, 0, 0), (0, 0, -1), (0, 0, -2), (0, 0, -3)]
    body = (
        f'<plant id="A" label="left"><root id="a">{_poly(primary)}</root></plant>'
        f'<plant id="B" label="right"><root id="b">{_poly(primary[:2])}</root><root id="c">{_poly(primary)}</root>'
        "</plant>"
    )
    rsml = (
        "<?xml version='1.0' encoding='UTF-8'?>\n<rsml><metadata><version>1</version><unit>cm</unit>"
        f"<resolution>1</resolution></metadata><scene>{body}</scene></rsml>"
    )
    r = client.post("/api/upload", files=[("files", ("pair.rsml", rsml.encode()))])
    job = wait_job(client, r.json()["jobs"][0]["job"])
    assert job["status"] == "done" and len(job["plants"]) == 2, job
    plants = [client.get(f"/api/plants/{p}").json() for p in job["plants"]]
    # 3 cm of root, and 1 + 3 cm: the known lengths of the two plants (units kept)
    assert [p["traits"]["root_count"]["value"] for p in plants] == [1, 2]
    assert [round(p["traits"]["total_length"]["value"], 6) for p in plants] == [3.0, 4.0]
    assert all(p["units"] == "cm" for p in plants)
    assert client.get(f"/api/plants/{job['plants'][1]}/files/rsml").content.count(b"<plant") == 1


def test_upload_that_is_not_multipart_is_400(served):
    client, _, _ = served
    assert client.post("/api/upload", content=b"abc", headers={"Content-Type": "text/plain"}).status_code == 400
    empty = client.post("/api/upload", files=[("other", ("a.ply", b"x"))])
    assert empty.status_code == 400 and "no files" in empty.json()["detail"]


def test_full_queue_is_503_with_retry_after(tmp_path):
    app = create_app(ServeConfig(data_dir=tmp_path, max_queue=2), start_workers=False)
    with TestClient(app) as client:
        r = client.post("/api/upload", files=[("files", (f"s{i}.ply", b"x")) for i in range(3)])
        assert r.status_code == 503 and r.headers["Retry-After"] == "5"
        assert len(r.json()["jobs"]) == 2 and r.json()["refused"] == ["s2.ply"]
        again = client.post("/api/upload", files=[("files", ("s3.ply", b"x"))])
        assert again.status_code == 503 and again.headers["Retry-After"]
        assert len(client.get("/api/jobs").json()) == 2


def test_progress_streams_until_the_job_ends(served_app):
    client, _, _, text = served_app  # the events of the demo scan's job, followed while it ran
    events = sse_events(text)
    assert events[-1][0] == "end" and events[-1][1]["status"] == "done" and events[-1][1]["plants"]
    progress = [d["progress"] for kind, d in events if kind == "progress"]
    assert progress == sorted(progress) and progress[-1] == 1
    assert any(d["stage"].startswith("skeletonizing") for _, d in events)  # live stages, not just the end
    assert client.get("/api/jobs/j999/events").status_code == 404


# ---------------------------------------------------------------------------- results


def test_pages_render(served):
    client, _, pid = served
    home = client.get("/")
    assert home.status_code == 200 and f'href="/plants/{pid}"' in home.text and "CSV export" in home.text
    page = client.get(f"/plants/{pid}").text
    assert 'id="view"' in page and "/static/plotly.min.js" in page and 'data-field="total_length"' in page
    assert 'id="roots"' in page and "RSML" in page
    comp = client.get(f"/compare?ids={pid},{pid}")
    assert comp.status_code == 200 and "Comparison of 2 plants" in comp.text
    assert client.get("/compare?ids=p1,p404").status_code == 404
    assert client.get("/plants/p404").status_code == 404


def test_static_files_are_served_offline(served):
    client, _, _ = served
    js = client.get("/static/plotly.min.js")
    assert js.status_code == 200 and len(js.content) > 1_000_000 and b"plotly" in js.content[:2000].lower()
    assert client.get("/static/app.js").status_code == 200
    assert client.get("/static/..%2Fapp.py").status_code == 404


def test_plants_table_and_csv_export(served):
    client, _, pid = served
    rows = list(csv.DictReader(io.StringIO(client.get("/api/plants.csv").text)))
    row = next(r for r in rows if r["id"] == pid)
    assert row["name"] == "demo_root" and row["root_count"] == "70" and row["units"] == "mm"


def test_view_data_has_the_cloud_and_the_roots_by_order(served):
    client, _, pid = served
    v = client.get(f"/api/plants/{pid}/view").json()
    assert 1000 < len(v["cloud"]) <= 6000 and len(v["roots"]) == 70
    assert {r["order"] for r in v["roots"]} == {1, 2, 3, 4}


def test_downloads(served):
    client, _, pid = served
    rsml = client.get(f"/api/plants/{pid}/files/rsml")
    assert rsml.status_code == 200 and b"<rsml" in rsml.content[:500]
    assert 'filename="demo_root.rsml"' in rsml.headers["content-disposition"]
    assert client.get(f"/api/plants/{pid}/files/csv").text.startswith("root_id,parent_id,order")
    assert client.get(f"/api/plants/{pid}/files/ply").content.startswith(b"ply")
    assert json.loads(client.get(f"/api/plants/{pid}/files/json").content)["root_count"] == 70
    assert client.get(f"/api/plants/{pid}/files/png").content[:4] == b"\x89PNG"
    assert client.get(f"/api/plants/{pid}/files/cloud").content == DEMO.read_bytes()
    assert client.get(f"/api/plants/{pid}/files/exe").status_code == 404


# ---------------------------------------------------------------------------- chat


def test_chat_streams_the_answer_with_citations_and_the_verdict(served):
    client, app, pid = served
    r = client.post("/api/chat", json={"plants": [pid], "question": "How many roots does it have?"})
    assert r.status_code == 200
    events = sse_events(r.text)
    texts = [d["text"] for kind, d in events if kind == "text"]
    assert len(texts) > 3  # streamed in pieces
    done = events[-1][1]
    assert events[-1][0] == "done" and done["verdict"] == "passed" and done["reasons"] == []
    assert "".join(texts) == done["text"] and "Answer: 70" in done["text"]
    cites = {c["field"]: c for c in done["citations"]}
    assert cites["root_count"]["text"] == "70" and cites["root_count"]["plant"] == pid
    assert cites["total_length"]["text"] == "161 cm"  # the analyst reads the mm scan (1612.5 mm) in its reference's cm
    assert "root_count = 70" in app.state.analysts._backend.prompts[-1]


def test_chat_verdict_failed_is_shown(served):
    client, app, pid = served
    backend = app.state.analysts._backend
    app.state.analysts._backend = Scripted(
        "Evidence: width [[plant_9.width]].\nReasoning: x.\nAnswer: [[plant_9.width]]"
    )
    try:
        done = sse_events(client.post("/api/chat", json={"plants": [pid], "question": "How wide?"}).text)[-1][1]
    finally:
        app.state.analysts._backend = backend
    assert done["verdict"] == "failed" and "unknown_reference" in done["reasons"] and done["retried"]
    assert done["citations"][0]["known"] is False


def test_chat_bad_requests(served):
    client, _, pid = served
    assert client.post("/api/chat", json={"plants": [pid]}).status_code == 400
    assert client.post("/api/chat", json={"question": "x"}).status_code == 400
    assert client.post("/api/chat", json={"plants": ["p404"], "question": "x"}).status_code == 404


def test_generations_beyond_the_bound_get_503(served):
    client, app, pid = served
    service = app.state.analysts
    backend, limits = service._backend, (service.max_generations, service.max_waiting)
    service._backend, service.max_generations, service.max_waiting = Scripted(delay=0.05), 1, 0
    try:
        first = threading.Thread(
            target=lambda: client.post("/api/chat", json={"plants": [pid], "question": "How many roots?"})
        )
        first.start()
        while service.active == 0:
            time.sleep(0.01)
        r = client.post("/api/chat", json={"plants": [pid], "question": "How many roots?"})
        assert r.status_code == 503 and r.headers["Retry-After"] == "5"
        v1 = client.post(
            "/v1/chat/completions", json={"model": "analyst_tiny", "messages": [{"role": "user", "content": "hi"}]}
        )
        assert v1.status_code == 503 and v1.json()["error"]["type"] == "server_busy"
        first.join()
        assert service.active == 0
    finally:
        service._backend, (service.max_generations, service.max_waiting) = backend, limits


# ---------------------------------------------------------------------------- OpenAI routes (TestClient)


def test_v1_models_and_unknown_model(served):
    client, _, _ = served
    assert client.get("/v1/models").json()["data"][0]["id"] == "analyst_tiny"
    r = client.post("/v1/chat/completions", json={"model": "gpt-x", "messages": [{"role": "user", "content": "a"}]})
    assert r.status_code == 404 and r.json()["error"]["code"] == "model_not_found"


def test_v1_mentions_put_the_plants_evidence_in_the_prompt(served):
    client, app, pid = served
    body = {"model": "analyst_tiny", "messages": [{"role": "user", "content": f"@{pid} How many roots?"}]}
    r = client.post("/v1/chat/completions", json=body).json()
    assert r["object"] == "chat.completion" and "Answer: 70" in r["choices"][0]["message"]["content"]
    assert r["rootscope"]["plants"] == [pid] and r["rootscope"]["verdict"] == "passed"
    assert r["usage"]["prompt_tokens"] > 100  # counted on the evidence prompt the model saw, not the question
    prompt = app.state.analysts._backend.prompts[-1]
    assert "root_count = 70" in prompt and "@" not in prompt
    stream = client.post("/v1/chat/completions", json={**body, "stream": True}).text
    assert stream.rstrip().endswith("data: [DONE]")
    chunks = [json.loads(line[6:]) for line in stream.splitlines() if line.startswith("data: {")]
    assert chunks[0]["choices"][0]["delta"]["role"] == "assistant"
    assert chunks[-1]["choices"][0]["finish_reason"] == "stop" and chunks[-1]["rootscope"]["verdict"] == "passed"
    assert "".join(c["choices"][0]["delta"].get("content", "") for c in chunks) == r["choices"][0]["message"]["content"]
    missing = client.post("/v1/chat/completions", json={**body, "plants": ["p404"]})
    assert missing.status_code == 404 and missing.json()["error"]["code"] == "plant_not_found"


def test_token_guards_every_route(tmp_path):
    app = create_app(ServeConfig(data_dir=tmp_path, token="s3cret", model=str(TINY_DIR)), start_workers=False)
    with TestClient(app) as client:
        for method, path in [
            ("GET", "/"),
            ("GET", "/api/plants"),
            ("POST", "/api/upload"),
            ("GET", "/v1/models"),
            ("POST", "/v1/chat/completions"),
            ("GET", "/static/app.js"),
            ("GET", "/healthz"),
        ]:
            r = client.request(method, path)
            assert r.status_code == 401, path
        assert client.get("/v1/models").json()["error"]["code"] == "invalid_api_key"
        assert client.get("/api/plants", headers={"Authorization": "Bearer wrong"}).status_code == 401
        assert client.get("/api/plants", headers={"Authorization": "Bearer s3cret"}).status_code == 200
        page = client.get("/?token=s3cret")  # a browser: the token once in the address, then a cookie
        assert page.status_code == 200 and "rootscope_token=s3cret" in page.headers["set-cookie"]
        assert client.get("/api/plants").status_code == 200


def test_healthz_says_the_model_loads_lazily(tmp_path):
    app = create_app(ServeConfig(data_dir=tmp_path), start_workers=False)
    with TestClient(app) as client:
        h = client.get("/healthz").json()
        assert h["ok"] and h["model"] == "rootscope-analyst" and h["model_loaded"] is False
