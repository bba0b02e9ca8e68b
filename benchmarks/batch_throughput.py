"""Scans per hour of ``rootscope batch`` on the benchmark preset: the process pool and Dask.

    python benchmarks/batch_throughput.py data/benchmark --limit 120 --executors pool,dask \
        --out /tmp/batch-bench --json out/batch_throughput.json

Each executor runs the same scans (every scan of the data set's manifest, or ``--limit``
of them evenly spaced) from an empty output folder with ``--force``, at the default
settings and one worker per core, the way ``rootscope batch MANIFEST --out DIR`` does
(the manifest's columns carried into the rows); the wall time includes starting the
workers and writing the tables. The tables of the executors are compared: they must be
equal. Target on 2 cores: >= 5,000 scans/h with the pool, Dask within 10 % of it.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import resource
import time
from pathlib import Path

import numpy as np


def _cpu() -> float:
    """CPU seconds of this process and its reaped children (the pool's and Dask's workers)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def subset_manifest(dataset: Path, limit: int | None, path: Path) -> int:
    """Write a manifest CSV (path + the data set's columns) of ``limit`` evenly spaced scans."""
    with open(dataset / "manifest.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if limit and limit < len(rows):
        rows = [rows[i] for i in np.linspace(0, len(rows) - 1, limit).round().astype(int)]
    keep = ["plant_id", "species", "condition", "age_days", "n_points"]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["path", *keep])
        for r in rows:
            w.writerow([str((dataset / r["scan"]).resolve()), *(r[k] for k in keep)])
    return len(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--limit", type=int, help="evenly spaced scans of the manifest (default: all)")
    ap.add_argument("--executors", default="pool,dask")
    ap.add_argument("--workers", type=int)
    ap.add_argument("--out", type=Path, required=True, help="scratch folder for the batch outputs")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()

    from rootscope import batch

    args.out.mkdir(parents=True, exist_ok=True)
    manifest = args.out / "manifest.csv"
    n = subset_manifest(args.dataset, args.limit, manifest)
    report: dict = {
        "dataset": str(args.dataset),
        "scans": n,
        "machine": f"{platform.machine()}, {len(os.sched_getaffinity(0))} cores, Python {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "runs": {},
    }
    for ex in args.executors.split(","):
        t0, c0 = time.perf_counter(), _cpu()
        s = batch.run([manifest], args.out / ex, executor=ex, workers=args.workers, force=True)
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
        recs = list(batch.Journal(args.out / ex / batch.STATE_DIR / batch.JOURNAL_NAME).read().values())
        scan_cpu = [r["cpu_seconds"] for r in recs if r.get("cpu_seconds") is not None]
        per_scan = [r["seconds"] for r in recs]
        report["runs"][ex] = {
            "wall_s": round(wall, 1),
            "scans_per_hour": round(3600 * s.computed / wall),
            "rows": s.rows,
            "failures": s.failures,
            "median_scan_s": round(float(np.median([p for p in per_scan if p is not None])), 3),
            # CPU of the whole run (parent + workers, reaped) and of the scans themselves: what
            # the run would take on cores it had to itself, when other work shares the machine
            "cpu_s": round(cpu, 1),
            "scans_per_hour_at_full_cores": round(3600 * s.computed * len(os.sched_getaffinity(0)) / cpu),
            "scan_cpu_s_mean": round(float(np.mean(scan_cpu)), 3) if scan_cpu else None,
            "load_average_1min_after": os.getloadavg()[0],
        }
        print(ex, report["runs"][ex], flush=True)
    names = list(report["runs"])
    if len(names) > 1:
        base = (args.out / names[0] / "traits.csv").read_text()
        report["tables_equal"] = all((args.out / e / "traits.csv").read_text() == base for e in names[1:])
        print("tables equal:", report["tables_equal"])
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
