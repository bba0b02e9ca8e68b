"""Where a true root is covered by several predicted roots, and why (issue 16, over-count).

    python benchmarks/experiments/split_diagnosis.py CONTRACTIONS.pkl DATASET PLANT_ID

On one plant of a split cached by ``graph_sweep.py cache``: each predicted root is matched
to the true root most of its points lie on (within 2 x the true radius or 2 x the scanner
resolution; a lateral's first 2 parent radii left out). A true root matched by several
predicted roots is split; between consecutive pieces, the stretch of true root that no
piece covers is a gap. For the gaps it prints how the next piece hangs (from the previous
piece or from another true root's), and the share of the gaps' true centre line within
2 x the resolution of the raw scan, the cleaned points, the contracted points and the
skeleton, then what the k nearest input neighbours of the gaps' points are made of.
"""

import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import graph_sweep as GS
from rootscope import load
from rootscope.dataset import load_truth
from rootscope.skeleton.config import WLBCConfig
from rootscope.skeleton.traits import branch_radius


def samples(tree, step):
    """Return (points, root id, arc position, radius) along every root of ``tree``."""
    out = [], [], [], []
    for r in tree.roots:
        a = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(r.points, axis=0), axis=1))])
        s = np.linspace(0.0, a[-1], max(2, int(np.ceil(a[-1] / step)) + 1))
        out[0].append(np.stack([np.interp(s, a, r.points[:, k]) for k in range(3)], 1))
        out[1].append(np.full(len(s), r.id))
        out[2].append(s)
        out[3].append(np.interp(s, a, r.radii))
    return tuple(np.concatenate(x) for x in out)


def main(path, dataset, pid):
    plant = Path(dataset) / pid
    GS._load(path)
    it = next(x for x in GS._ITEMS if x["plant_id"] == pid)
    _, _, tree = GS.item_tree(it, {})
    _, truth, res = load_truth(plant)
    P, ids, arc, rad = samples(truth, res / 4)
    kd = cKDTree(P)
    by = tree.by_id()
    owner, span = {}, {}
    for r in tree.roots:
        pts = r.points
        if r.parent in by:
            d0 = np.linalg.norm(pts - pts[0], axis=1)
            far = d0 > 2 * branch_radius(by[r.parent], r)
            pts = pts[far] if far.any() else pts[-1:]
        d, j = kd.query(pts)
        ok = d <= np.maximum(2 * rad[j], 2 * res)
        if ok.mean() < 0.5:
            continue  # on no true root
        u, n = np.unique(ids[j[ok]], return_counts=True)
        t = int(u[np.argmax(n)])
        owner[r.id] = t
        on = ok & (ids[j] == t)
        span[r.id] = (arc[j[on]].min(), arc[j[on]].max())
    pieces = defaultdict(list)
    for p, t in owner.items():
        pieces[t].append(p)
    kinds, gaps = Counter(), []
    for t, ps in pieces.items():
        ps.sort(key=lambda p: span[p][0])
        for a, b in zip(ps, ps[1:], strict=False):
            lo, hi = span[a][1], span[b][0]
            hang = "from the previous piece" if by[b].parent == a else "from another true root's piece"
            kinds[("gap" if hi - lo >= 2 * res else "no gap", hang)] += 1
            if hi - lo >= 2 * res:
                gaps.append((ids == t) & (arc > lo) & (arc < hi))
    print(f"{pid}: {len(tree.roots)} predicted roots, {len(truth.roots)} true; splits:")
    for k, v in kinds.most_common():
        print(f"  {v:4d}  {k[0]}, the next piece hanging {k[1]}")
    if not gaps:
        return
    m = np.any(gaps, axis=0)
    c = it["contraction"]
    sk, _, _, _ = samples(tree, res / 4)
    for name, pts in (
        ("raw scan", np.asarray(load(plant / "scan.ply").points)),
        ("cleaned points", c.original),
        ("contracted points", c.points),
        ("skeleton", sk),
    ):
        share = np.mean(cKDTree(pts).query(P[m])[0] <= 2 * res)
        print(f"  gaps' true centre line within 2 x resolution of the {name}: {share:.2f}")
    kcl = cKDTree(c.original)
    near = np.array(sorted({i for lst in kcl.query_ball_point(P[m], 2 * res) for i in lst}))
    lab = ids[kd.query(c.original)[1]]
    dist, nn = kcl.query(c.original[near], WLBCConfig().k + 1)
    other = (lab[nn[:, 1:]] != lab[near][:, None]).mean(1)
    print(
        f"  {len(near)} cleaned points on the gaps: their k nearest reach {np.median(dist[:, -1]):.3f} (median), "
        f"{other.mean():.2f} of them on another true root ({np.mean(other > 0):.2f} of the points have one)"
    )


if __name__ == "__main__":
    main(*sys.argv[1:4])
