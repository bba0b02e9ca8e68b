"""Time the whole skeleton + traits path (read file, clean, W-LBC, graph, roots, traits).

    python benchmarks/skeleton_speed.py [--sizes 10000,30000,100000,1000000] [--directions geometric,learned]

Each size is one generated tap root system (the same tree, sampled at a density that
gives the point count), written to a binary PLY and run in a fresh process so the
peak memory (max RSS) is that run's own. Targets on 2 cores: 100k points < 3 s,
1M points < 30 s and < 3 GB. With ``--directions geometric,learned`` each size also runs
with the learned direction provider; its first scan in a process pays for importing torch
and loading the weights, so each run times a first ("cold") and a second ("warm") scan.
Target: the learned provider adds at most 30 % to the warm time of a 100k-point scan.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
import rootscope
t_import = time.perf_counter() - t0
t0 = time.perf_counter()
sk = rootscope.skeletonize(sys.argv[1], provider=sys.argv[2])
t_cold = time.perf_counter() - t0
t0 = time.perf_counter()
sk = rootscope.skeletonize(sys.argv[1], provider=sys.argv[2])
t = time.perf_counter() - t0
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
print(json.dumps({"seconds": t, "cold_seconds": t_cold, "provider": sys.argv[2],
                  "import": t_import, "stages": sk.seconds, "peak_mb": rss,
                  "root_count": sk.traits.root_count, "total_length": sk.traits.total_length,
                  "n_contracted": len(sk.points)}))
"""


def make_scan(n_points: int, path: str) -> dict:
    from rootscope import synthetic
    from rootscope.io import write_point_cloud_ply
    from rootscope.skeleton.traits import compute_traits

    tree = synthetic.random_root_system(n_laterals=40, n_sub=3, depth=400.0, rng=5)
    pts = synthetic.sample_tube_surface(tree, n_points=n_points, noise=0.03, rng=1)
    write_point_cloud_ply(pts.astype(np.float32), path, units="mm")
    return compute_traits(tree).to_dict()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10000,30000,100000,1000000")
    ap.add_argument("--directions", default="geometric", help="comma-separated providers (geometric, learned)")
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for n in sizes:
            path = os.path.join(d, f"scan_{n}.ply")
            truth = make_scan(n, path)
            for provider in args.directions.split(","):
                out = subprocess.run([sys.executable, "-c", CHILD, path, provider], capture_output=True, text=True)
                if out.returncode != 0:
                    print(out.stderr, file=sys.stderr)
                    return 1
                r = json.loads(out.stdout.strip().splitlines()[-1])
                r.update(n_points=n, true_root_count=truth["root_count"], true_total_length=truth["total_length"])
                rows.append(r)
    print(
        f"# skeleton + traits speed, {time.strftime('%Y-%m-%d')}, {platform.machine()}, "
        f"{os.cpu_count()} cores, python {platform.python_version()}"
    )
    print(
        "| points | directions | seconds (warm) | first scan | vs geometric | peak memory (MB) | "
        "contracted points | roots (true) | total length error |"
    )
    print("|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    base = {r["n_points"]: r["seconds"] for r in rows if r["provider"] == "geometric"}
    for r in rows:
        err = 100 * (r["total_length"] / r["true_total_length"] - 1)
        rel = f"{100 * (r['seconds'] / base[r['n_points']] - 1):+.0f} %" if r["n_points"] in base else "-"
        print(
            f"| {r['n_points']:,} | {r['provider']} | {r['seconds']:.2f} | {r['cold_seconds']:.2f} | {rel} | "
            f"{r['peak_mb']:.0f} | {r['n_contracted']:,} | {r['root_count']} ({r['true_root_count']}) | {err:+.1f} % |"
        )
    print(
        "\nstage seconds: "
        + "; ".join(f"{r['n_points']:,}: " + ", ".join(f"{k} {v:.2f}" for k, v in r["stages"].items()) for r in rows)
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
