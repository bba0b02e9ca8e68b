"""Regenerate src/rootscope/data/demo_root.ply: a generated tap root system, scanned with noise.

    python benchmarks/make_demo_scan.py

Truth traits of the generated tree are written beside it (demo_root.truth.json), so the
demo's numbers can be checked against the exact answer.
"""

import json
from pathlib import Path

import numpy as np
from plyfile import PlyData, PlyElement

from rootscope import synthetic
from rootscope.skeleton.traits import compute_traits

OUT = Path(__file__).resolve().parents[1] / "src" / "rootscope" / "data"


def main():
    rng = np.random.default_rng(2026)
    tree = synthetic.random_root_system(n_laterals=24, n_sub=2, depth=250.0, rng=11)
    pts = synthetic.sample_tube_surface(tree, density=2.5, noise=0.05, rng=rng)
    lo, hi = pts.min(0), pts.max(0)
    outliers = rng.uniform(lo, hi, size=(len(pts) // 100, 3))
    pts = np.vstack([pts, outliers])[rng.permutation(len(pts) + len(outliers))]
    v = np.empty(len(pts), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    v["x"], v["y"], v["z"] = pts.T
    OUT.mkdir(parents=True, exist_ok=True)
    PlyData(
        [PlyElement.describe(v, "vertex")],
        comments=["units mm", "rootscope demo: generated tap root system, surface scan with noise and 1% outliers"],
    ).write(str(OUT / "demo_root.ply"))
    (OUT / "demo_root.truth.json").write_text(json.dumps(compute_traits(tree).to_dict(), indent=2))
    print(f"{len(pts)} points -> {OUT / 'demo_root.ply'}")


if __name__ == "__main__":
    main()
