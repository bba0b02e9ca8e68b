"""Side-by-side: rootscope and the peer methods on generated root scans, scored by one trait code.

    python benchmarks/peers/compare.py [--sizes 10000,30000] [--peers pc-skeletor,pytlidar]
                                       [--workdir out/peers] [--json out/peers.json]

Each size is one generated tap root system (the speed benchmark's tree:
``random_root_system(n_laterals=40, n_sub=3, depth=400, rng=5)``) sampled to that many
points with 0.03 mm noise. rootscope runs in-process (``skeletonize``); each peer runs in
its own venv through ``rootscope.evaluation.peers`` on the same raw points. Seconds are
wall time: rootscope's ``skeletonize`` call, and a peer's whole subprocess (interpreter,
imports, the method; the method alone in brackets). Root count and total length come
from ``compute_traits`` on each method's RootTree and on the generated tree (the truth).
Peers missing from $ROOTSCOPE_PEERS are reported as such (install with install.sh).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path


def make_scan(n_points: int):
    from rootscope import synthetic

    tree = synthetic.random_root_system(n_laterals=40, n_sub=3, depth=400.0, rng=5)
    pts = synthetic.sample_tube_surface(tree, n_points=n_points, noise=0.03, rng=1)
    return tree, pts


def main(argv=None) -> int:
    from rootscope import PointCloud, skeletonize
    from rootscope.evaluation.peers import PEERS, PeerError
    from rootscope.skeleton.traits import compute_traits

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10000,30000")
    ap.add_argument("--peers", default=",".join(PEERS))
    ap.add_argument("--workdir", default="out/peers")
    ap.add_argument("--timeout", type=float, default=1800.0)
    ap.add_argument("--json", help="also write the rows here")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",") if s]
    peers = [p for p in args.peers.split(",") if p]
    for p in peers:
        if p not in PEERS:
            print(f"unknown peer {p!r}; valid: {', '.join(PEERS)}", file=sys.stderr)
            return 2
    rows = []
    for n in sizes:
        tree, pts = make_scan(n)
        truth = compute_traits(tree)
        base = dict(n_points=n, true_root_count=truth.root_count, true_total_length=truth.total_length)
        t0 = time.perf_counter()
        sk = skeletonize(PointCloud(pts, units="mm"))
        rows.append(
            dict(
                base,
                method="rootscope (wlbc)",
                seconds=time.perf_counter() - t0,
                method_seconds=None,
                root_count=sk.traits.root_count,
                total_length=sk.traits.total_length,
            )
        )
        print(f"{n}: rootscope {rows[-1]['seconds']:.1f} s", file=sys.stderr)
        for name in peers:
            peer = PEERS[name]
            row = dict(base, method=name)
            if not peer.available():
                row.update(error=f"not installed ({peer.python})")
            else:
                try:
                    r = peer.run(
                        pts, "mm", up=(0, 0, 1), workdir=Path(args.workdir) / name / str(n), timeout=args.timeout
                    )
                    tr = compute_traits(r.tree)
                    row.update(
                        seconds=r.seconds,
                        method_seconds=r.peer_seconds,
                        root_count=tr.root_count,
                        total_length=tr.total_length,
                    )
                except PeerError as e:
                    row.update(error=str(e))
            rows.append(row)
            print(f"{n}: {name} {row.get('seconds', float('nan')):.1f} s {row.get('error', '')}", file=sys.stderr)
    print(
        f"# rootscope vs peers, {time.strftime('%Y-%m-%d')}, {platform.machine()}, "
        f"{os.cpu_count()} cores, python {platform.python_version()}"
    )
    print("| points | method | seconds | roots (true) | total length (true) | length error |")
    print("|---:|---|---:|---:|---:|---:|")
    for r in rows:
        if "error" in r:
            print(f"| {r['n_points']:,} | {r['method']} | failed: {r['error'][:80]} | | | |")
            continue
        s = f"{r['seconds']:.1f}" + (f" ({r['method_seconds']:.1f})" if r.get("method_seconds") else "")
        err = 100 * (r["total_length"] / r["true_total_length"] - 1)
        print(
            f"| {r['n_points']:,} | {r['method']} | {s} | {r['root_count']} ({r['true_root_count']}) | "
            f"{r['total_length']:.0f} ({r['true_total_length']:.0f}) | {err:+.1f} % |"
        )
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
