"""The jobs of a server: one uploaded file each, run by worker threads off the request thread.

``process_upload`` runs what ``rootscope skeleton`` runs on a scan (read, skeletonize,
write the RSML, skeleton PLY, traits JSON, roots CSV and PNG as one unit) or, for an
RSML file, reads its plants and writes their traits, roots and PNG; it also writes
``<stem>.view.json``, the subsampled cloud and the roots' centre lines that the 3D view
draws. A file that cannot be read fails its own job with the CLI's message, named by
the file's uploaded name.

``JobRunner`` holds the queue. Admission is bounded (``max_queue`` jobs waiting;
``QueueFull`` beyond it, which the app answers with 503 and Retry-After); jobs that a
restart finds unfinished are queued again whatever the bound, so none is lost.
"""

from __future__ import annotations

import json
import queue
import shutil
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..api import load
from ..errors import RootscopeError, collected_warnings, shown
from ..io import read_rsml_plants, write_roots_csv, write_rsml, write_traits_json
from ..io.writers import atomic_write
from ..outputs import stale_partials, write_skeleton_outputs
from ..render import render_tree_png
from ..skeleton import SkeletonConfig, compute_traits, skeletonize
from ..skeleton.traits import TRAIT_LENGTH_POWERS, per_root_table
from .store import Store

#: the most cloud points the 3D view gets (a browser draws 10^4 points smoothly)
VIEW_POINTS = 6000


class QueueFull(Exception):
    """The job queue holds ``max_queue`` jobs: refuse the upload (503)."""


def trait_unit(name: str, units: str) -> str:
    """Return the unit of a trait column ("mm", "mm^-2", "deg", "" for counts)."""
    if name.endswith("_deg"):
        return "deg"
    power = TRAIT_LENGTH_POWERS.get(name)
    if power is None:
        return ""
    return units if power == 1 else f"{units}^{power}"


def trait_rows(traits: dict) -> list:
    """Return [(name, value, unit)] of a Traits.to_dict(): the numbers, count_per_order as count_order_K."""
    units = str(traits.get("units") or "unknown")
    rows: list = []
    for name, value in traits.items():
        if name == "count_per_order":
            rows += [(f"count_order_{k}", float(v), "") for k, v in sorted(value.items(), key=lambda kv: int(kv[0]))]
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            rows.append((name, float(value) if np.isfinite(value) else None, trait_unit(name, units)))
    return rows


def _rounded(a: np.ndarray) -> list:
    return np.round(np.asarray(a, dtype=float), 4).tolist()


def view_data(tree, points: np.ndarray | None) -> dict:
    """Return what the 3D view draws: up to VIEW_POINTS cloud points and each root's centre line."""
    cloud: list = []
    if points is not None and len(points):
        pts = np.asarray(points, dtype=float)
        if len(pts) > VIEW_POINTS:  # evenly spaced in file order: the same view on every load
            pts = pts[np.linspace(0, len(pts) - 1, VIEW_POINTS).astype(int)]
        cloud = _rounded(pts)
    roots = [{"id": int(r.id), "order": int(r.order), "points": _rounded(r.points)} for r in tree.roots]
    return {"units": str(tree.units), "cloud": cloud, "roots": roots}


def _write_view(path: Path, data: dict) -> None:
    atomic_write(path, lambda f: json.dump(data, f, separators=(",", ":")))


def _plant_record(name, kind, out_dir, stem, tree, traits, record) -> dict:
    t = traits.to_dict()
    return {
        "name": name,
        "kind": kind,
        "units": str(t.get("units") or "unknown"),
        "out_dir": str(out_dir),
        "stem": stem,
        "traits": t,
        "record": record,
        "trait_rows": trait_rows(t),
        "roots": [
            {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in r.items()}
            for r in per_root_table(tree)
        ],
    }


def _scan_plants(path: Path, stem: str, out: Path, stage: Callable) -> list:
    stage("reading", 0.1)
    cloud = load(path)
    stage(f"skeletonizing {len(cloud):,} points", 0.25)
    sk = skeletonize(cloud, SkeletonConfig())
    stage("writing outputs", 0.85)
    write_skeleton_outputs(sk, out, stem)
    _write_view(out / f"{stem}.view.json", view_data(sk.tree, sk.points))
    record = {"n_points": len(cloud), "seconds": {k: round(v, 3) for k, v in sk.seconds.items()}}
    if sk.plausibility is not None:
        record["plausibility"] = sk.plausibility.to_dict()
    return [_plant_record(stem, "scan", out, stem, sk.tree, sk.traits, record)]


def _rsml_plants(path: Path, stem: str, out: Path, stage: Callable) -> list:
    stage("reading RSML", 0.2)
    trees = [t for t in read_rsml_plants(path) if len(t)]
    if not trees:
        raise RootscopeError("the RSML file has no roots", path)
    plants = []
    for k, tree in enumerate(trees):
        name = stem if len(trees) == 1 else str(tree.metadata.get("plant_label") or f"{stem}_{k + 1}")
        pstem = stem if len(trees) == 1 else f"{stem}_{k + 1}"
        stage(f"traits of plant {k + 1} of {len(trees)}", 0.3 + 0.6 * k / len(trees))
        traits = compute_traits(tree)
        # the plant's own RSML (one plant per file), so its downloads and chat match the page
        if len(trees) == 1:
            shutil.copyfile(path, out / f"{pstem}.rsml")
        else:
            write_rsml(tree, out / f"{pstem}.rsml", plant_label=name)
        write_traits_json(traits, out / f"{pstem}.traits.json", extra={"file": shown(path.name)})
        write_roots_csv(tree, out / f"{pstem}.roots.csv")
        render_tree_png(
            tree, out / f"{pstem}.png", title=f"{name}: total length {traits.total_length:.1f} {tree.units}"
        )
        _write_view(out / f"{pstem}.view.json", view_data(tree, None))
        plants.append(_plant_record(name, "rsml", out, pstem, tree, traits, {"n_roots": len(tree)}))
    return plants


def process_upload(path: Path, filename: str, out: Path, stage: Callable[[str, float], None]) -> tuple:
    """Run the pipeline on one uploaded file; return (plant records, warnings).

    A RootscopeError's message names the file by ``filename`` (what the user uploaded),
    not by its place on the server.
    """
    out.mkdir(parents=True, exist_ok=True)
    for stale in stale_partials(out):  # left by a run a restart interrupted
        shutil.rmtree(stale, ignore_errors=True)
    stem = Path(filename).stem or "scan"
    with collected_warnings() as found:
        try:
            if path.suffix.lower() == ".rsml":
                plants = _rsml_plants(path, stem, out, stage)
            else:
                plants = _scan_plants(path, stem, out, stage)
        except RootscopeError as e:
            raise RootscopeError(e.problem, filename if e.path else None) from None
    return plants, [w.replace(str(path), filename) for w in found]


class JobRunner:
    """Worker threads over a queue of job ids; see the module notes."""

    def __init__(self, store: Store, workers: int = 1, max_queue: int = 64):
        self.store = store
        self.max_queue = max_queue
        self._queue: queue.Queue = queue.Queue()
        self._waiting = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._work, name=f"rootscope-job-{i}", daemon=True) for i in range(workers)
        ]

    def start(self) -> list:
        """Queue the jobs a stopped server left unfinished, start the workers; return those jobs."""
        again = self.store.interrupted_jobs()
        for jid in again:
            self._put(jid)
        for t in self._threads:
            t.start()
        return again

    def stop(self, timeout: float = 0.0) -> None:
        """Stop taking jobs (a running one finishes if ``timeout`` allows; else a restart re-runs it)."""
        self._stop.set()
        for _ in self._threads:
            self._queue.put(None)
        for t in self._threads:
            if t.ident is not None:
                t.join(timeout)

    @property
    def waiting(self) -> int:
        return self._waiting

    def admit(self, n: int = 1) -> bool:
        """Whether ``n`` more jobs fit in the queue now."""
        return self._waiting + n <= self.max_queue

    def submit(self, jid: str) -> None:
        """Queue a job; QueueFull when ``max_queue`` are waiting."""
        with self._lock:
            if self._waiting >= self.max_queue:
                raise QueueFull
            self._waiting += 1
        self._queue.put(jid)

    def _put(self, jid: str) -> None:
        with self._lock:
            self._waiting += 1
        self._queue.put(jid)

    def _work(self) -> None:
        while not self._stop.is_set():
            jid = self._queue.get()
            if jid is None:
                return
            with self._lock:
                self._waiting -= 1
            self.run(jid)

    def run(self, jid: str) -> None:
        """Run one job to done or failed (its failure is recorded, never raised)."""
        job = self.store.job(jid)
        if job is None or job["status"] in ("done", "failed"):
            return
        self.store.start_job(jid)
        upload = self.store.data_dir / job["upload"]
        out = self.store.data_dir / "outputs" / jid
        try:
            plants, _warnings = process_upload(
                upload, job["filename"], out, lambda s, f: self.store.progress(jid, s, f)
            )
            self.store.finish_job(jid, plants)
        except RootscopeError as e:
            self.store.fail_job(jid, str(e))
        except MemoryError:
            self.store.fail_job(jid, f"{shown(job['filename'])}: out of memory")
        except Exception as e:  # noqa: BLE001 - a bug must fail its job, not the worker; say so
            self.store.fail_job(jid, f"{shown(job['filename'])}: internal error ({type(e).__name__}: {e})")
