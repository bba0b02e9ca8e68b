"""Diagnosis (issue 4): where one plant's root count goes wrong.

Usage: python benchmarks/experiments/diag_count.py PLANT [TARGET_POINTS]
(PLANT a folder of ``ROOTSCOPE_BENCHMARK``, default ``data/benchmark``). It reads what the
spur rule removed from the skeleton's debug record (``Skeleton.debug["pruned"]``). Prints:

1. **Stages**: how much of the true laterals' centre lines the contracted points, the
   unpruned tree and the final skeleton cover (within 2 x the root's radius or 2 x the
   scanner resolution): where fine laterals are lost.
2. **Pruned true roots**: true laterals whose tip lies at a branch the spur rule removed,
   with the branch's measured length and parent radius against the true ones.
3. **Split roots**: predicted laterals that follow no true root, and true roots covered by
   more than one predicted root (a tree that hops between touching roots).
"""

import os
import sys
from collections import Counter
from itertools import pairwise
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from rootscope import load
from rootscope.dataset import load_truth
from rootscope.evaluation.skeleton import own_config
from rootscope.skeleton import skeletonize
from rootscope.skeleton.config import with_settings


def dense(points, step=0.01):
    """Points every ``step`` along a polyline."""
    out = [points[:1]]
    for a, b in pairwise(points):
        n = max(int(np.linalg.norm(b - a) / step), 1)
        out.append(a + np.outer(np.linspace(0, 1, n + 1)[1:], b - a))
    return np.vstack(out)


def length(points):
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def main(plant: str, target_points: int = 20000) -> None:
    d = Path(os.environ.get("ROOTSCOPE_BENCHMARK", "data/benchmark")) / plant
    truth, ttree, res = load_truth(d)
    cloud = load(d / "scan.ply")
    sk = skeletonize(cloud, with_settings(own_config("wlbc", res), target_points=target_points), debug=True)
    # tip node position -> (branch length, parent radius) as the spur rule saw it
    measured = {tuple(p["tip"]): (p["length"], p["parent_radius"]) for p in sk.debug["pruned"]}
    tree = sk.tree
    print(
        f"{plant}: {len(tree.roots)} roots, true {truth['root_count']}; scan {len(cloud.points)} points, "
        f"contracted {len(sk.points)}, voxel {sk.voxel_size:.4f}, resolution {res}"
    )
    tb = ttree.by_id()
    laterals = [r for r in ttree.roots if r.parent >= 0]

    # 1. stages
    mst = sk.debug["mst"]
    layers = {
        "contracted points": sk.contraction.points,
        "unpruned tree": np.vstack([dense(mst.nodes[[u, v]]) for u, v in mst.edges]),
        "final skeleton": np.vstack([dense(r.points) for r in tree.roots]),
    }
    for name, pts in layers.items():
        kd = cKDTree(pts)
        cov = [
            float((kd.query(dense(r.points, 0.02))[0] <= max(2 * np.median(r.radii), 2 * res)).mean()) for r in laterals
        ]
        print(
            f"  {name}: mean coverage of true laterals {np.mean(cov):.2f}, "
            f"{sum(c < 0.5 for c in cov)} of {len(cov)} under half covered"
        )

    # 2. pruned true roots
    dead = np.vstack([p["nodes"] for p in sk.debug["pruned"]] + [np.zeros((0, 3))])
    rows = []
    if len(dead):
        kd = cKDTree(dead)
        for r in laterals:
            pr = float(np.median(tb[r.parent].radii))
            dist, i = kd.query(r.points[-1])
            key = tuple(dead[i])
            if dist < 2 * pr + 0.05 and key in measured:
                rows.append((length(r.points), pr, *measured[key]))
    if rows:
        R = np.array(rows)
        print(
            f"  true laterals whose tip is a pruned branch: {len(R)}; their measured length is a median "
            f"{np.median(R[:, 2] / R[:, 0]):.2f} x the true one, the measured parent radius "
            f"{np.median(R[:, 3] / R[:, 1]):.2f} x the true one"
        )

    # 3. split roots
    tp, ti, tr = [], [], []
    for r in ttree.roots:
        q = dense(r.points)
        tp.append(q)
        ti.append(np.full(len(q), r.id))
        tr.append(np.full(len(q), np.median(r.radii)))
    tp, ti, tr = np.vstack(tp), np.concatenate(ti), np.concatenate(tr)
    kt, pb = cKDTree(tp), tree.by_id()
    hits, stray = Counter(), 0
    for r in tree.roots:
        if r.parent < 0:
            continue
        q = dense(r.points)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        q = q[s > 2 * float(np.median(pb[r.parent].radii))]  # past the parent's tube
        if not len(q):
            stray += 1
            continue
        dist, i = kt.query(q)
        ok = dist <= np.maximum(2 * tr[i], 2 * res)
        if ok.mean() < 0.5:
            stray += 1
            continue
        half = i[len(i) // 2 :][ok[len(i) // 2 :]]
        hits[np.bincount(ti[half]).argmax() if len(half) else -1] += 1
    split = {k: v for k, v in hits.items() if v > 1}
    print(
        f"  predicted laterals on no true root: {stray}; true roots covered by more than one predicted "
        f"root: {len(split)} ({sum(v - 1 for v in split.values())} extra roots)"
    )


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 20000)
