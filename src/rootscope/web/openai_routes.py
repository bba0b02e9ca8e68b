"""The OpenAI-compatible routes: ``GET /v1/models`` and ``POST /v1/chat/completions``.

A request's last user message is the question. Plants are named by id in two ways:

- the extra body field ``plants`` (``["p1", "p2"]``; with the ``openai`` client,
  ``extra_body={"plants": [...]}``);
- ``@p1`` mentions in the last user message (removed from the question).

With plants named, the server builds the analyst's evidence prompt for them (as the web
chat and ``rootscope chat`` do), generates, checks the answer with the verifier (once
more when it fails) and returns the answer with every reference rendered to its value
and unit; the non-streamed reply adds a ``rootscope`` object (raw answer, verdict,
reasons, citations), the last streamed chunk too. Without plants the last user message
is the model's whole prompt and the raw answer comes back (``rootscope chat --backend
openai`` sends its own evidence prompt and renders and checks the answer itself).

System messages are not passed to the model: the analyst has its own prompt format.
Errors have OpenAI's shape (``{"error": {"message", "type", "code"}}``); a full server
answers 503 with Retry-After.
"""

from __future__ import annotations

import json
import queue
import re
import threading
import time
import uuid

from fastapi import FastAPI
from fastapi.responses import JSONResponse, StreamingResponse

from ..errors import RootscopeError
from .chat import MODEL_ID, AnalystService, Busy
from .config import ServeConfig
from .store import Store

MENTION = re.compile(r"(?<![\w@])@(p\d+)\b")


def error(status: int, message: str, kind: str = "invalid_request_error", code: str | None = None, **headers):
    return JSONResponse(
        {"error": {"message": message, "type": kind, "param": None, "code": code}},
        status_code=status,
        headers={k.replace("_", "-"): v for k, v in headers.items()},
    )


def message_text(content) -> str:
    """The text of a message's content: a string, or a list of parts with ``text``."""
    if isinstance(content, str):
        return content
    if isinstance(content, list):
        return "".join(str(p.get("text", "")) for p in content if isinstance(p, dict) and p.get("type") == "text")
    return ""


def named_plants(body: dict, question: str) -> tuple:
    """Return (plant ids named by ``plants`` and @mentions, in order, no repeats; the question without mentions)."""
    given = body.get("plants") or []
    if isinstance(given, str):
        given = [given]
    ids = [str(i) for i in given] + MENTION.findall(question)
    seen: list = []
    for i in ids:
        if i not in seen:
            seen.append(i)
    # only the mentions go: a whole corpus prompt (rootscope chat --backend openai) keeps its lines
    return seen, re.sub(r"[ \t]{2,}", " ", MENTION.sub("", question)).strip() if MENTION.search(question) else question


def add_openai_routes(app: FastAPI, store: Store, analysts: AnalystService, config: ServeConfig) -> None:
    """Add /v1/models and /v1/chat/completions to ``app``."""

    def model_card() -> dict:
        return {"id": analysts.model_id, "object": "model", "created": 0, "owned_by": "rootscope"}

    @app.get("/v1/models")
    def models():
        return {"object": "list", "data": [model_card()]}

    @app.get("/v1/models/{name}")
    def model(name: str):
        if name not in (analysts.model_id, MODEL_ID):
            return error(
                404, f"The model '{name}' does not exist (served: {analysts.model_id})", code="model_not_found"
            )
        return model_card()

    @app.post("/v1/chat/completions")
    def chat_completions(body: dict):
        name = body.get("model")
        if name not in (analysts.model_id, MODEL_ID):
            return error(
                404, f"The model '{name}' does not exist (served: {analysts.model_id})", code="model_not_found"
            )
        messages = body.get("messages")
        if not isinstance(messages, list) or not messages:
            return error(400, "'messages' must be a non-empty list", code="invalid_messages")
        users = [m for m in messages if isinstance(m, dict) and m.get("role") == "user"]
        if not users:
            return error(400, "no user message", code="invalid_messages")
        question = message_text(users[-1].get("content")).strip()
        if not question:
            return error(400, "the last user message is empty", code="invalid_messages")
        ids, question = named_plants(body, question)
        plants = []
        for pid in ids:
            p = store.plant(pid)
            if p is None:
                return error(404, f"no plant {pid!r} on this server", code="plant_not_found")
            plants.append(p)
        try:
            limit = int(body.get("max_completion_tokens") or body.get("max_tokens") or config.max_new_tokens)
            temperature = float(body.get("temperature") or 0.0)
        except (TypeError, ValueError):
            return error(400, "max_tokens and temperature must be numbers")
        limit = max(1, min(limit, config.max_new_tokens))
        stop = body.get("stop")
        stop = [stop] if isinstance(stop, str) else (list(stop) if stop else None)
        try:
            slot = analysts.slot()
        except Busy:
            return error(
                503,
                "every analyst is busy; try again shortly",
                "server_busy",
                "busy",
                Retry_After=str(config.retry_after),
            )
        cid = f"chatcmpl-{uuid.uuid4().hex[:24]}"
        created = int(time.time())
        model_id = analysts.model_id

        prompt = {"text": question}  # what the model saw, for the usage counts

        def produce(on_text) -> dict:
            """Generate, pushing text to on_text; return the rootscope extras ({} without plants)."""
            if plants:
                result = analysts.ask(plants, question, on_text=on_text)
                prompt["text"] = result["prompt"]
                return {
                    "plants": [p["id"] for p in plants],
                    **{k: result[k] for k in ("raw", "verdict", "reasons", "retried", "warning", "citations", "units")},
                }
            for piece in analysts.generate(question, max_new_tokens=limit, temperature=temperature, stop=stop):
                on_text(piece)
            return {}

        if not body.get("stream"):
            pieces: list = []
            try:
                extra = produce(pieces.append)
            except RootscopeError as e:
                return error(400, str(e))
            finally:
                slot.release()
            text = "".join(pieces)
            reply = {
                "id": cid,
                "object": "chat.completion",
                "created": created,
                "model": model_id,
                "choices": [
                    {
                        "index": 0,
                        "message": {"role": "assistant", "content": text},
                        "logprobs": None,
                        "finish_reason": "stop",
                    }
                ],
                "usage": usage(analysts, prompt["text"], text),
            }
            if extra:
                reply["rootscope"] = extra
            return reply

        out: queue.Queue = queue.Queue()

        def work():
            try:
                extra = produce(lambda t: out.put(("text", t)))
                out.put(("done", extra))
            except RootscopeError as e:
                out.put(("error", str(e)))
            except Exception as e:  # noqa: BLE001 - reported in the stream, the server goes on
                out.put(("error", f"internal error ({type(e).__name__}: {e})"))
            finally:
                slot.release()

        threading.Thread(target=work, daemon=True, name="rootscope-v1").start()

        def chunk(delta: dict, finish: str | None = None, **more) -> bytes:
            c = {
                "id": cid,
                "object": "chat.completion.chunk",
                "created": created,
                "model": model_id,
                "choices": [{"index": 0, "delta": delta, "logprobs": None, "finish_reason": finish}],
                **more,
            }
            return f"data: {json.dumps(c, default=float)}\n\n".encode()

        def events():
            yield chunk({"role": "assistant", "content": ""})
            text = []
            while True:
                kind, data = out.get()
                if kind == "text":
                    text.append(data)
                    yield chunk({"content": data})
                elif kind == "error":
                    err = {"error": {"message": data, "type": "server_error", "code": None}}
                    yield f"data: {json.dumps(err)}\n\n".encode()
                    break
                else:
                    extra = {"rootscope": data} if data else {}
                    yield chunk({}, "stop", **extra)
                    if (body.get("stream_options") or {}).get("include_usage"):
                        u = usage(analysts, prompt["text"], "".join(text))
                        c = {
                            "id": cid,
                            "object": "chat.completion.chunk",
                            "created": created,
                            "model": model_id,
                            "choices": [],
                            "usage": u,
                        }
                        yield f"data: {json.dumps(c)}\n\n".encode()
                    break
            yield b"data: [DONE]\n\n"

        return StreamingResponse(events(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})


def usage(analysts: AnalystService, prompt: str, text: str) -> dict:
    p, c = analysts.count_tokens(prompt), analysts.count_tokens(text)
    return {"prompt_tokens": p, "completion_tokens": c, "total_tokens": p + c}
