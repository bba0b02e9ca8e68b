"""The analyst behind an OpenAI(-compatible) chat completions API, and OpenAI fine-tuning.

``OpenAIBackend`` implements ``rootscope.lm.backend.Backend`` over HTTP with the standard
library only (no ``openai`` package): ``generate`` streams ``POST {base}/chat/completions``
as server-sent events, ``choose`` scores multiple-choice options from the token
log-probabilities of one non-streamed reply. It talks to api.openai.com or to any server
with the same API (vLLM, Ollama, llama.cpp server); the corpus system prompt
(``rootscope.corpus.build.SYSTEM_PROMPT``) is the system message and the corpus prompt
the user message, as in the ``openai_*.jsonl`` fine-tuning files.

``openai_finetune`` uploads a corpus folder's ``openai_train.jsonl`` (and
``openai_val.jsonl``), starts a supervised fine-tuning job, follows it to the end and
keeps a JSON record of it.

The API key is read from an environment variable (``OPENAI_API_KEY`` by default) at each
request: it is never written to disk, never kept on the objects, and removed from every
error message. api.openai.com needs a key; other servers are asked without one when the
variable is unset. The endpoint root defaults to ``$OPENAI_BASE_URL``, else
``https://api.openai.com/v1``.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
import uuid
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from ..corpus.build import SYSTEM_PROMPT
from ..errors import RootscopeError
from .backend import ANSWER_MARKER, Backend, Choice, cut_at_marker

OPENAI_BASE_URL = "https://api.openai.com/v1"
#: the most alternatives per position the chat API returns
TOP_LOGPROBS = 20
TRAIN_FILE = "openai_train.jsonl"
VAL_FILE = "openai_val.jsonl"
#: fine-tuning job states after which nothing changes
FINAL_STATES = ("succeeded", "failed", "cancelled")
FINETUNE_TIMEOUT = 300.0
EVENTS_PAGE = 100


# ---------------------------------------------------------------------------------- HTTP
def resolve_base_url(base_url: str | None = None) -> str:
    """Return the endpoint root: ``base_url``, else ``$OPENAI_BASE_URL``, else OpenAI's."""
    return (base_url or os.environ.get("OPENAI_BASE_URL") or OPENAI_BASE_URL).rstrip("/")


def is_openai(base_url: str) -> bool:
    """Whether ``base_url`` is OpenAI's own API (which needs a key and its newest fields)."""
    return urllib.parse.urlparse(base_url).hostname == "api.openai.com"


class _Api:
    """JSON requests to one endpoint root, authorized from an environment variable."""

    def __init__(self, base_url: str | None, api_key_env: str, timeout: float):
        self.base_url = resolve_base_url(base_url)
        self.api_key_env = api_key_env
        self.timeout = timeout
        self._key()  # a missing key fails here, before any request

    def _key(self) -> str | None:
        key = os.environ.get(self.api_key_env) or None
        if key is None and is_openai(self.base_url):
            raise RootscopeError(
                f"{self.api_key_env} is not set: the OpenAI API needs a key (export {self.api_key_env}=...)"
            )
        return key

    def redact(self, text: str) -> str:
        """``text`` on one line, with the API key (should a server echo it) masked."""
        key = os.environ.get(self.api_key_env)
        if key:
            text = text.replace(key, "***")
        return " ".join(text.split())

    def open(self, method: str, path: str, data: bytes | None = None, content_type: str = "application/json"):
        """Send a request and return the open response; failures are RootscopeErrors."""
        url = self.base_url + path
        headers = {} if data is None else {"Content-Type": content_type}
        key = self._key()
        if key:
            headers["Authorization"] = f"Bearer {key}"
        req = urllib.request.Request(url, data=data, headers=headers, method=method)
        try:
            return urllib.request.urlopen(req, timeout=self.timeout)
        except urllib.error.HTTPError as e:
            detail = _error_message(e.read())
            raise RootscopeError(self.redact(f"{method} {url}: HTTP {e.code}: {detail}")) from None
        except (urllib.error.URLError, OSError) as e:
            reason = getattr(e, "reason", e)
            raise RootscopeError(self.redact(f"cannot reach {url} ({reason})")) from None

    def json(self, method: str, path: str, payload: dict | None = None) -> dict:
        data = None if payload is None else json.dumps(payload).encode()
        return self.read_json(self.open(method, path, data), path)

    def read_json(self, response, path: str) -> dict:
        try:
            with response:
                reply = json.loads(response.read().decode())
        except (ValueError, OSError) as e:
            message = f"{self.base_url}{path}: unreadable reply ({e})"
            raise RootscopeError(self.redact(message)) from None
        if not isinstance(reply, dict):
            raise RootscopeError(f"{self.base_url}{path}: unexpected reply (not a JSON object)")
        return reply


def _error_message(body: bytes) -> str:
    """The ``error.message`` of an API error body, else the start of the body."""
    text = body.decode("utf-8", "replace")
    try:
        err = json.loads(text).get("error")
    except (ValueError, AttributeError):
        err = None
    return _error_text(err) if err else (text[:300] or "no details")


def _error_text(err) -> str:
    """The message of an API ``error`` value (an object with ``message``, or a string)."""
    return str(err.get("message") or err) if isinstance(err, dict) else str(err)


def sse_events(lines: Iterable[bytes]) -> Iterator[dict]:
    """Yield the JSON payload of each server-sent event until ``data: [DONE]``.

    An event's ``data:`` lines are joined with newlines and end at a blank line.
    """
    data: list = []
    for raw in itertools.chain(lines, [b""]):
        line = raw.decode("utf-8").rstrip("\r\n")
        if line.startswith("data:"):
            data.append(line[5:].lstrip(" "))
        elif not line and data:
            payload = "\n".join(data)
            data = []
            if payload.strip() == "[DONE]":
                return
            try:
                yield json.loads(payload)
            except ValueError:
                raise RootscopeError(f"unreadable stream event: {payload[:200]}") from None


# ------------------------------------------------------------------------------- backend
class OpenAIBackend(Backend):
    """A model served by OpenAI's chat completions API or a compatible server.

    Parameters
    ----------
    model : str
        The model name, e.g. ``gpt-4o-mini`` or a fine-tuned ``ft:...`` id.
    base_url : str, optional
        The endpoint root; default ``$OPENAI_BASE_URL``, else ``https://api.openai.com/v1``.
    api_key_env : str, default "OPENAI_API_KEY"
        The environment variable that holds the key (required for api.openai.com only).
    system_prompt : str, default the corpus system prompt
        Sent as the system message; empty sends none.
    timeout : float, default 120
        Seconds per request.
    """

    name = "openai"

    def __init__(
        self,
        model: str,
        base_url: str | None = None,
        *,
        api_key_env: str = "OPENAI_API_KEY",
        system_prompt: str = SYSTEM_PROMPT,
        timeout: float = 120,
    ):
        self.model = model
        self.system_prompt = system_prompt
        self._api = _Api(base_url, api_key_env, timeout)
        self.base_url = self._api.base_url

    def _body(
        self, prompt: str, *, max_new_tokens: int, temperature: float, stop: list | None = None, stream: bool = False
    ) -> dict:
        messages = [{"role": "user", "content": prompt}]
        if self.system_prompt:
            messages.insert(0, {"role": "system", "content": self.system_prompt})
        # OpenAI replaced max_tokens (deprecated, refused by its reasoning models) with
        # max_completion_tokens; compatible servers know max_tokens.
        limit = "max_completion_tokens" if is_openai(self.base_url) else "max_tokens"
        body = {
            "model": self.model,
            "messages": messages,
            "stream": stream,
            limit: max_new_tokens,
            "temperature": temperature,
        }
        if stop:
            body["stop"] = list(stop)
        return body

    def generate(
        self, prompt: str, *, max_new_tokens: int = 256, stop: list | None = None, temperature: float = 0.0
    ) -> Iterator[str]:
        """Stream the answer's text pieces.

        A stop string ends the answer on the server, which leaves the stop string out.
        """
        body = self._body(prompt, max_new_tokens=max_new_tokens, temperature=temperature, stop=stop, stream=True)
        with self._api.open("POST", "/chat/completions", json.dumps(body).encode()) as r:
            try:
                for event in sse_events(r):
                    piece = _delta_content(event)
                    if piece:
                        yield piece
            except OSError as e:
                message = f"{self.base_url}: the answer stream broke off ({e})"
                raise RootscopeError(self._api.redact(message)) from None

    def choose(self, prompt: str, choices: list, *, max_new_tokens: int = 256) -> Choice:
        """Answer greedily, then score each choice at the first token after ``Answer:``.

        This is the chat API's nearest equivalent of ``LocalBackend``'s log-likelihood
        scoring: the API gives no likelihood of arbitrary text, only, at each generated
        position, the log-probabilities of the ``TOP_LOGPROBS`` (20) likeliest tokens. A
        choice's score is the log-probability of its first token at the first
        non-whitespace position after ``Answer:``: the longest listed token the choice
        begins with (ignoring surrounding spaces; same case preferred, else any case),
        ``-inf`` when none is listed (every score is ``-inf`` when the reply has no
        ``Answer:``). Choices that share their first token tie, so this suits
        single-token options (letters, True/False) best. The ``prefix`` is the reply up to
        ``Answer:``.
        """
        body = self._body(prompt, max_new_tokens=max_new_tokens, temperature=0.0)
        body.update(logprobs=True, top_logprobs=TOP_LOGPROBS)
        reply = self._api.json("POST", "/chat/completions", body)
        content, tokens = _content_and_logprobs(reply)
        position = answer_position(tokens)
        if position is None:
            return Choice(cut_at_marker(content), [-math.inf] * len(choices))
        alternatives, lead = position
        return Choice(cut_at_marker(content), [first_token_logprob(c, alternatives, lead) for c in choices])


def _delta_content(event: dict) -> str | None:
    if event.get("error"):
        raise RootscopeError(f"stream error: {_error_text(event['error'])}")
    choices = event.get("choices") or []  # a usage-only chunk has none
    return (choices[0].get("delta") or {}).get("content") if choices else None


def _content_and_logprobs(reply: dict) -> tuple[str, list]:
    try:
        choice = reply["choices"][0]
        content = choice["message"].get("content") or ""
    except (KeyError, IndexError, TypeError, AttributeError):
        raise RootscopeError("unexpected reply (no choices[0].message)") from None
    tokens = (choice.get("logprobs") or {}).get("content")
    if not tokens:
        raise RootscopeError(
            "the server returned no token logprobs: choose needs a model and "
            "server that support logprobs with top_logprobs"
        )
    return content, tokens


def answer_position(tokens: list) -> tuple[list, str] | None:
    """Find the first token that ends past ``Answer:`` with more than whitespace there.

    Returns that position's alternatives (its ``top_logprobs`` plus the token itself) and
    ``lead``, the part of the token before the marker's end (``""`` unless one token
    spans both, e.g. ``": B"``); None when the reply has no marker or nothing after it.
    """
    text = "".join(t.get("token", "") for t in tokens)
    at = text.find(ANSWER_MARKER)
    if at < 0:
        return None
    end = at + len(ANSWER_MARKER)
    start = 0
    for t in tokens:
        token = t.get("token", "")
        stop = start + len(token)
        if stop > end and token[max(end - start, 0) :].strip():
            own = {"token": token, "logprob": t.get("logprob", -math.inf)}
            return [*(t.get("top_logprobs") or []), own], token[: max(end - start, 0)]
        start = stop
    return None


def first_token_logprob(choice, alternatives: list, lead: str = "") -> float:
    """The log-probability of ``choice``'s first token among ``alternatives``.

    The first token is the longest alternative (past ``lead``, stripped) that the stripped
    choice begins with, the same case ahead of another case; ``-inf`` when none fits.
    """
    want = str(choice).strip()
    best = None
    for alt in alternatives:
        token = alt.get("token", "")
        if not token.startswith(lead):
            continue
        token = token[len(lead) :].strip()
        if not token or not want.casefold().startswith(token.casefold()):
            continue
        rank = (len(token), want.startswith(token), alt.get("logprob", -math.inf))
        best = max(best, rank) if best else rank
    return float(best[2]) if best else -math.inf


# --------------------------------------------------------------------------- fine-tuning
def openai_finetune(
    qa_dir,
    model: str,
    out=None,
    *,
    base_url: str | None = None,
    n_epochs: int | None = None,
    suffix: str = "rootscope",
    poll_seconds: float = 10.0,
    progress: Callable[[str], object] = print,
    api_key_env: str = "OPENAI_API_KEY",
    max_polls: int | None = None,
) -> dict:
    """Fine-tune ``model`` on a corpus folder's OpenAI export and follow the job.

    Uploads ``openai_train.jsonl`` (and ``openai_val.jsonl`` when present) to
    ``{base}/files``, creates a supervised job at ``{base}/fine_tuning/jobs`` and polls it
    every ``poll_seconds`` until it succeeds, fails or is cancelled (or ``max_polls``
    polls have passed: the job goes on running on the server). New job events are passed
    to ``progress`` and kept.

    Returns the record ``{"job_id", "status", "model", "fine_tuned_model",
    "training_file", "validation_file", "trained_tokens", "events", "base_url"}``, which
    is also written to ``out`` (JSON, replaced atomically) after every poll, so an
    interrupted run keeps the job id. A failed or cancelled job raises a RootscopeError
    with the job's error after the record is written.
    """
    qa_dir = Path(qa_dir)
    train, val = qa_dir / TRAIN_FILE, qa_dir / VAL_FILE
    if not train.is_file():
        raise RootscopeError(f"no {TRAIN_FILE}: build the corpus first (rootscope corpus build)", train)
    api = _Api(base_url, api_key_env, FINETUNE_TIMEOUT)
    training_file = _upload(api, train, progress)
    validation_file = _upload(api, val, progress) if val.is_file() else None
    job = api.json("POST", "/fine_tuning/jobs", job_request(model, training_file, validation_file, suffix, n_epochs))
    progress(f"fine-tuning job {job['id']} created ({job.get('status')})")
    record = {
        "job_id": job["id"],
        "model": model,
        "training_file": training_file,
        "validation_file": validation_file,
        "events": [],
        "base_url": api.base_url,
    }
    seen: set = set()
    polls = 0
    while True:
        record.update(
            status=job.get("status"),
            fine_tuned_model=job.get("fine_tuned_model"),
            trained_tokens=job.get("trained_tokens"),
        )
        if out is not None:
            write_json_atomic(out, record)
        if record["status"] in FINAL_STATES or (max_polls is not None and polls >= max_polls):
            break
        time.sleep(poll_seconds)
        job = api.json("GET", f"/fine_tuning/jobs/{job['id']}")
        for event in _new_events(api, job["id"], seen):
            record["events"].append(event)
            progress(f"[{event.get('level', 'info')}] {event.get('message', '')}")
        polls += 1
    if record["status"] in ("failed", "cancelled"):
        error = (job.get("error") or {}).get("message")
        raise RootscopeError(f"fine-tuning job {record['job_id']} {record['status']}" + (f": {error}" if error else ""))
    progress(
        f"fine-tuning job {record['job_id']}: {record['status']}"
        + (f", model {record['fine_tuned_model']}" if record["fine_tuned_model"] else "")
    )
    return record


def job_request(model: str, training_file: str, validation_file: str | None, suffix: str, n_epochs: int | None) -> dict:
    """The body of ``POST /fine_tuning/jobs`` for a supervised job."""
    supervised = {} if n_epochs is None else {"hyperparameters": {"n_epochs": n_epochs}}
    body = {
        "model": model,
        "training_file": training_file,
        "suffix": suffix,
        "method": {"type": "supervised", "supervised": supervised},
    }
    if validation_file:
        body["validation_file"] = validation_file
    return body


def _upload(api: _Api, path: Path, progress: Callable[[str], object]) -> str:
    data, content_type = multipart({"purpose": "fine-tune"}, "file", path.name, path.read_bytes())
    reply = api.read_json(api.open("POST", "/files", data, content_type), "/files")
    if "id" not in reply:
        raise RootscopeError(f"{api.base_url}/files: unexpected reply (no file id)", path)
    progress(f"uploaded {path.name} as {reply['id']}")
    return reply["id"]


def multipart(fields: dict, file_field: str, filename: str, content: bytes) -> tuple[bytes, str]:
    """Encode form ``fields`` and one file as multipart/form-data; return (body, Content-Type)."""
    boundary = uuid.uuid4().hex
    parts = [
        f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n{value}\r\n'.encode()
        for name, value in fields.items()
    ]
    parts.append(
        f'--{boundary}\r\nContent-Disposition: form-data; name="{file_field}"; '
        f'filename="{filename}"\r\nContent-Type: application/octet-stream\r\n\r\n'.encode()
        + content
        + b"\r\n"
    )
    parts.append(f"--{boundary}--\r\n".encode())
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


def _new_events(api: _Api, job_id: str, seen: set) -> list:
    """The job's events not in ``seen`` (ids), oldest first; adds them to ``seen``.

    The API lists events newest first, a page at a time: read pages until a seen event.
    """
    new: list = []
    after = None
    while True:
        query = {"limit": EVENTS_PAGE, **({"after": after} if after else {})}
        page = api.json("GET", f"/fine_tuning/jobs/{job_id}/events?{urllib.parse.urlencode(query)}")
        data = page.get("data") or []
        for event in data:
            if event.get("id") in seen:
                return _remember(new, seen)
            new.append({k: event.get(k) for k in ("id", "created_at", "level", "message")})
        if not data or not page.get("has_more"):
            return _remember(new, seen)
        after = data[-1].get("id")


def _remember(newest_first: list, seen: set) -> list:
    seen.update(e["id"] for e in newest_first)
    return newest_first[::-1]


def write_json_atomic(path, obj) -> None:
    """Write ``obj`` as JSON to ``path`` through a temporary file and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=2)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
