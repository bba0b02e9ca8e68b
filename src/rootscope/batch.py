"""Many files at once: a process pool over files; one bad file never stops the batch.

Each file gives one row of traits (an RSML file one row per ``<plant>``). A file that
fails becomes a (file, message) failure; its warnings (units, plausibility) come back
with its rows. Ctrl-C stops the batch: the workers ignore SIGINT (no tracebacks), are
stopped, and the result keeps the rows that finished and lists the files that did not.
``timeout`` gives up on a file that takes longer, so no single file can hang a batch.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from .api import traits
from .errors import RootscopeError, collected_warnings, warn
from .io import read_rsml_plants
from .skeleton.config import SkeletonConfig
from .skeleton.traits import compute_traits


@dataclass
class BatchResult:
    """Rows of the files that worked (input order), (file, message) for those that did not,
    (file, message) warnings, and, after Ctrl-C, the files that were not finished."""

    rows: list = field(default_factory=list)
    failures: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    unfinished: list = field(default_factory=list)
    interrupted: bool = False


def traits_rows(path: str, units: str | None, config: SkeletonConfig | None) -> list:
    """Return the traits CSV rows of one scan (one row) or RSML file (one row per plant;
    with several plants each row names its ``plant``)."""
    if Path(str(path)).suffix.lower() == ".rsml":
        trees = read_rsml_plants(path)
        rows = []
        for k, tree in enumerate(trees):
            label = tree.metadata.get("plant_label") or tree.metadata.get("plant_id") or str(k + 1)
            if not len(tree):
                warn(f"plant {label!r} has no roots with points; it gets no row", path)
                continue
            if units:
                tree.units = units
            row = {"file": str(path)}
            if len(trees) > 1:
                row["plant"] = label
            rows.append({**row, **compute_traits(tree).row()})
        return rows
    t = traits(path, units=units, config=config)
    return [{"file": str(path), **t.row()}]


def traits_row(path: str, units: str | None, config: SkeletonConfig | None) -> dict:
    """Return the traits CSV row of one scan or single-plant RSML file (the first plant's)."""
    return traits_rows(path, units, config)[0]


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


def _safe_rows(path, units, config, timeout=None):
    """Return (path, rows or None, error or None, warnings) for one file; never raises but
    for KeyboardInterrupt."""
    with collected_warnings() as found:
        try:
            with time_limit(timeout):
                rows, err = traits_rows(path, units, config), None
        except RootscopeError as e:
            rows, err = None, str(e)
        except FileTimeout:
            rows, err = None, f"{path}: gave up after {timeout:g} s (--timeout)"
        except MemoryError:
            rows, err = None, f"{path}: out of memory"
        except KeyboardInterrupt:
            raise
        except Exception as e:  # a bug must not sink the other files; report it as such
            rows, err = None, f"{path}: internal error ({type(e).__name__}: {e})"
    return path, rows, err, list(found)


def _worker_init() -> None:
    # Ctrl-C goes to the whole process group: the parent handles it, the workers must not
    # (each would print a KeyboardInterrupt traceback)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def default_workers() -> int:
    """Return the number of worker processes to use: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _stop(ex: ProcessPoolExecutor) -> None:
    """Stop a pool's workers now (a running skeletonization cannot be cancelled otherwise)."""
    for proc in list((getattr(ex, "_processes", None) or {}).values()):
        try:
            proc.terminate()
        except Exception:  # noqa: BLE001 - already gone
            pass


def batch_traits(
    paths,
    units: str | None = None,
    config: SkeletonConfig | None = None,
    workers: int | None = None,
    progress: Callable[[str, bool], None] | None = None,
    timeout: float | None = None,
) -> BatchResult:
    """Return the traits rows of many files, computed in parallel, failures listed apart.

    ``progress(path, ok)`` is called once per finished file (the CLI draws its bar with it).
    ``timeout`` (seconds) gives up on a file that takes longer. On KeyboardInterrupt the
    result has ``interrupted`` set and the files not finished in ``unfinished``.
    """
    paths = [str(p) for p in paths]
    if workers is not None and workers < 1:
        raise RootscopeError(f"--workers must be at least 1, got {workers}")
    workers = min(workers or default_workers(), len(paths)) or 1
    done: dict = {}
    res = BatchResult()

    def finish(p, rows, err, found):
        done[p] = (rows, err, found)
        if progress:
            progress(p, err is None)

    try:
        if workers == 1:
            for p in paths:
                finish(*_safe_rows(p, units, config, timeout))
        else:
            ex = ProcessPoolExecutor(max_workers=workers, initializer=_worker_init)
            futs: dict = {}
            try:
                futs = {ex.submit(_safe_rows, p, units, config, timeout): p for p in paths}
                for f in as_completed(futs):
                    try:
                        finish(*f.result())
                    except BrokenProcessPool:
                        finish(futs[f], None, f"{futs[f]}: the worker process died (out of memory?)", [])
            except KeyboardInterrupt:
                for f in futs:
                    f.cancel()
                _stop(ex)
                raise
            finally:
                ex.shutdown(wait=True, cancel_futures=True)
    except KeyboardInterrupt:
        res.interrupted = True
    for p in paths:
        if p not in done:
            res.unfinished.append(p)
            continue
        rows, err, found = done[p]
        res.warnings += [(p, w) for w in found]
        if err is None:
            res.rows += rows
        else:
            res.failures.append((p, err))
    return res
