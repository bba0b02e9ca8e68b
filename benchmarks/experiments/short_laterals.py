"""Where a short lateral is lost (issue 16): in the contraction, or after it.

    python benchmarks/experiments/short_laterals.py CACHE.pkl DATASET [SPECIES_PREFIX]

CACHE.pkl is ``graph_sweep.py cache``'s contractions of a split. For every true lateral of
3-12 parent radii (white lupin's short thick laterals; the other species' short ones) it
follows the part of the lateral beyond 1.5 parent radii from the parent's centre line and
measures, with ``tol`` = max(the lateral's radius, the scanner resolution):

- ``angle``: its branching angle in the truth (degrees; 90 where it has none);
- ``scan``: the share of that centre line with an input point within 1.5 x its radius + the
  resolution (is the lateral in the scan at all);
- ``contracted``: the share with a contracted point within ``tol``;
- ``nodes``: the unpruned tree's nodes within ``tol`` of it (outside the parent's tube);
- ``kept``: the share of it within 2 x ``tol`` of the final skeleton (under 0.5: lost);
- of the lateral's own input points (nearest to its centre line, past the parent's
  surface): ``on_axis``, the share that the contraction leaves within ``tol`` of its centre
  line; ``in_parent``, within 1.5 parent radii of the parent's; ``on_other``, nearer another
  true root than this one and its parent; ``move``, their median displacement;
- ``sibling``: the least distance between that part of its centre line and the same part
  of another lateral of the same parent starting within 20 parent radii, in parent radii
  (two tubes of about a parent radius each overlap below 2; 99: no such sibling).

Prints the quartiles of all of them, then the medians for the lost and the kept laterals.
"""

import pickle
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from diag_count import dense
from graph_sweep import item_tree
from rootscope.dataset import load_truth
from rootscope.skeleton.traits import branching_angle

COLUMNS = (
    "length",
    "angle",
    "scan",
    "contracted",
    "nodes",
    "kept",
    "on_axis",
    "in_parent",
    "on_other",
    "move",
    "sibling",
)


def _outside_gap(line, k_par, pr, out):
    """Least distance from ``out`` to the part of another lateral's centre line beyond 1.5
    parent radii of the parent's (their bases both lie on the parent's axis)."""
    o = line[k_par.query(line)[0] > 1.5 * pr]
    return float(cKDTree(o).query(out)[0].min()) if len(o) else 99 * pr


def plant(it, dataset):
    _, truth, res = load_truth(Path(dataset) / it["plant_id"])
    con = it["contraction"]
    dbg: dict = {}
    _, g, _ = item_tree(it, {}, debug=dbg)
    k_nodes, k_final = cKDTree(dbg["mst"].nodes), cKDTree(g.nodes)
    k_con, k_in = cKDTree(con.points), cKDTree(con.original)
    lines = {r.id: dense(r.points, 0.005) for r in truth.roots}
    ids = np.concatenate([np.full(len(q), i) for i, q in lines.items()])
    k_true = cKDTree(np.vstack(list(lines.values())))
    owner = ids[k_true.query(con.original)[1]]
    by = truth.by_id()
    rows = []
    for r in truth.roots:
        if r.parent < 0:
            continue
        parent = by[r.parent]
        pr, rr = float(np.median(parent.radii)), float(np.median(r.radii))
        if not 3 * pr <= r.length <= 12 * pr:
            continue
        k_par = cKDTree(lines[parent.id])
        q = lines[r.id]
        out = q[k_par.query(q)[0] > 1.5 * pr]
        mine = np.flatnonzero(owner == r.id)
        mine = mine[k_par.query(con.original[mine])[0] > 1.5 * pr]
        if len(out) < 3 or len(mine) < 5:
            continue
        tol = max(rr, res)
        near_nodes = {u for lst in k_nodes.query_ball_point(out, tol) for u in lst}
        near_nodes = [u for u in near_nodes if k_par.query(dbg["mst"].nodes[u])[0] > 1.5 * pr]
        moved = con.points[mine]
        nearest = ids[k_true.query(moved)[1]]
        sib = [
            o
            for o in truth.roots
            if o.parent == r.parent and o.id != r.id and np.linalg.norm(o.points[0] - r.points[0]) < 20 * pr
        ]
        gap = min((_outside_gap(lines[o.id], k_par, pr, out) for o in sib), default=99 * pr)
        rows.append(
            (
                r.length / pr,
                float(np.nan if (a := branching_angle(parent, r)) is None else a),
                float(np.mean(k_in.query(out)[0] <= 1.5 * rr + res)),
                float(np.mean(k_con.query(out)[0] <= tol)),
                float(len(near_nodes)),
                float(np.mean(k_final.query(out)[0] <= 2 * tol)),
                float(np.mean(cKDTree(q).query(moved)[0] <= tol)),
                float(np.mean(k_par.query(moved)[0] < 1.5 * pr)),
                float(np.mean((nearest != r.id) & (nearest != r.parent))),
                float(np.median(np.linalg.norm(moved - con.original[mine], axis=1))) / pr,
                gap / pr,
            )
        )
    return rows


def main(cache, dataset, prefix=""):
    with open(cache, "rb") as f:
        items = [it for it in pickle.load(f) if it["plant_id"].startswith(prefix)]
    A = np.array([row for it in items for row in plant(it, dataset)], float)
    A[:, 1] = np.nan_to_num(A[:, 1], nan=90.0)
    lost = A[:, COLUMNS.index("kept")] < 0.5
    print(f"{len(items)} plants, {len(A)} laterals of 3-12 parent radii, {int(lost.sum())} lost")
    print("           " + " ".join(f"{c:>10s}" for c in COLUMNS))
    for name, rows in (
        ("q25", np.percentile(A, 25, axis=0)),
        ("median", np.median(A, axis=0)),
        ("q75", np.percentile(A, 75, axis=0)),
        ("lost", np.median(A[lost], axis=0) if lost.any() else np.full(len(COLUMNS), np.nan)),
        ("kept", np.median(A[~lost], axis=0) if (~lost).any() else np.full(len(COLUMNS), np.nan)),
    ):
        print(f"{name:10s} " + " ".join(f"{v:10.2f}" for v in rows))
    for col, edges in (
        ("sibling", (0, 1, 2, 3, np.inf)),
        ("length", (3, 5, 7, 9, 12.01)),
        ("angle", (0, 45, 60, 75, 90, 181)),
    ):
        v = A[:, COLUMNS.index(col)]
        parts = [
            f"{lo}-{hi}: {int(m.sum())} lost {np.mean(lost[m]):.2f}"
            for lo, hi in zip(edges, edges[1:], strict=False)
            if (m := (v >= lo) & (v < hi)).any()
        ]
        print(f"by {col}: " + "; ".join(parts))


if __name__ == "__main__":
    main(*sys.argv[1:])
