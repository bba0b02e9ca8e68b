"""OpenAIBackend and openai_finetune against a local fake of the OpenAI API (no network)."""

import email.parser
import json
import math
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import urlparse

import pytest

from rootscope.corpus.build import SYSTEM_PROMPT
from rootscope.errors import RootscopeError
from rootscope.lm.openai_backend import OpenAIBackend, openai_finetune, sse_events

KEY = "sk-test-0123456789abcdef"
ENV = "ROOTSCOPE_TEST_OPENAI_KEY"
PIECES = ["Evidence: ", "[[width]] (high).", "\nReasoning: wide", ".\nAnswer: ", "B"]
ANSWER = "Evidence: [[width]] (high).\nReasoning: wide.\nAnswer: B"
FT_MODEL = "ft:gpt-4o-mini:org:rootscope:abc123"


def _alternatives(lead: str) -> list:
    return [
        {"token": f"{lead}{t}", "logprob": lp} for t, lp in ((" B", -0.1), (" A", -2.5), (" c", -4.0), (" b", -5.0))
    ]


#: three ways a tokenizer may split "Answer: B"; the scored position is the last token
LAYOUTS = {
    "marker then ' B'": ["Answer", ":", " B"],
    "whitespace token first": ["Answer:", " ", "B"],
    "one token spans the colon": ["Answer", ": B"],
}


def _logprobs(layout: list) -> list:
    head = ["Evidence", ":", " [[", "width", "]]", " (high).\n", "Reasoning", ":", " wide.\n"]
    tokens = [{"token": t, "logprob": -0.01, "top_logprobs": [{"token": t, "logprob": -0.01}]} for t in head + layout]
    last = tokens[-1]
    lead = ":" if last["token"] == ": B" else ""
    alts = _alternatives(lead)
    if last["token"] == "B":  # after a whitespace token the alternatives carry no space
        alts = [{"token": a["token"].strip(), "logprob": a["logprob"]} for a in alts]
    last.update(logprob=-0.1, top_logprobs=alts)
    return tokens


class FakeOpenAI:
    """The OpenAI endpoints rootscope uses, recording every request."""

    def __init__(self):
        self.requests: list = []
        self.fail: tuple | None = None  # (status, message) for every request
        self.layout = LAYOUTS["marker then ' B'"]
        self.logprobs = True
        self.statuses = ["running", "succeeded"]  # one per job GET, the last one repeats
        self.job_error = None
        self.files: list = []
        self.job_gets = 0
        self.gate = threading.Event()  # the stream waits for it after its first piece
        self.gate_opened: bool | None = None

    # ------------------------------------------------------------------ replies
    def reply(self, method: str, path: str, body: bytes, headers) -> tuple:
        """Return (status, headers, payload) for one request; a stream's payload is a
        list of events, sent one at a time."""
        if self.fail:
            status, message = self.fail
            # a careless server echoing the credentials it got
            echo = f"{message} (got {headers.get('Authorization')})"
            return status, {}, json.dumps({"error": {"message": echo, "type": "x"}}).encode()
        route = urlparse(path).path
        if method == "POST" and route == "/v1/chat/completions":
            request = json.loads(body)
            return self.stream() if request.get("stream") else self.completion()
        if method == "POST" and route == "/v1/files":
            fid = f"file-{len(self.files) + 1}"
            self.files.append(fid)
            return self.json({"id": fid, "object": "file", "purpose": "fine-tune"})
        if method == "POST" and route == "/v1/fine_tuning/jobs":
            return self.json(self.job("validating_files"))
        if method == "GET" and route == "/v1/fine_tuning/jobs/ftjob-1":
            status = self.statuses[min(self.job_gets, len(self.statuses) - 1)]
            self.job_gets += 1
            return self.json(self.job(status))
        if method == "GET" and route == "/v1/fine_tuning/jobs/ftjob-1/events":
            events = [
                {
                    "id": f"ev-{i}",
                    "object": "fine_tuning.job.event",
                    "created_at": i,
                    "level": "info",
                    "message": f"event {i}",
                }
                for i in range(1, self.job_gets + 2)
            ]  # one more per poll
            return self.json({"object": "list", "data": events[::-1], "has_more": False})
        return 404, {}, json.dumps({"error": {"message": f"no route {method} {route}"}}).encode()

    def json(self, obj: dict) -> tuple:
        return 200, {"Content-Type": "application/json"}, json.dumps(obj).encode()

    def job(self, status: str) -> dict:
        done = status == "succeeded"
        return {
            "id": "ftjob-1",
            "object": "fine_tuning.job",
            "status": status,
            "fine_tuned_model": FT_MODEL if done else None,
            "trained_tokens": 1234 if done else None,
            "error": self.job_error if status == "failed" else None,
        }

    def stream(self) -> tuple:
        chunks = [{"choices": [{"index": 0, "delta": {"role": "assistant"}}]}]
        chunks += [{"choices": [{"index": 0, "delta": {"content": p}}]} for p in PIECES]
        chunks += [
            {"choices": [{"index": 0, "delta": {}, "finish_reason": "stop"}]},
            {"choices": [], "usage": {"total_tokens": 9}},
        ]
        events = [f"data: {json.dumps(c)}\n\n".encode() for c in chunks] + [b"data: [DONE]\n\n"]
        return 200, {"Content-Type": "text/event-stream"}, events

    def completion(self) -> tuple:
        logprobs = {"content": _logprobs(self.layout)} if self.logprobs else None
        return self.json(
            {
                "choices": [
                    {
                        "index": 0,
                        "finish_reason": "stop",
                        "logprobs": logprobs,
                        "message": {"role": "assistant", "content": ANSWER},
                    }
                ]
            }
        )

    # ------------------------------------------------------------------ helpers
    def bodies(self, route: str) -> list:
        return [r["body"] for r in self.requests if urlparse(r["path"]).path == route]

    def json_bodies(self, route: str) -> list:
        return [json.loads(b) for b in self.bodies(route)]


@pytest.fixture(scope="module")
def server():
    """One local HTTP server for the module; each test's ``fake`` gives it a fresh state."""
    current: dict = {}

    class Handler(BaseHTTPRequestHandler):
        def _serve(self):
            state = current["state"]
            body = self.rfile.read(int(self.headers.get("Content-Length") or 0))
            state.requests.append(
                {"method": self.command, "path": self.path, "headers": dict(self.headers), "body": body}
            )
            status, headers, payload = state.reply(self.command, self.path, body, self.headers)
            self.send_response(status)
            for k, v in headers.items():
                self.send_header(k, v)
            if isinstance(payload, bytes):
                self.send_header("Content-Length", str(len(payload)))
                self.end_headers()
                self.wfile.write(payload)
                return
            self.end_headers()  # a stream: HTTP/1.0, it ends when the connection closes
            for i, event in enumerate(payload):
                self.wfile.write(event)
                self.wfile.flush()
                if i == 1:  # the first content piece is out
                    state.gate_opened = state.gate.wait(timeout=5)

        do_GET = do_POST = _serve

        def log_message(self, *args):
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield current, f"http://127.0.0.1:{httpd.server_address[1]}/v1"
    httpd.shutdown()
    httpd.server_close()
    thread.join()


@pytest.fixture
def fake(server):
    current, url = server
    current["state"] = state = FakeOpenAI()
    state.url = url
    return state


@pytest.fixture
def key(monkeypatch):
    monkeypatch.setenv(ENV, KEY)
    return KEY


def _backend(fake, **kw):
    return OpenAIBackend("gpt-test", base_url=fake.url, api_key_env=ENV, **kw)


# ----------------------------------------------------------------------- generate
def test_generate_streams_the_pieces_in_order_with_the_documented_request(fake, key):
    stream = _backend(fake).generate(
        "[Evidence]\nx\n\n[Question]\nwhy?", max_new_tokens=64, stop=["\n\n"], temperature=0.5
    )
    first = next(stream)  # arrives while the server still holds the rest back
    fake.gate.set()
    assert [first, *stream] == PIECES
    assert fake.gate_opened is True
    (req,) = fake.requests
    assert req["method"] == "POST" and req["path"] == "/v1/chat/completions"
    assert req["headers"]["Authorization"] == f"Bearer {KEY}"
    assert req["headers"]["Content-Type"] == "application/json"
    body = json.loads(req["body"])
    assert body == {
        "model": "gpt-test",
        "stream": True,
        "max_tokens": 64,
        "temperature": 0.5,
        "stop": ["\n\n"],
        "messages": [
            {"role": "system", "content": SYSTEM_PROMPT},
            {"role": "user", "content": "[Evidence]\nx\n\n[Question]\nwhy?"},
        ],
    }


def test_complete_joins_the_stream_and_no_key_sends_no_authorization(fake, monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    fake.gate.set()
    assert _backend(fake).complete("q") == "".join(PIECES)
    assert "Authorization" not in fake.requests[0]["headers"]


def test_base_url_comes_from_the_environment(fake, key, monkeypatch):
    monkeypatch.setenv("OPENAI_BASE_URL", fake.url + "/")
    backend = OpenAIBackend("gpt-test", api_key_env=ENV)
    assert backend.base_url == fake.url
    fake.gate.set()
    assert backend.complete("q") == ANSWER


def test_openai_itself_gets_max_completion_tokens(key):
    backend = OpenAIBackend("gpt-test", base_url="https://api.openai.com/v1", api_key_env=ENV)
    body = backend._body("q", max_new_tokens=32, temperature=0.0)
    assert body["max_completion_tokens"] == 32 and "max_tokens" not in body


def test_sse_events_join_multiline_data_and_stop_at_done():
    lines = [
        b": comment\n",
        b'data: {"a":\r\n',
        b"data: 1}\r\n",
        b"\r\n",
        b"data: [DONE]\n",
        b"\n",
        b'data: {"never": 1}\n',
        b"\n",
    ]
    assert list(sse_events(lines)) == [{"a": 1}]


# ------------------------------------------------------------------------- choose
@pytest.mark.parametrize("layout", LAYOUTS.values(), ids=LAYOUTS.keys())
def test_choose_scores_the_first_token_after_the_answer_marker(fake, key, layout):
    fake.layout = layout
    choice = _backend(fake).choose("q", ["A", "B", "C", "D"], max_new_tokens=100)
    assert choice.best == 1
    assert choice.scores[:3] == [-2.5, -0.1, -4.0]  # C only as " c": case-insensitive
    assert choice.scores[3] == -math.inf
    assert choice.prefix == "Evidence: [[width]] (high).\nReasoning: wide.\nAnswer:"
    body = fake.json_bodies("/v1/chat/completions")[0]
    assert body["logprobs"] is True and body["top_logprobs"] == 20
    assert body["stream"] is False and body["max_tokens"] == 100 and body["temperature"] == 0.0
    assert [m["role"] for m in body["messages"]] == ["system", "user"]


def test_choose_prefers_the_same_case_and_matches_a_longer_choice_by_its_first_token(fake, key):
    choice = _backend(fake).choose("q", ["b", " Bee ", "(A)"])
    assert choice.scores == [-5.0, -0.1, -math.inf]


def test_choose_without_logprobs_is_a_clear_error(fake, key):
    fake.logprobs = False
    with pytest.raises(RootscopeError, match="logprobs"):
        _backend(fake).choose("q", ["A", "B"])


# ------------------------------------------------------------------- errors & keys
def test_http_401_names_the_status_and_message_but_never_the_key(fake, key):
    fake.fail = (401, "Incorrect API key provided")
    backend = _backend(fake)
    for call in (lambda: list(backend.generate("q")), lambda: backend.choose("q", ["A"])):
        with pytest.raises(RootscopeError) as e:
            call()
        text = str(e.value)
        assert "HTTP 401" in text and "Incorrect API key provided" in text
        assert KEY not in text and "\n" not in text
    assert KEY not in repr(vars(backend)) + repr(vars(backend._api))


def test_a_missing_key_for_openai_names_the_variable(monkeypatch, tmp_path):
    monkeypatch.delenv(ENV, raising=False)
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    with pytest.raises(RootscopeError, match=ENV):
        OpenAIBackend("gpt-4o-mini", api_key_env=ENV)
    (tmp_path / "openai_train.jsonl").write_text("{}\n")
    with pytest.raises(RootscopeError, match=ENV):
        openai_finetune(tmp_path, "gpt-4o-mini", api_key_env=ENV, progress=lambda m: None)


def test_an_unreachable_server_is_a_rootscope_error(key):
    backend = OpenAIBackend("m", base_url="http://127.0.0.1:9/v1", api_key_env=ENV, timeout=2)
    with pytest.raises(RootscopeError, match="cannot reach"):
        backend.complete("q")


# -------------------------------------------------------------------- fine-tuning
def _corpus(tmp_path, val=True):
    tmp_path.mkdir(exist_ok=True)
    rec = {
        "messages": [
            {"role": "system", "content": "s"},
            {"role": "user", "content": "u"},
            {"role": "assistant", "content": "Answer: A"},
        ]
    }
    (tmp_path / "openai_train.jsonl").write_text(json.dumps(rec) + "\n" + json.dumps(rec) + "\n")
    if val:
        (tmp_path / "openai_val.jsonl").write_text(json.dumps(rec) + "\n")
    return tmp_path


def _form(body: bytes, content_type: str) -> dict:
    msg = email.parser.BytesParser().parsebytes(f"Content-Type: {content_type}\r\n\r\n".encode() + body)
    assert msg.is_multipart()
    return {
        p.get_param("name", header="content-disposition"): (p.get_filename(), p.get_payload(decode=True))
        for p in msg.get_payload()
    }


def test_finetune_uploads_creates_the_job_and_polls_to_the_model(fake, key, tmp_path):
    qa = _corpus(tmp_path / "qa")
    out = tmp_path / "runs" / "job.json"
    said: list = []
    record = openai_finetune(
        qa, "gpt-4o-mini", out, base_url=fake.url, n_epochs=3, poll_seconds=0, progress=said.append, api_key_env=ENV
    )

    uploads = [r for r in fake.requests if r["path"] == "/v1/files"]
    assert len(uploads) == 2
    for req, name in zip(uploads, ("openai_train.jsonl", "openai_val.jsonl"), strict=True):
        assert req["headers"]["Authorization"] == f"Bearer {KEY}"
        assert req["headers"]["Content-Type"].startswith("multipart/form-data; boundary=")
        form = _form(req["body"], req["headers"]["Content-Type"])
        assert form["purpose"] == (None, b"fine-tune")
        assert form["file"] == (name, (qa / name).read_bytes())

    (job,) = fake.json_bodies("/v1/fine_tuning/jobs")
    assert job == {
        "model": "gpt-4o-mini",
        "training_file": "file-1",
        "validation_file": "file-2",
        "suffix": "rootscope",
        "method": {"type": "supervised", "supervised": {"hyperparameters": {"n_epochs": 3}}},
    }

    assert fake.job_gets == 2  # running, then succeeded
    assert json.loads(out.read_text()) == record
    assert record["job_id"] == "ftjob-1" and record["status"] == "succeeded"
    assert record["fine_tuned_model"] == FT_MODEL and record["trained_tokens"] == 1234
    assert record["model"] == "gpt-4o-mini" and record["base_url"] == fake.url
    assert (record["training_file"], record["validation_file"]) == ("file-1", "file-2")
    assert [e["message"] for e in record["events"]] == ["event 1", "event 2", "event 3"]
    assert "[info] event 3" in said and any(FT_MODEL in m for m in said)
    assert not list(out.parent.glob("*.tmp"))


def test_finetune_without_val_or_epochs_sends_neither(fake, key, tmp_path):
    openai_finetune(
        _corpus(tmp_path, val=False),
        "gpt-4o-mini",
        base_url=fake.url,
        poll_seconds=0,
        progress=lambda m: None,
        api_key_env=ENV,
    )
    (job,) = fake.json_bodies("/v1/fine_tuning/jobs")
    assert "validation_file" not in job
    assert job["method"] == {"type": "supervised", "supervised": {}}
    assert len(fake.bodies("/v1/files")) == 1


def test_finetune_stops_after_max_polls_with_the_job_id_recorded(fake, key, tmp_path):
    fake.statuses = ["running"]
    out = tmp_path / "job.json"
    record = openai_finetune(
        _corpus(tmp_path),
        "gpt-4o-mini",
        out,
        base_url=fake.url,
        poll_seconds=0,
        progress=lambda m: None,
        api_key_env=ENV,
        max_polls=2,
    )
    assert fake.job_gets == 2
    saved = json.loads(out.read_text())
    assert saved["job_id"] == record["job_id"] == "ftjob-1"
    assert saved["status"] == "running" and saved["fine_tuned_model"] is None


def test_a_failed_job_raises_its_error_after_writing_the_record(fake, key, tmp_path):
    fake.statuses = ["running", "failed"]
    fake.job_error = {"code": "invalid_training_file", "message": "too few examples"}
    out = tmp_path / "job.json"
    with pytest.raises(RootscopeError, match="ftjob-1 failed: too few examples"):
        openai_finetune(
            _corpus(tmp_path),
            "gpt-4o-mini",
            out,
            base_url=fake.url,
            poll_seconds=0,
            progress=lambda m: None,
            api_key_env=ENV,
        )
    saved = json.loads(out.read_text())
    assert saved["status"] == "failed" and saved["job_id"] == "ftjob-1"


def test_finetune_names_a_missing_training_file(fake, key, tmp_path):
    with pytest.raises(RootscopeError, match="openai_train.jsonl"):
        openai_finetune(tmp_path, "gpt-4o-mini", base_url=fake.url, api_key_env=ENV, progress=lambda m: None)
    assert fake.requests == []


def test_a_finetune_http_error_hides_the_key(fake, key, tmp_path):
    fake.fail = (401, "Incorrect API key provided")
    with pytest.raises(RootscopeError) as e:
        openai_finetune(_corpus(tmp_path), "gpt-4o-mini", base_url=fake.url, api_key_env=ENV, progress=lambda m: None)
    assert "HTTP 401" in str(e.value) and KEY not in str(e.value)
