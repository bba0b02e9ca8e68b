"""Many files at once: a process pool over files; one bad file never stops the batch.

Two entry points. ``batch_traits`` (behind ``rootscope traits``) returns the rows of a
list of files in memory. ``run`` (behind ``rootscope batch``) is what a facility leaves
running over thousands of scans: each finished scan is committed to an append-only,
fsync'd journal in the output folder, so a rerun skips what is done and a kill -9 loses
only the scans in flight; the tables (traits.parquet/.csv, roots.parquet, failures.csv)
are rebuilt from the journal at the end of every run. The scans run on a local process
pool or on a Dask cluster, with the same results.

Each file gives one row of traits (an RSML file one row per ``<plant>``). A file that
fails becomes a (file, message) failure; its warnings (units, plausibility) come back
with its rows. Ctrl-C stops the batch: the workers ignore SIGINT (no tracebacks), are
stopped, and the result keeps the rows that finished and lists the files that did not.
``timeout`` gives up on a file that takes longer, so no single file can hang a batch.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from .api import skeletonize, traits
from .errors import RootscopeError, collected_warnings, shown, warn
from .failures import failure_message, time_limit
from .inputs import dedupe, expand_inputs, output_stems
from .io import atomic_open, read_rsml_plants
from .io.writers import lock_path, make_output_dir, output_lock, write_table_csv
from .outputs import write_skeleton_outputs
from .skeleton.config import SkeletonConfig
from .skeleton.threads import cores, set_kd_workers, worker_share
from .skeleton.traits import TRAIT_COLUMNS, compute_traits, per_root_table
from .version import __version__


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


def _safe_rows(path, units, config, timeout=None):
    """Return (path, rows or None, error or None, warnings) for one file; never raises but
    for KeyboardInterrupt."""
    with collected_warnings() as found:
        try:
            with time_limit(timeout):
                rows, err = traits_rows(path, units, config), None
        except Exception as e:  # noqa: BLE001 - every failure becomes the file's message
            rows, err = None, failure_message(path, e, timeout)
    return path, rows, err, list(found)


def _worker_init(kd_threads: int = 1) -> None:
    # Ctrl-C goes to the whole process group: the parent handles it, the workers must not
    # (each would print a KeyboardInterrupt traceback)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent()
    # the pool already runs a worker per core: threads inside a scan only compete with it
    set_kd_workers(kd_threads)


def _exit_with_parent(poll: float = 0.5) -> None:
    """Make this worker exit when its parent dies (a kill -9): nobody is left to take its
    result, and a forked worker waits on the pool's queue forever (it holds the queue's
    other end itself), with its memory. Measured before this: both workers of a killed
    ``rootscope batch`` were still there an hour later."""
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(poll)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="rootscope-parent-watch", daemon=True).start()


def default_workers() -> int:
    """Return the number of worker processes to use: the cores this process may run on."""
    return cores()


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
            ex = ProcessPoolExecutor(max_workers=workers, initializer=_worker_init, initargs=(worker_share(workers),))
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


# --------------------------------------------------------------------------- resumable batch (rootscope batch)

#: the batch's own state inside the output folder: the journal and the settings it was made with
STATE_DIR = ".rootscope-batch"
JOURNAL_NAME = "journal.jsonl"
SETTINGS_NAME = "settings.json"
#: the tables every run (re)writes from the journal
TABLES = {
    "traits_parquet": "traits.parquet",
    "traits_csv": "traits.csv",
    "roots_parquet": "roots.parquet",
    "failures_csv": "failures.csv",
}
#: folder of the per-scan outputs (``outputs=True``)
SCANS_DIR = "scans"
#: columns a manifest's metadata may not take (the batch's own)
_RESERVED = {"scan_id", "file", *TRAIT_COLUMNS, "width", "mean_radius", "convex_hull_volume"}


@dataclass(frozen=True)
class ScanInput:
    """One scan of a batch: its path and the metadata its manifest row gave (may be empty)."""

    path: str
    meta: dict = field(default_factory=dict)


@dataclass
class BatchSummary:
    """What ``run`` did: counts, the tables it wrote, and the throughput of this run.

    ``computed`` scans ran now (``ok`` of them gave rows, the rest failed), ``skipped``
    were already in the journal; ``rows`` and ``failures`` count the whole table, earlier
    runs included. ``unfinished`` lists the scans an interrupt left for the next run.
    """

    out: Path
    total: int
    computed: int = 0
    ok: int = 0
    skipped: int = 0
    rows: int = 0
    failures: int = 0
    unfinished: list = field(default_factory=list)
    interrupted: bool = False
    seconds: float = 0.0
    tables: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    warnings: list = field(default_factory=list)

    @property
    def scans_per_hour(self) -> float:
        """Scans computed per hour of this run's wall time (0 when none ran)."""
        return 3600.0 * self.computed / self.seconds if self.computed and self.seconds > 0 else 0.0


def _is_manifest(path: Path) -> bool:
    """True for a CSV whose header names a ``path`` (or ``scan``, rootscope simulate's) column."""
    if path.suffix.lower() != ".csv" or not path.is_file():
        return False
    try:
        with open(path, encoding="utf-8-sig", errors="replace", newline="") as f:
            header = next(csv.reader(f), [])
    except OSError:
        return False
    names = [h.strip() for h in header]
    return "path" in names or "scan" in names


def read_scan_manifest(path) -> list:
    """Return the ScanInputs of a manifest CSV: the ``path`` column (else ``scan``, as in a
    ``rootscope simulate`` manifest), relative to the manifest's folder unless absolute;
    every other column is metadata, carried into the batch's rows."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            reader = csv.DictReader(f)
            header = [h.strip() for h in (reader.fieldnames or [])]
            rows = [{(k or "").strip(): (v or "").strip() for k, v in r.items()} for r in reader]
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise RootscopeError(f"cannot read the manifest ({e})", path) from None
    col = "path" if "path" in header else "scan"
    clash = sorted((set(header) - {col}) & _RESERVED)
    if clash:
        raise RootscopeError(
            f"manifest column(s) {', '.join(clash)} would clash with the result columns; rename them", path
        )
    out = []
    for line, r in enumerate(rows, start=2):
        p = r.get(col, "")
        if not p:
            raise RootscopeError(f"line {line}: empty {col!r} cell", path)
        full = Path(p) if Path(p).is_absolute() else path.parent / p
        out.append(ScanInput(str(full), {k: r.get(k, "") for k in header if k != col}))
    if not out:
        raise RootscopeError("the manifest lists no scans", path)
    return out


def collect_inputs(items) -> tuple:
    """Return (the ScanInputs of files, folders and manifest CSVs, notes).

    A folder gives its point clouds, recursively (as for ``rootscope skeleton``); a CSV with
    a ``path`` column is a manifest. The same file given twice is run once.
    """
    scans: list = []
    for item in items:
        p = Path(item)
        if _is_manifest(p):
            scans += read_scan_manifest(p)
        else:
            scans += [ScanInput(f) for f in expand_inputs([item])]
    return dedupe(scans, path=lambda s: s.path, key=_key)


def _key(path: str) -> str:
    return os.path.realpath(path)


def _fingerprint(path: str) -> list:
    """[size, mtime in ns] of a file ([None, None] when it cannot be read): a journal entry
    counts only while its file is unchanged."""
    try:
        st = os.stat(path)
    except OSError:
        return [None, None]
    return [st.st_size, st.st_mtime_ns]


def _plain(value):
    """A numpy scalar as the Python number it holds (JSON and Parquet take those)."""
    item = getattr(value, "item", None)
    return item() if item is not None and not isinstance(value, (str, bytes)) else value


def scan_record(path: str, units, config, timeout=None, outputs: dict | None = None) -> dict:
    """Return one scan's result as plain data: ``row`` (the traits row ``rootscope traits``
    writes), ``roots`` (the per-root table, column-wise), ``warnings``, or ``error``.

    ``outputs`` = {"dir", "stem", "png"} also writes the scan's ``rootscope skeleton`` files.
    Never raises but for KeyboardInterrupt: this runs in pool and Dask workers.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    row, roots, err = None, None, None
    with collected_warnings() as found:
        try:
            with time_limit(timeout):
                sk = skeletonize(path, config, units=units)
            row = {"file": str(path), **{k: _plain(v) for k, v in sk.traits.row().items()}}
            table = per_root_table(sk.tree)
            roots = {k: [_plain(r[k]) for r in table] for k in (table[0] if table else {})}
            if outputs:
                write_skeleton_outputs(sk, outputs["dir"], outputs["stem"], png=outputs.get("png", False))
        except Exception as e:  # noqa: BLE001 - every failure becomes the scan's message
            err = failure_message(shown(path), e, timeout)
    return {
        "ok": err is None,
        "row": row if err is None else None,
        "roots": roots if err is None else None,
        "error": err,
        "warnings": list(found),
        "seconds": round(time.perf_counter() - t0, 4),
        "cpu_seconds": round(time.process_time() - c0, 4),  # all the worker's threads
    }


class Journal:
    """The batch's append-only record: one JSON line per finished scan, fsync'd as it is
    written, so what is in it survives a kill -9 or a power cut. A line torn by a kill is
    cut off when the journal is next opened; a later line for the same file wins."""

    def __init__(self, path):
        self.path = Path(path)
        self._fd: int | None = None

    def read(self) -> dict:
        """Return {file key: its last record}, after cutting off a torn last line."""
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return {}
        end = data.rfind(b"\n") + 1
        if end < len(data):  # killed mid-write: that scan was in flight, not committed
            with open(self.path, "r+b") as f:
                f.truncate(end)
                os.fsync(f.fileno())
        out: dict = {}
        for line in data[:end].splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            if isinstance(rec, dict) and "key" in rec:
                out[rec["key"]] = rec
        return out

    def append(self, rec: dict) -> None:
        """Write one record as one line and fsync it."""
        if self._fd is None:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        os.write(self._fd, (json.dumps(rec, separators=(",", ":")) + "\n").encode("utf-8"))
        os.fsync(self._fd)

    def reset(self) -> None:
        """Forget every record (``force``)."""
        self.close()
        with open(self.path, "wb") as f:
            os.fsync(f.fileno())

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _settings(units, config: SkeletonConfig) -> dict:
    return {"units": units, "config": config.to_dict(), "rootscope_version": __version__}


def _check_settings(state: Path, settings: dict, force: bool) -> bool:
    """Return True when the journal must be reset: ``force``, or no settings recorded yet.
    RootscopeError when the folder holds results made with other settings."""
    path = state / SETTINGS_NAME
    if path.is_file() and not force:
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = None
        if old == json.loads(json.dumps(settings)):
            return False
        if old is not None:
            diff = _settings_diff(old, json.loads(json.dumps(settings)))
            raise RootscopeError(
                f"holds results made with other settings ({diff}); give --force to recompute them all "
                "with these, or another --out",
                path.parent.parent,
            )
    with atomic_open(path) as f:
        json.dump(settings, f, indent=1, sort_keys=True)
    return True


def _settings_diff(old, new, prefix: str = "") -> str:
    if isinstance(old, dict) and isinstance(new, dict):
        parts = [_settings_diff(old.get(k), new.get(k), f"{prefix}{k}.") for k in sorted(set(old) | set(new))]
        return ", ".join(p for p in parts if p)
    return "" if old == new else f"{prefix.rstrip('.')} {old!r} -> {new!r}"


def _worker_count(executor, workers: int | None) -> int:
    if workers is not None and workers < 1:
        raise RootscopeError(f"--workers must be at least 1, got {workers}")
    return workers or default_workers()


# What the workers of ``--dask local`` run with. A worker's event loop samples the task's
# stack every 10 ms for the dashboard's profile and checks its own tick every 20 ms; both
# take the GIL from the scan. Measured on 18 benchmark scans, 2 workers: the worker's other
# threads used 0.08-0.10 s of CPU a scan with Dask's defaults and 0.02 s with these.
# Workers of a cluster started elsewhere (``--dask ADDRESS``) keep their own settings; the
# README shows the environment variables that set the same there.
DASK_WORKER_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s"}


def _dask_client(executor, workers: int):
    """Return (a distributed.Client for ``executor``, the cluster this call started or None)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise RootscopeError("the Dask executor needs dask[distributed]: pip install 'rootscope[dask]'") from None
    if not isinstance(executor, str):
        return executor, None
    if executor == "dask":
        import logging

        import dask

        with dask.config.set(DASK_WORKER_CONFIG):  # the nannies hand it to their workers
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # a free port: no clash with another cluster on 8787
                silence_logs=logging.ERROR,
            )
        return Client(cluster), cluster
    try:
        return Client(executor, timeout="30s"), None
    except OSError as e:
        raise RootscopeError(f"cannot reach the Dask scheduler at {executor} ({e})") from None


def _on_dask_worker(fn: Callable, *args):
    """Run one task on a Dask worker, with the worker's allocator set for large arrays and
    one k-d tree thread per task (a Dask worker runs a task per thread it has)."""
    _malloc_for_arrays()
    set_kd_workers(1)
    return fn(*args)


_MALLOC_SET = False


def _malloc_for_arrays() -> None:
    """Undo, in this process, what Dask's nannies set for their workers by default:
    ``MALLOC_TRIM_THRESHOLD_=65536`` (``distributed.nanny.pre-spawn-environ``) also turns
    off glibc's adaptive mmap threshold, so every temporary array over 128 KB is mapped
    and unmapped again, page by page. Measured on benchmark scans (user / system CPU per
    scan, page faults): without it 1.99 / 0.06 s, 1,169 faults; with it 1.86 / 0.58 s,
    322,602 faults. This sets the thresholds the adaptive rule ends at for arrays (32 MB
    to map, twice that to trim) where that variable is set; nothing elsewhere."""
    global _MALLOC_SET
    if _MALLOC_SET or "MALLOC_TRIM_THRESHOLD_" not in os.environ or os.uname().sysname != "Linux":
        return
    _MALLOC_SET = True
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's malloc.h
        libc.mallopt(m_mmap_threshold, 32 << 20)
        libc.mallopt(m_trim_threshold, 64 << 20)
    except (OSError, AttributeError):  # not glibc: leave the allocator as it is
        pass


def _is_dask(executor) -> bool:
    if isinstance(executor, str):
        return executor != "pool"
    return type(executor).__module__.startswith("distributed")


def _results(tasks: list, executor, workers: int, fn: Callable = scan_record, lock=None):
    """Yield (task, record) for each (path, args...) task as it finishes, with at most a few
    tasks per worker in flight (so a batch of 100,000 holds a few records, not all).

    ``executor``: "pool" (a local process pool of ``workers``), "dask" (a Dask LocalCluster
    of ``workers`` processes), a Dask scheduler address, a distributed.Client, or any
    concurrent.futures.Executor.
    """
    if not tasks:
        return
    if executor == "pool" and workers == 1:
        for t in tasks:
            yield t, fn(*t)
        return
    cluster = client = own_pool = None
    if _is_dask(executor):
        from distributed import wait as dask_wait

        client, cluster = _dask_client(executor, workers)
        slots = max(1, sum(client.nthreads().values()) or workers)

        def submit(t):
            return client.submit(_on_dask_worker, fn, *t, pure=False)

        def first_done(pending):
            return dask_wait(pending, return_when="FIRST_COMPLETED").done
    else:
        if executor == "pool":
            own_pool = _process_pool(min(workers, len(tasks)), lock)
        pool: Executor = own_pool or executor
        slots = workers

        def submit(t):
            return pool.submit(fn, *t)

        def first_done(pending):
            return wait(pending, return_when=FIRST_COMPLETED).done

    window = 2 * slots + 2
    queue = list(reversed(tasks))
    # after a worker died (out of memory, a crash in a C library) the scans that were in
    # flight are suspects: each runs again alone, so the one that kills a worker while
    # alone fails by itself and the others finish
    suspects: list = []
    pending: dict = {}  # future -> (task, ran alone)
    try:
        while queue or pending or suspects:
            if suspects:
                if not pending:
                    t = suspects.pop()
                    pending[submit(t)] = (t, True)
            else:
                while queue and len(pending) < window:
                    t = queue.pop()
                    pending[submit(t)] = (t, False)
            for fut in first_done(list(pending)):
                if fut not in pending:  # taken below when the pool broke
                    continue
                t, alone = pending.pop(fut)
                try:
                    rec = fut.result()
                except BrokenProcessPool:
                    if own_pool is None or alone:
                        rec = _died(t[0])
                    else:
                        suspects.append(t)
                        for f, (ft, _) in list(pending.items()):
                            del pending[f]
                            if f.done() and f.exception() is None:
                                yield ft, f.result()
                            else:
                                suspects.append(ft)
                        suspects.reverse()  # in input order
                        own_pool.shutdown(wait=False, cancel_futures=True)
                        own_pool = pool = _process_pool(min(workers, len(tasks)), lock)
                        break
                    if own_pool is not None:
                        own_pool.shutdown(wait=False, cancel_futures=True)
                        own_pool = pool = _process_pool(min(workers, len(tasks)), lock)
                except Exception as e:  # noqa: BLE001 - Dask's KilledWorker, a lost connection
                    rec = _died(t[0], f"{type(e).__name__}: {e}")
                yield t, rec
    except KeyboardInterrupt:
        if own_pool is not None:
            for f in pending:
                f.cancel()
            _stop(own_pool)
        elif client is not None:
            client.cancel(list(pending))
        raise
    finally:
        if own_pool is not None:
            own_pool.shutdown(wait=True, cancel_futures=True)
        if client is not None and cluster is not None:
            client.close()
            cluster.close()
        elif client is not None and isinstance(executor, str):
            client.close()


def _process_pool(workers: int, lock=None) -> ProcessPoolExecutor:
    """A pool of forked workers (they start in milliseconds and need no ``__main__`` guard
    in a user's script) that close their copy of the output folder's ``lock`` file: a
    worker still finishing its scan after a kill -9 of the parent would otherwise hold the
    lock, and the rerun would be refused until it was done."""
    return ProcessPoolExecutor(
        max_workers=workers, initializer=_batch_worker_init, initargs=(lock, worker_share(workers))
    )


def _batch_worker_init(lock, kd_threads: int = 1) -> None:
    _worker_init(kd_threads)
    if lock is None or not os.path.isdir("/proc/self/fd"):
        return
    target = os.path.realpath(lock)
    for name in os.listdir("/proc/self/fd"):
        try:
            if os.readlink(f"/proc/self/fd/{name}") == target:
                os.close(int(name))
        except OSError:
            pass


def _died(path: str, why: str = "out of memory?") -> dict:
    err = f"{shown(path)}: the worker process died ({why})"
    return {"ok": False, "row": None, "roots": None, "error": err, "warnings": [], "seconds": None, "cpu_seconds": None}


def run(
    inputs,
    out,
    *,
    executor="pool",
    workers: int | None = None,
    units: str | None = None,
    config: SkeletonConfig | None = None,
    outputs: bool = False,
    png: bool = False,
    force: bool = False,
    retry_failed: bool = False,
    timeout: float | None = None,
    progress: Callable[[int, int, dict | None], None] | None = None,
) -> BatchSummary:
    """Run a resumable batch; return its BatchSummary. The tables land in ``out``.

    ``inputs``: scan files, folders of them, manifest CSVs (a ``path`` column plus
    metadata columns, which come first in the rows). ``executor``: "pool" (default, a local
    process pool of ``workers``, default one per core), "dask" (a Dask LocalCluster of
    ``workers`` processes), a Dask scheduler address ("tcp://host:8786"), a
    distributed.Client or a concurrent.futures.Executor. ``outputs`` also writes each scan's
    ``rootscope skeleton`` files (without the PNG unless ``png``) into ``out/scans``.

    A scan already in the journal with its file unchanged is skipped (a failed one too,
    unless ``retry_failed``); ``force`` forgets the journal. Settings differing from those
    the journal was made with are an error. ``progress(done, total, record)`` is called
    once before the first scan (record None) and after each finished scan. On
    KeyboardInterrupt the tables are still written, from what finished, and the summary
    has ``interrupted`` set. A script that uses ``executor="dask"`` needs the
    ``if __name__ == "__main__":`` guard, as for any Dask LocalCluster (its workers are
    spawned and import the script).
    """
    t_start = time.perf_counter()
    config = config or SkeletonConfig()
    workers = _worker_count(executor, workers)
    scans, notes = collect_inputs(inputs)
    out, _ = make_output_dir(out)
    inside = os.path.realpath(out) + os.sep
    scans = [s for s in scans if not _key(s.path).startswith(inside)]  # our own tables, --outputs files
    summary = BatchSummary(out=out, total=len(scans), notes=notes)
    with output_lock(out):
        state = out / STATE_DIR
        state.mkdir(exist_ok=True)
        journal = Journal(state / JOURNAL_NAME)
        if _check_settings(state, _settings(units, config), force):
            journal.reset()
        done = journal.read()
        stems, more = output_stems([s.path for s in scans])
        if outputs:  # the stems name the scans' files; without them, scan_id tells scans apart
            summary.notes += more
        keys = [_key(s.path) for s in scans]
        prints = [_fingerprint(s.path) for s in scans]
        todo = []
        for s, stem, key, fp in zip(scans, stems, keys, prints, strict=True):
            rec = done.get(key)
            if rec is not None and rec.get("fingerprint") == fp and (rec["ok"] or not retry_failed):
                summary.skipped += 1
                continue
            opts = {"dir": str(out / SCANS_DIR), "stem": stem, "png": png} if outputs else None
            todo.append((s.path, units, config, timeout, opts))
        if outputs:
            (out / SCANS_DIR).mkdir(exist_ok=True)
        fp_of = dict(zip(keys, prints, strict=True))
        n_done = summary.skipped
        if progress:
            progress(n_done, len(scans), None)
        finished: set = set()
        try:
            for task, rec in _results(todo, executor, workers, lock=lock_path(out)):
                key = _key(task[0])
                rec = {"key": key, "file": task[0], "fingerprint": fp_of[key], **rec}
                journal.append(rec)
                done[key] = rec
                finished.add(task[0])
                summary.computed += 1
                summary.ok += bool(rec["ok"])
                summary.warnings += [(task[0], w) for w in rec["warnings"]]
                n_done += 1
                if progress:
                    progress(n_done, len(scans), rec)
        except KeyboardInterrupt:
            summary.interrupted = True
            summary.unfinished = [t[0] for t in todo if t[0] not in finished]
        finally:
            journal.close()
        summary.tables, summary.rows, summary.failures = consolidate(out, scans, stems, done)
    summary.seconds = time.perf_counter() - t_start
    return summary


def _typed(values: list) -> list:
    """A metadata column as ints, else floats, else the text it is (empty cells None)."""
    cells = [v for v in values if v not in ("", None)]
    for conv in (int, float):
        try:
            [conv(v) for v in cells]
        except (TypeError, ValueError):
            continue
        return [None if v in ("", None) else conv(v) for v in values]
    return [None if v == "" else v for v in values]


def _union(rows) -> list:
    header: list = []
    seen: set = set()
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                header.append(k)
    return header


def consolidate(out, scans: list, stems: list, records: dict) -> tuple:
    """Write traits.parquet, traits.csv, roots.parquet and failures.csv (each atomically)
    from the journal's records of ``scans`` (input order, files unchanged); return
    ({name: path}, rows, failures)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    meta_cols = _union(s.meta for s in scans)
    rows: list = []
    failures: list = []
    roots_cols: dict = {}
    root_header: list | None = None
    for s, stem in zip(scans, stems, strict=True):
        key = _key(s.path)
        rec = records.get(key)
        if rec is None or rec.get("fingerprint") != _fingerprint(s.path):
            continue
        if not rec["ok"]:
            failures.append({"file": s.path, "error": rec["error"]})
            continue
        rows.append({**{k: s.meta.get(k, "") for k in meta_cols}, "scan_id": stem, **rec["row"], "file": s.path})
        table = rec.get("roots") or {}
        if table:
            n = len(next(iter(table.values())))
            root_header = root_header or ["scan_id", "file", *table]
            for k in root_header:
                col = table.get(k) if k not in ("scan_id", "file") else [stem if k == "scan_id" else s.path] * n
                roots_cols.setdefault(k, []).extend(col if col is not None else [None] * n)
    header = meta_cols + ["scan_id", "file"] + [k for k in _union(rows) if k not in meta_cols + ["scan_id", "file"]]
    columns = {k: [r.get(k) for r in rows] for k in header}
    for k in meta_cols:
        columns[k] = _typed(columns[k])
    paths = {name: out / fname for name, fname in TABLES.items()}
    with atomic_open(paths["traits_parquet"], "wb") as f:
        pq.write_table(pa.table({k: pa.array(v) for k, v in columns.items()}), f)
    write_table_csv(rows, paths["traits_csv"], header)
    if root_header is None:
        from .io.writers import _root_columns

        root_header = ["scan_id", "file", *_root_columns()]
        roots_cols = {k: [] for k in root_header}
    with atomic_open(paths["roots_parquet"], "wb") as f:
        pq.write_table(pa.table({k: pa.array(roots_cols[k]) for k in root_header}), f)
    write_table_csv(failures, paths["failures_csv"], ["file", "error"])
    return paths, len(rows), len(failures)
