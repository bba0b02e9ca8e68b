"""Many scans at once: a process pool over files; one bad file never stops the batch."""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

from .api import traits
from .errors import RootscopeError
from .skeleton.config import SkeletonConfig


@dataclass
class BatchResult:
    """Rows of the files that worked (input order) and (file, message) for those that did not."""

    rows: list = field(default_factory=list)
    failures: list = field(default_factory=list)


def traits_row(path: str, units: str | None, config: SkeletonConfig | None) -> dict:
    """Return the traits CSV row of one scan or RSML file."""
    t = traits(path, units=units, config=config)
    return {"file": str(path), **t.row()}


def _safe_row(path, units, config):
    try:
        return path, traits_row(path, units, config), None
    except RootscopeError as e:
        return path, None, str(e)
    except MemoryError:
        return path, None, f"{path}: out of memory"
    except Exception as e:  # a bug must not sink the other files; report it as such
        return path, None, f"{path}: internal error ({type(e).__name__}: {e})"


def default_workers() -> int:
    """Return the number of worker processes to use: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def batch_traits(
    paths,
    units: str | None = None,
    config: SkeletonConfig | None = None,
    workers: int | None = None,
    progress: Callable[[str, bool], None] | None = None,
) -> BatchResult:
    """Return the traits rows of many files, computed in parallel, failures listed apart.

    ``progress(path, ok)`` is called once per finished file (the CLI draws its bar with it).
    """
    paths = [str(p) for p in paths]
    workers = min(workers or default_workers(), len(paths)) or 1
    done: dict = {}
    if workers == 1:
        for p in paths:
            done[p] = _safe_row(p, units, config)
            if progress:
                progress(p, done[p][2] is None)
    else:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            futs = [ex.submit(_safe_row, p, units, config) for p in paths]
            for f in as_completed(futs):
                p, row, err = f.result()
                done[p] = (p, row, err)
                if progress:
                    progress(p, err is None)
    res = BatchResult()
    for p in paths:
        _, row, err = done[p]
        if err is None:
            res.rows.append(row)
        else:
            res.failures.append((p, err))
    return res
