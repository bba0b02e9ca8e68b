"""A batch with corrupt files, killed halfway (kill -9) and run again: nothing lost, nothing twice.

    python benchmarks/batch_resilience.py data/benchmark --n 1000 --corrupt 0.05 \
        --out /tmp/batch-resilience --json out/batch_resilience.json

Writes ``--n`` scans into OUT/scans: the benchmark's scans repeated (evenly spaced) with
Gaussian noise (sigma 0.2 % of the scan's size), of which ``--corrupt`` are broken in
five ways (truncated PLY, NaN coordinates, random bytes, empty file, a text file of
words). Then ``rootscope batch OUT/scans --out OUT/killed`` is started, killed with
SIGKILL (its whole process group: the workers too) once half the scans are in the
journal, and run again to the end; and ``--out OUT/clean`` is run without a kill. It
checks: every good scan has one row, every bad one is in failures.csv with a reason, the
killed-and-resumed tables equal the uninterrupted ones.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CORRUPTIONS = ("truncated", "nan", "random_bytes", "empty", "words")


def make_scans(dataset: Path, n: int, corrupt: float, out: Path) -> dict:
    """Write the scans; return {name: corruption kind or None}."""
    from rootscope.io import read_point_cloud, write_point_cloud_ply

    with open(dataset / "manifest.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    rng = np.random.default_rng(0)
    n_bad = int(round(n * corrupt))
    bad_at = set(np.linspace(0, n - 1, n_bad).round().astype(int).tolist()) if n_bad else set()
    out.mkdir(parents=True, exist_ok=True)
    kinds: dict = {}
    for i in range(n):
        src = dataset / rows[i % len(rows)]["scan"]
        name = f"scan{i:05d}.ply"
        path = out / name
        if i in bad_at:
            kind = CORRUPTIONS[len([b for b in bad_at if b < i]) % len(CORRUPTIONS)]
            data = src.read_bytes()
            if kind == "truncated":
                path.write_bytes(data[: len(data) // 2])
            elif kind == "random_bytes":
                path.write_bytes(rng.bytes(4096))
            elif kind == "empty":
                path.write_bytes(b"")
            elif kind == "words":
                path = path.with_suffix(".xyz")
                path.write_text("this is not a point cloud\n" * 50)
            else:  # nan
                cloud = read_point_cloud(src)
                pts = cloud.points.copy()
                pts[:: max(1, len(pts) // 100)] = np.nan
                write_point_cloud_ply(pts, path, units=str(cloud.units))
            kinds[path.name] = kind
            continue
        cloud = read_point_cloud(src)
        size = float(np.linalg.norm(cloud.points.max(0) - cloud.points.min(0)))
        pts = cloud.points + rng.normal(0.0, 0.002 * size, cloud.points.shape)
        write_point_cloud_ply(pts, path, units=str(cloud.units))
        kinds[name] = None
    return kinds


def _journal_lines(out: Path) -> int:
    try:
        return (out / ".rootscope-batch" / "journal.jsonl").read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def batch_cmd(scans: Path, out: Path) -> list:
    return [sys.executable, "-m", "rootscope", "batch", str(scans), "--out", str(out), "--quiet"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--corrupt", type=float, default=0.05)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()

    scans = args.out / "scans"
    kinds = make_scans(args.dataset, args.n, args.corrupt, scans)
    report: dict = {"scans": args.n, "corrupt": sum(k is not None for k in kinds.values())}

    killed = args.out / "killed"
    t0 = time.perf_counter()
    proc = subprocess.Popen(batch_cmd(scans, killed), start_new_session=True, stdout=subprocess.DEVNULL)
    while _journal_lines(killed) < args.n // 2 and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    report["journal_lines_at_kill"] = _journal_lines(killed)
    t1 = time.perf_counter()
    rerun = subprocess.run(batch_cmd(scans, killed), capture_output=True, text=True)
    t2 = time.perf_counter()
    report["killed_after_s"] = round(t1 - t0, 1)
    report["rerun_s"] = round(t2 - t1, 1)
    report["rerun_summary"] = rerun.stdout.strip().splitlines()[-1] if rerun.stdout.strip() else rerun.stderr[-500:]

    clean = args.out / "clean"
    t3 = time.perf_counter()
    subprocess.run(batch_cmd(scans, clean), capture_output=True, text=True)
    report["clean_s"] = round(time.perf_counter() - t3, 1)
    report["scans_per_hour_clean"] = round(3600 * args.n / report["clean_s"])

    import pandas as pd

    traits = pd.read_parquet(killed / "traits.parquet")
    fails = pd.read_csv(killed / "failures.csv")
    good = {k for k, v in kinds.items() if v is None}
    bad = {k for k, v in kinds.items() if v is not None}
    got_rows = [Path(f).name for f in traits["file"]]
    got_fails = {Path(f).name: e for f, e in zip(fails["file"], fails["error"], strict=True)}
    report["rows"] = len(got_rows)
    report["duplicate_rows"] = len(got_rows) - len(set(got_rows))
    report["every_good_scan_has_its_row"] = set(got_rows) == good
    report["every_bad_file_in_failures_with_a_reason"] = set(got_fails) == bad and all(
        isinstance(e, str) and len(e) > 20 for e in got_fails.values()
    )
    report["failure_reasons"] = {kinds[k]: got_fails.get(k, "") for k in sorted(bad)[: len(CORRUPTIONS)]}
    report["good_scans_that_failed"] = sorted(set(got_fails) & good)
    report["identical_to_uninterrupted"] = all(
        (killed / t).read_bytes() == (clean / t).read_bytes() for t in ("traits.csv", "failures.csv")
    ) and all(
        pd.read_parquet(killed / t).equals(pd.read_parquet(clean / t)) for t in ("traits.parquet", "roots.parquet")
    )
    print(json.dumps(report, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
