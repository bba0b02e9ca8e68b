"""``rootscope serve``: the web app (scans, 3D skeletons, traits, the analyst) and an
OpenAI-compatible chat endpoint, on one FastAPI process.

- ``config.ServeConfig``: every setting of a server (data folder, limits, model, token).
- ``store.Store``: jobs, plants, traits and per-root tables in SQLite (WAL) under the
  data folder; the output files lie beside it.
- ``uploads``: a streaming multipart reader that writes files to disk as they arrive,
  stops at the size limit (413) and sanitises names.
- ``jobs.JobRunner``: worker threads that run the pipeline off the request thread, with
  a bounded queue (503 + Retry-After when full); a restart re-queues interrupted jobs.
- ``chat.AnalystService``: the analyst loaded on the first question, behind a bounded
  number of concurrent generations; the web chat and ``/v1/chat/completions``.
- ``app.create_app``: the routes; ``pages``: the server-rendered HTML.
"""

from .config import ServeConfig

__all__ = ["ServeConfig"]
