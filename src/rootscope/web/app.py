"""The routes of ``rootscope serve`` (``create_app``).

Pages (HTML): ``/`` upload, jobs and the plants table; ``/plants/{id}`` one plant: 3D
view, traits, roots, downloads, chat; ``/compare?ids=p1,p2`` several plants side by side
with a chat about them.

JSON API: ``POST /api/upload`` (multipart, form field ``files``, one or many; 413 past the
limit, 503 + Retry-After when the queue is full), ``GET /api/jobs``, ``/api/jobs/{id}``,
``/api/jobs/{id}/events`` (server-sent events until the job ends), ``GET /api/plants``,
``/api/plants.csv``, ``/api/plants/{id}``, ``/api/plants/{id}/view``,
``/api/plants/{id}/files/{kind}`` (rsml, csv, ply, json, png, cloud), ``POST /api/chat``
(SSE: ``text`` events, then ``done`` with the verdict and citations), ``GET /healthz``.

OpenAI-compatible: ``GET /v1/models``, ``POST /v1/chat/completions`` (see ``openai_routes``).

With a token set, every route needs ``Authorization: Bearer TOKEN``; a browser gets a
cookie by opening any page with ``?token=TOKEN`` once.
"""

from __future__ import annotations

import csv
import hmac
import importlib.util
import io
import json
import queue
import shutil
import threading
import uuid
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response, StreamingResponse

from ..errors import RootscopeError
from . import pages
from .chat import AnalystService, Busy
from .config import ServeConfig
from .jobs import JobRunner, QueueFull
from .openai_routes import add_openai_routes
from .store import Store
from .uploads import BadUpload, TooLarge, receive_files

STATIC = Path(__file__).resolve().parent / "static"
TOKEN_COOKIE = "rootscope_token"
#: a job's downloads: kind -> (file suffix, media type)
DOWNLOADS = {
    "rsml": (".rsml", "application/xml"),
    "csv": (".roots.csv", "text/csv"),
    "ply": (".skeleton.ply", "application/octet-stream"),
    "json": (".traits.json", "application/json"),
    "png": (".png", "image/png"),
}
#: the columns of the plants table and its CSV export
PLANT_COLUMNS = [
    "root_count",
    "total_length",
    "longest_root_length",
    "depth",
    "max_depth",
    "width",
    "mean_branching_angle_deg",
    "root_density",
    "mean_radius",
    "convex_hull_volume",
]


def plotly_js() -> Path | None:
    """Return plotly.min.js from the plotly wheel (served as /static/plotly.min.js), or None."""
    spec = importlib.util.find_spec("plotly")  # found, not imported: plotly itself is not needed
    if spec is None or not spec.submodule_search_locations:
        return None
    p = Path(list(spec.submodule_search_locations)[0]) / "package_data" / "plotly.min.js"
    return p if p.is_file() else None


def sse(event: str, data) -> bytes:
    """One server-sent event."""
    return f"event: {event}\ndata: {json.dumps(data, default=float)}\n\n".encode()


def busy(message: str, retry_after: int, openai: bool = False) -> JSONResponse:
    body = {"error": {"message": message, "type": "server_busy", "code": 503}} if openai else {"detail": message}
    return JSONResponse(body, status_code=503, headers={"Retry-After": str(retry_after)})


class TokenGuard:
    """ASGI middleware: with a token, a request needs it as a bearer header, a cookie or ``?token=``."""

    def __init__(self, app, token: str | None):
        self.app = app
        self.token = token

    def _given(self, scope) -> tuple:
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        auth = headers.get("authorization", "")
        if auth.lower().startswith("bearer "):
            return auth[7:].strip(), False
        for part in headers.get("cookie", "").split(";"):
            name, _, value = part.strip().partition("=")
            if name == TOKEN_COOKIE:
                return value, False
        from urllib.parse import parse_qs

        q = parse_qs(scope.get("query_string", b"").decode("latin-1")).get("token")
        return (q[0], True) if q else (None, False)

    async def __call__(self, scope, receive, send):
        if self.token is None or scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        given, from_query = self._given(scope)
        if given is None or not hmac.compare_digest(given.encode(), self.token.encode()):
            openai = scope.get("path", "").startswith("/v1/")
            body = (
                {
                    "error": {
                        "message": "a valid bearer token is needed",
                        "type": "invalid_request_error",
                        "code": "invalid_api_key",
                    }
                }
                if openai
                else {"detail": "a valid bearer token is needed (Authorization: Bearer TOKEN)"}
            )
            resp = JSONResponse(body, status_code=401, headers={"WWW-Authenticate": "Bearer"})
            return await resp(scope, receive, send)
        if not from_query:
            return await self.app(scope, receive, send)

        async def send_with_cookie(message):
            if message["type"] == "http.response.start":
                cookie = f"{TOKEN_COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict"
                message["headers"] = [*message.get("headers", []), (b"set-cookie", cookie.encode())]
            await send(message)

        return await self.app(scope, receive, send_with_cookie)


def create_app(config: ServeConfig | None = None, *, start_workers: bool = True) -> FastAPI:
    """Return the app of a server: store, job runner, analyst and routes (see the module notes).

    ``start_workers`` False leaves the jobs queued (the tests start ``app.state.runner`` themselves).
    """
    config = config or ServeConfig()
    store = Store(config.data_dir)
    runner = JobRunner(store, workers=config.workers, max_queue=config.max_queue)
    analysts = AnalystService(
        config.model, config.max_generations, config.max_waiting, config.wait_seconds, config.torch_threads
    )

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if start_workers:
            runner.start()
        yield
        runner.stop()

    app = FastAPI(title="rootscope", lifespan=lifespan, docs_url="/api/docs", redoc_url=None)
    app.state.config, app.state.store, app.state.runner, app.state.analysts = config, store, runner, analysts
    app.add_middleware(TokenGuard, token=config.token)

    def plant_or_404(pid: str) -> dict:
        p = store.plant(pid)
        if p is None:
            raise HTTPException(404, f"no plant {pid!r}")
        return p

    def plants_named(ids: list) -> list:
        plants = []
        for pid in ids:
            p = store.plant(pid)
            if p is None:
                raise HTTPException(404, f"no plant {pid!r}")
            plants.append(p)
        return plants

    # ------------------------------------------------------------------ pages

    @app.get("/", response_class=HTMLResponse)
    def index():
        return pages.index(store.jobs(), store.plants(), PLANT_COLUMNS)

    @app.get("/plants/{pid}", response_class=HTMLResponse)
    def plant_page(pid: str):
        p = plant_or_404(pid)
        return pages.plant(p, store.trait_rows(pid), store.roots(pid), available_downloads(p))

    @app.get("/compare", response_class=HTMLResponse)
    def compare_page(ids: str = ""):
        chosen = [i for i in ids.split(",") if i.strip()]
        if not chosen:
            raise HTTPException(400, "name the plants to compare: /compare?ids=p1,p2")
        plants = plants_named([i.strip() for i in chosen])
        return pages.compare(plants, {p["id"]: store.trait_rows(p["id"]) for p in plants})

    @app.get("/static/{name}")
    def static(name: str):
        if name == "plotly.min.js":
            path = plotly_js()
            if path is None:
                raise HTTPException(404, "plotly is not installed (pip install 'rootscope[web]')")
            return FileResponse(path, media_type="text/javascript", headers={"Cache-Control": "max-age=86400"})
        path = STATIC / name
        if name not in {p.name for p in STATIC.iterdir()}:
            raise HTTPException(404, f"no static file {name!r}")
        media = {".js": "text/javascript", ".css": "text/css"}.get(path.suffix, "application/octet-stream")
        return FileResponse(path, media_type=media)

    @app.get("/healthz")
    def healthz():
        return {
            "ok": True,
            "queued": runner.waiting,
            "generations": analysts.active,
            "model": analysts.model_id,
            "model_loaded": analysts.loaded,
        }

    # ------------------------------------------------------------------ uploads and jobs

    @app.post("/api/upload")
    async def upload(request: Request):
        if not runner.admit(1):
            return busy(f"the job queue is full ({config.max_queue} waiting); try again later", config.retry_after)
        incoming = config.data_dir / "uploads" / f".incoming-{uuid.uuid4().hex[:12]}"
        try:
            files = await receive_files(dict(request.headers), request.stream(), incoming, config.max_upload)
        except TooLarge:
            shutil.rmtree(incoming, ignore_errors=True)
            mb = config.max_upload / 2**20
            return JSONResponse({"detail": f"the upload is larger than the limit ({mb:g} MB)"}, status_code=413)
        except BadUpload as e:
            shutil.rmtree(incoming, ignore_errors=True)
            return JSONResponse({"detail": str(e)}, status_code=400)
        accepted, refused = [], []
        for original, name, path in files:
            jid = store.add_job(name)
            folder = config.data_dir / "uploads" / jid
            folder.mkdir(parents=True, exist_ok=True)
            path.replace(folder / name)
            store.set_upload(jid, str((folder / name).relative_to(config.data_dir)))
            try:
                runner.submit(jid)
                accepted.append({"job": jid, "filename": name, "uploaded_as": original})
            except QueueFull:
                store.delete_job(jid)
                shutil.rmtree(folder, ignore_errors=True)
                refused.append(name)
        shutil.rmtree(incoming, ignore_errors=True)
        body: dict = {"jobs": accepted, "refused": refused}
        if refused:
            body["detail"] = f"the job queue is full: {len(refused)} file(s) refused; try them again later"
            return JSONResponse(body, status_code=503, headers={"Retry-After": str(config.retry_after)})
        return JSONResponse(body, status_code=202)

    @app.get("/api/jobs")
    def jobs():
        return store.jobs()

    @app.get("/api/jobs/{jid}")
    def job(jid: str):
        j = store.job(jid)
        if j is None:
            raise HTTPException(404, f"no job {jid!r}")
        return j

    @app.get("/api/jobs/{jid}/events")
    def job_events(jid: str):
        if store.job(jid) is None:
            raise HTTPException(404, f"no job {jid!r}")

        def events():
            last = None
            stop = threading.Event()
            while True:
                j = store.job(jid)
                if j is None:
                    return
                now = {k: j[k] for k in ("status", "stage", "progress", "error", "warnings", "plants")}
                if now != last:
                    yield sse("progress", {"job": jid, **now})
                    last = now
                if j["status"] in ("done", "failed"):
                    yield sse("end", {"job": jid, **now})
                    return
                stop.wait(0.2)

        return StreamingResponse(events(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})

    # ------------------------------------------------------------------ plants

    def available_downloads(p: dict) -> dict:
        out = {}
        for kind, (suffix, _) in DOWNLOADS.items():
            if (Path(p["out_dir"]) / f"{p['stem']}{suffix}").is_file():
                out[kind] = f"{p['stem']}{suffix}"
        job = store.job(p["job_id"])
        if p["kind"] == "scan" and job is not None and (config.data_dir / job["upload"]).is_file():
            out["cloud"] = job["filename"]
        return out

    def plant_json(p: dict) -> dict:
        return {
            "id": p["id"],
            "name": p["name"],
            "job": p["job_id"],
            "kind": p["kind"],
            "units": p["units"],
            "traits": {name: {"value": v, "unit": u} for name, v, u in store.trait_rows(p["id"])},
            "record": p["record"],
            "downloads": {k: f"/api/plants/{p['id']}/files/{k}" for k in available_downloads(p)},
        }

    @app.get("/api/plants")
    def plants():
        return [plant_json(p) for p in store.plants()]

    @app.get("/api/plants.csv")
    def plants_csv():
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["id", "name", "file", *PLANT_COLUMNS, "units"])
        for p in store.plants():
            t = p["traits"]
            job = store.job(p["job_id"])
            w.writerow(
                [p["id"], p["name"], job["filename"] if job else "", *[t.get(c, "") for c in PLANT_COLUMNS], p["units"]]
            )
        return Response(
            buf.getvalue(),
            media_type="text/csv",
            headers={"Content-Disposition": 'attachment; filename="rootscope_plants.csv"'},
        )

    @app.get("/api/plants/{pid}")
    def plant(pid: str):
        p = plant_or_404(pid)
        return {**plant_json(p), "roots": store.roots(pid)}

    @app.get("/api/plants/{pid}/view")
    def plant_view(pid: str):
        p = plant_or_404(pid)
        path = Path(p["out_dir"]) / f"{p['stem']}.view.json"
        if not path.is_file():
            raise HTTPException(404, f"no 3D view for {pid}")
        return FileResponse(path, media_type="application/json")

    @app.get("/api/plants/{pid}/files/{kind}")
    def plant_file(pid: str, kind: str):
        p = plant_or_404(pid)
        names = available_downloads(p)
        if kind not in names:
            raise HTTPException(404, f"no {kind!r} file for {pid} (there are: {', '.join(names) or 'none'})")
        if kind == "cloud":
            job = store.job(p["job_id"])
            assert job is not None
            return FileResponse(
                config.data_dir / job["upload"], filename=names[kind], media_type="application/octet-stream"
            )
        return FileResponse(Path(p["out_dir"]) / names[kind], filename=names[kind], media_type=DOWNLOADS[kind][1])

    # ------------------------------------------------------------------ chat

    @app.post("/api/chat")
    def chat(body: dict):
        question = str(body.get("question") or "").strip()
        ids = body.get("plants") or []
        if not question:
            raise HTTPException(400, "no question")
        if not isinstance(ids, list) or not ids:
            raise HTTPException(400, 'name the plants: {"plants": ["p1"], "question": "..."}')
        chosen = plants_named([str(i) for i in ids])
        try:
            slot = analysts.slot()
        except Busy:
            return busy("every analyst is busy; try again shortly", config.retry_after)
        pieces: queue.Queue = queue.Queue()

        def work():
            try:
                result = analysts.ask(chosen, question, on_text=lambda t: pieces.put(("text", t)))
                pieces.put(("done", result))
            except RootscopeError as e:
                pieces.put(("error", {"message": str(e)}))
            except Exception as e:  # noqa: BLE001 - shown to the user, the server goes on
                pieces.put(("error", {"message": f"internal error ({type(e).__name__}: {e})"}))
            finally:
                slot.release()

        threading.Thread(target=work, daemon=True, name="rootscope-chat").start()

        def events():
            yield sse(
                "start",
                {"plants": [p["id"] for p in chosen], "model": analysts.model_id, "loading": not analysts.loaded},
            )
            while True:
                kind, data = pieces.get()
                yield sse(kind, {"text": data} if kind == "text" else data)
                if kind != "text":
                    return

        return StreamingResponse(events(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})

    add_openai_routes(app, store, analysts, config)
    return app
