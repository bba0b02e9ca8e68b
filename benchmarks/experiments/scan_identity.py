"""Traits and roots of 48 benchmark scans, to check that a speed change changes no number (issue 18).

    python benchmarks/experiments/scan_identity.py OUT.json [--dataset data/benchmark]
    cmp BEFORE.json AFTER.json

Runs ``batch.scan_record`` (the batch's per-scan path) on every 12th scan of the manifest,
k-d trees on one thread as in a pool worker, and writes every row and roots table (all but
the timings) as sorted JSON; prints the CPU seconds a scan, the seconds of each skeleton
stage and the JSON's hash. Two runs of the same code give the same file.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import time
from collections import Counter
from pathlib import Path

from rootscope import api
from rootscope.batch import scan_record
from rootscope.skeleton.threads import set_kd_workers


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--dataset", type=Path, default=Path("data/benchmark"))
    args = ap.parse_args()
    set_kd_workers(1)
    with open(args.dataset / "manifest.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    paths = [str(args.dataset / r["scan"]) for r in rows[::12]][:48]
    stages: Counter = Counter()
    inner = api._skeletonize  # the pipeline's function, which the batch reaches through the api

    def timed(*a, **k):
        sk = inner(*a, **k)
        stages.update(sk.seconds)
        return sk

    api._skeletonize = timed
    out = {}
    t = time.process_time()
    try:
        for p in paths:
            rec = scan_record(p, None, None)
            out[p] = {k: v for k, v in rec.items() if k not in ("seconds", "cpu_seconds")}
    finally:
        api._skeletonize = inner
    cpu = (time.process_time() - t) / len(paths)
    text = json.dumps(out, sort_keys=True, default=repr)
    args.out.write_text(text)
    per = ", ".join(f"{k} {v / len(paths):.3f}" for k, v in stages.items())
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    print(f"{len(paths)} scans: CPU {cpu:.3f} s a scan; stages {per}; sha1 {digest}")


if __name__ == "__main__":
    main()
