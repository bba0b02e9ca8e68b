"""The settings of a ``rootscope serve`` process, in one dataclass."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

#: the largest upload request (one or many files together), in bytes
DEFAULT_MAX_UPLOAD = 500 * 2**20


@dataclass
class ServeConfig:
    """Settings of a server.

    Parameters
    ----------
    data_dir : Path
        Where the SQLite store (``rootscope.sqlite``), the uploads and the outputs live.
    token : str or None
        When set, every route needs ``Authorization: Bearer TOKEN`` (or the cookie the
        pages set after ``/?token=TOKEN``).
    model : str or None
        The analyst's model directory; None: the shipped default analyst. Loaded on the
        first question, not at start.
    max_upload : int
        The most bytes one upload request may carry; beyond it 413, decided while the
        body streams in (default 500 MB).
    workers : int
        Pipeline worker threads (default 1: a scan uses the cores it is given).
    max_queue : int
        Jobs waiting to run before an upload is refused with 503 (default 64).
    max_generations : int
        Answers generated at the same time (default 2).
    max_waiting : int
        Chat requests that wait for a free generation before 503 (default 8).
    wait_seconds : float
        How long such a request waits before 503 (default 60).
    retry_after : int
        The Retry-After seconds of a 503 (default 5).
    max_new_tokens : int
        The most tokens of an OpenAI-route answer (the request's max_tokens, capped; default 512).
    torch_threads : int or None
        torch threads of a generation; None: the cores shared among ``max_generations``
        (at least 1), so that concurrent answers do not spin against each other.
    """

    data_dir: Path = Path("rootscope-data")
    token: str | None = None
    model: str | None = None
    max_upload: int = DEFAULT_MAX_UPLOAD
    workers: int = 1
    max_queue: int = 64
    max_generations: int = 2
    max_waiting: int = 8
    wait_seconds: float = 60.0
    retry_after: int = 5
    max_new_tokens: int = 512
    torch_threads: int | None = None

    def __post_init__(self):
        self.data_dir = Path(self.data_dir)
