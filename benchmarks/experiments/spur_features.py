"""What tells a pruned true lateral from a spur (issue 16): features of every pruned branch.

    python benchmarks/experiments/spur_features.py CACHE.pkl DATASET OUT.npz [--workers N]
    python benchmarks/experiments/spur_features.py simulate OUT.npz

CACHE.pkl is ``graph_sweep.py cache``'s contractions of a split. For each plant it runs the
graph and roots stages with the debug record (``Skeleton.debug["pruned"]`` with its
``detail``), marks each true lateral that the final skeleton misses (under half of its
centre line within 2 x its radius or 2 x the scanner resolution), and labels a pruned branch
*real* when such a missed lateral passes its tip (within the same tolerance) and starts
within 4 parent radii of the junction. Features, each in parent radii where it is a length:

- ``length``: the branch's length as the spur rule measured it;
- ``protrusion``: the farthest of the branch's own input points from the parent's axis
  (the junction's upstream nodes and the segments to its other children);
- ``outside``: the share of its own points farther than 1.5 parent radii from that axis;
- ``reach``: the farthest projection of its own points on the junction-to-tip direction;
- ``own_radius``: the median distance of its own points from the junction-to-tip line;
- ``points``: how many input points it holds; ``res``: the resolution in parent radii;
- ``cone_reach``, ``cone_points``: the whole scan's input points within 12 parent radii of
  the junction, within 30 degrees of the branch's direction and outside the parent's tube,
  followed out from the parent while no gap exceeds 2 x the resolution: how far they reach
  along the branch, and how many they are (``cone``).

Saves the table (one row per pruned branch, with species and label) and prints per species
how many pruned branches are real, and the feature quantiles of real and spur branches.

``simulate`` asks what the best classifier of these features could give the count: gradient
boosting, five folds grouped by plant, each feature's own AUC, and the RCA per bucket and
species if every pruned branch it scores above a threshold were kept (each adds one root;
what keeping it would change downstream is not simulated).
"""

import pickle
import sys
from concurrent.futures import ProcessPoolExecutor
from itertools import pairwise
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from diag_count import dense
from graph_sweep import item_tree, pop_workers
from rootscope.dataset import load_truth
from rootscope.evaluation.skeleton import accuracy

FEATURES = ("length", "protrusion", "outside", "reach", "own_radius", "points", "res", "cone_reach", "cone_points")


def segment_distance(p, a, b):
    """Distance of points p (n, 3) to the segment a-b."""
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-24), 0.0, 1.0)
    return np.linalg.norm(p - (a + np.outer(t, ab)), axis=1)


def cone(rec, original, kd, res, pr, u, axis_distance, cos=0.87, radii=12.0):
    """(reach, points): the input points of the whole scan near the junction that lie outside
    the parent's tube (> 1.5 parent radii from its axis) within 30 degrees of the branch's
    direction, followed out from the parent's surface while no gap is wider than 2 x the
    resolution (or a parent radius): how far the lateral's own surface reaches."""
    j = rec["junction"]
    idx = kd.query_ball_point(j, radii * pr)
    if not idx:
        return 0.0, 0.0
    q = original[idx] - j
    r = np.linalg.norm(q, axis=1)
    ok = (q @ u) >= cos * np.maximum(r, 1e-12)
    q = q[ok]
    if not len(q):
        return 0.0, 0.0
    q = q[axis_distance(q + j) > 1.5 * pr]
    if not len(q):
        return 0.0, 0.0
    proj = np.sort(q @ u)
    if proj[0] > 3.0 * pr:
        return 0.0, 0.0
    gaps = np.flatnonzero(np.diff(proj) > max(2 * res, pr))
    end = gaps[0] + 1 if len(gaps) else len(proj)
    return float(proj[end - 1]) / pr, float(end)


def features(rec, res, original=None, kd=None):
    pr = max(rec["parent_radius"], 1e-9)
    j, pts, tip = rec["junction"], rec["points"], rec["tip"]
    axis = [rec["upstream"][::-1], j[None]] if len(rec["upstream"]) else [j[None]]
    chain = np.vstack(axis)
    segs = list(pairwise(chain)) + [(j, c) for c in rec["children"]]

    def axis_distance(p):
        return np.min([segment_distance(p, a, b) for a, b in segs], axis=0)

    if len(pts) and segs:
        d = axis_distance(pts)
    elif len(pts):
        d = np.linalg.norm(pts - j, axis=1)
    else:
        d = np.zeros(1)
    u = tip - j
    n = np.linalg.norm(u)
    u = u / n if n > 0 else np.array([0.0, 0.0, 1.0])
    q = pts - j if len(pts) else np.zeros((1, 3))
    proj = q @ u
    perp = np.linalg.norm(q - np.outer(proj, u), axis=1)
    cr = cone(rec, original, kd, res, pr, u, axis_distance) if segs and kd is not None else (0.0, 0.0)
    return [
        rec["length"] / pr,
        float(d.max()) / pr,
        float((d > 1.5 * pr).mean()),
        float(proj.max()) / pr,
        float(np.median(perp)) / pr,
        float(len(pts)),
        res / pr,
        *cr,
    ]


def _one(args):
    it, dataset = args
    dbg: dict = {}
    _, _, tree = item_tree(it, {}, debug=dbg)
    _, ttree, res = load_truth(Path(dataset) / it["plant_id"])
    kd = cKDTree(np.vstack([dense(r.points) for r in tree.roots]))
    missed = []
    for r in ttree.roots:
        if r.parent < 0:
            continue
        tol = max(2 * float(np.median(r.radii)), 2 * res)
        q = dense(r.points, 0.02)
        if (kd.query(q)[0] <= tol).mean() < 0.5:
            missed.append((q, tol))
    original = it["contraction"].original
    kd_all = cKDTree(original)
    rows, labels = [], []
    for rec in dbg["pruned"]:
        real = False
        for q, tol in missed:
            if (
                np.linalg.norm(q - rec["tip"], axis=1).min() <= tol
                and np.linalg.norm(q[0] - rec["junction"]) <= 4 * rec["parent_radius"] + 2 * res
            ):
                real = True
                break
        rows.append(features(rec, res, original, kd_all))
        labels.append(real)
    species = it["plant_id"].split("-")[0]
    counts = (len(tree.roots), int(it["truth"]["root_count"]), it["bucket"], it["container"])
    table = np.array(rows).reshape(-1, len(FEATURES))
    return species, it["plant_id"], table, np.array(labels, bool), len(missed), counts


def main(argv):
    workers = pop_workers(argv)
    cache, dataset, out = argv
    with open(cache, "rb") as f:
        items = pickle.load(f)
    with ProcessPoolExecutor(workers) as ex:
        got = list(ex.map(_one, [(it, dataset) for it in items], chunksize=2))
    X = np.vstack([g[2] for g in got])
    y = np.concatenate([g[3] for g in got])
    sp = np.concatenate([[g[0]] * len(g[3]) for g in got])
    plant = np.concatenate([[g[1]] * len(g[3]) for g in got])
    np.savez(
        out,
        X=X,
        y=y,
        species=sp,
        plant=plant,
        features=np.array(FEATURES),
        plants=np.array([g[1] for g in got]),
        counts=np.array([g[5][:2] for g in got]),
        buckets=np.array([g[5][2] for g in got]),
        containers=np.array([g[5][3] for g in got]),
    )
    missed = {}
    for g in got:
        missed[g[0]] = missed.get(g[0], 0) + g[4]
    print(f"{len(y)} pruned branches, {int(y.sum())} real; missed true laterals {sum(missed.values())}")
    for s in sorted(set(sp)):
        m = sp == s
        print(f"  {s:24s} pruned {m.sum():5d} real {int(y[m].sum()):4d}  missed laterals {missed[s]}")
    for name, col in zip(FEATURES, X.T, strict=True):
        qs = [np.percentile(col[y == lab], [10, 25, 50, 75, 90]) if (y == lab).any() else [] for lab in (True, False)]
        print(f"  {name:11s} real {np.round(qs[0], 2)}  spur {np.round(qs[1], 2)}")


def simulate(path):
    from sklearn.ensemble import HistGradientBoostingClassifier
    from sklearn.metrics import roc_auc_score
    from sklearn.model_selection import GroupKFold

    d = np.load(path)
    X, y, pl = d["X"], d["y"], d["plant"]
    p = np.zeros(len(y))
    for tr, te in GroupKFold(5).split(X, y, pl):
        m = HistGradientBoostingClassifier(max_iter=200, learning_rate=0.05, random_state=0).fit(X[tr], y[tr])
        p[te] = m.predict_proba(X[te])[:, 1]
    print(
        f"AUC of all features {roc_auc_score(y, p):.3f}; alone: "
        + ", ".join(f"{n} {roc_auc_score(y, X[:, k]):.3f}" for k, n in enumerate(d["features"]))
    )
    for t in (1.1, 0.4, 0.5, 0.6, 0.7):  # 1.1: keep none (the skeleton as it is)
        kept = p >= t
        by_bucket: dict = {}
        by_species: dict = {}
        for k, pid in enumerate(d["plants"]):
            n, true = d["counts"][k]
            a = accuracy(n + int(kept[pl == pid].sum()), true)
            by_bucket.setdefault(str(d["buckets"][k]), []).append(a)
            by_species.setdefault(str(pid).split("-")[0], []).append(a)
        print(
            f"threshold {t}: kept real {int((kept & y).sum())} spur {int((kept & ~y).sum())}; RCA "
            + " ".join(f"{b} {np.mean(v):.3f}" for b, v in by_bucket.items())
            + " | "
            + " ".join(f"{s[:8]} {np.mean(v):.2f}" for s, v in sorted(by_species.items()))
        )


if __name__ == "__main__":
    if sys.argv[1] == "simulate":
        simulate(sys.argv[2])
    else:
        main(sys.argv[1:])
