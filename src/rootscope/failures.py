"""How one file of many is held to a time limit, and the one line that says why it failed.

Shared by ``rootscope skeleton``, ``traits`` and ``batch``; apart from ``rootscope.batch`` so
that a command over a few files does not import the process pool's modules (40 ms).
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

from .errors import RootscopeError

__all__ = ["FileTimeout", "failure_message", "time_limit"]


class FileTimeout(Exception):
    """A file took longer than the batch's ``timeout``."""


@contextmanager
def time_limit(seconds: float | None):
    """Raise FileTimeout in the block after ``seconds`` (main thread, POSIX; else no limit)."""
    if not seconds or not hasattr(signal, "setitimer") or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum, frame):
        raise FileTimeout()

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


def failure_message(name: str, e: Exception, timeout: float | None = None) -> str:
    """The one line that reports why file ``name`` failed with ``e``: a RootscopeError's own
    message, a --timeout, out of memory, or any other exception as an internal error (a bug
    must not sink the other files; it is reported as such)."""
    if isinstance(e, RootscopeError):
        return str(e)
    if isinstance(e, FileTimeout):
        return f"{name}: gave up after {timeout:g} s (--timeout)"
    if isinstance(e, MemoryError):
        return f"{name}: out of memory"
    return f"{name}: internal error ({type(e).__name__}: {e})"
