"""How many threads one k-d tree query may use in this process.

``scipy.spatial.cKDTree.query(..., workers=-1)`` starts a Python thread per core for every
query. A single scan gains from that on a large cloud; a batch already runs a process per
core, and there the threads only compete with the other workers: on the benchmark scans one
thread per query cut the CPU time of a scan by 7 % (1.58 against 1.71 s user time a scan, 16
scans, one process) at the same wall time. So pool workers (``rootscope batch``, ``evaluate skeleton
--workers``) call :func:`set_kd_workers` with the cores each of them has (:func:`worker_share`:
1 when there is a worker per core), and everything else queries with all cores.
"""

from __future__ import annotations

import os

_KD_WORKERS = -1


def cores() -> int:
    """Return the number of cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def worker_share(workers: int) -> int:
    """The k-d tree threads each of ``workers`` pool processes gets: the cores left to it."""
    return max(1, cores() // max(1, workers))


def kd_workers() -> int:
    """The ``workers`` argument of this process's k-d tree queries (-1: all cores)."""
    return _KD_WORKERS


def set_kd_workers(n: int) -> None:
    """Let this process's k-d tree queries use ``n`` threads (-1: all cores)."""
    global _KD_WORKERS
    n = int(n)
    if n == 0 or n < -1:
        raise ValueError(f"k-d tree workers must be -1 or a positive count, got {n}")
    _KD_WORKERS = n
