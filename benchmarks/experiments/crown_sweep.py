"""Crowns of first-order roots that share a path from the base (issue 16; tried, not adopted).

Where many first-order roots leave the base side by side (Crypsis: 52 roots from one
point), the skeleton follows one path until they part and the tree hangs the others on it
as laterals, so the shared length is counted once. ``share_crown`` re-roots a lateral that
branches within ``D`` base radii of the base (arc length along the tree) with at least
``q`` x its parent's radius: it becomes a first-order root with the path from the base
prepended. docs/benchmarks.md, "Where total length is lost", has the figures.

    python benchmarks/experiments/crown_sweep.py sweep CONTRACTIONS.pkl 'crown_d=40;crown_ratio=0.9' ...
    python benchmarks/experiments/crown_sweep.py truth DATASET SPLIT D Q

``sweep`` scores settings on contractions cached by ``graph_sweep.py cache`` (TLA, LRA,
total length within 10 %, TLA and LRA per species); ``truth`` applies the rule to the true
trees, which it should leave alone (total length ratio and first-order roots per species).
"""

import sys
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import graph_sweep as GS
from rootscope.dataset import load_truth, read_manifest
from rootscope.evaluation.skeleton import within_tolerance
from rootscope.skeleton import compute_traits
from rootscope.skeleton.traits import branch_radius, with_roots
from rootscope.types import Root


def _arc(points):
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def share_crown(tree, d_radii: float, ratio: float):
    """Return the tree with the crown roots re-rooted at the base (a copy; 0 changes nothing)."""
    roots = [Root(r.id, r.points.copy(), r.radii.copy(), r.parent, r.parent_node, r.order, r.label) for r in tree.roots]
    first = [r for r in roots if r.parent < 0]
    if d_radii <= 0 or not first:
        return tree
    by = {r.id: r for r in roots}
    base_radius = float(np.median(first[0].radii[: max(3, len(first[0].radii) // 10)]))
    start = {}  # id -> arc length of points[0] from the base along the tree
    for r in roots:  # parents come first
        if r.parent < 0 or r.parent not in by:
            start[r.id] = 0.0
            continue
        p = by[r.parent]
        k = min(max(r.parent_node, 0), len(p.points) - 1)
        s = start[p.id] + _arc(p.points)[k]
        rp = branch_radius(p, r)
        own = float(np.median(r.radii))
        if s <= d_radii * base_radius and rp > 0 and own >= ratio * rp and start[p.id] == 0.0:
            r.points = np.vstack([p.points[:k], r.points])
            r.radii = np.concatenate([np.full(k, own), r.radii])
            r.parent, r.parent_node = -1, -1
            for c in roots:
                if c.parent == r.id:
                    c.parent_node += k
            s = 0.0
        start[r.id] = s
    for r in roots:
        r.order = 1 if r.parent < 0 else by[r.parent].order + 1
    return with_roots(tree, roots)


def _score(args):
    i, kw = args
    it = GS._ITEMS[i]
    kw = dict(kw)
    d, q = kw.pop("crown_d", 0.0), kw.pop("crown_ratio", 0.8)
    cfg, _, tree = GS.item_tree(it, kw)
    p, t = compute_traits(share_crown(tree, d, q), cfg.traits).to_dict(), it["truth"]
    return (
        *GS.scores(it, p),
        it["plant_id"].rsplit("-", 2)[0],
        within_tolerance("total_length", p["total_length"], t["total_length"]),
    )


def sweep(path, settings, workers=2):
    GS._load(path)
    with ProcessPoolExecutor(workers, initializer=GS._load, initargs=(path,)) as ex:
        for text in settings:
            sc = list(ex.map(_score, [(i, GS.setting(text)) for i in range(len(GS._ITEMS))], chunksize=4))
            within = np.nanmean([s[6] for s in sc])
            print(f"[{text or 'default'}] {GS.score_line(sc)}  total length within 10 % {within:.3f}")
            for col, name in ((4, "TLA"), (3, "LRA")):
                per = {sp: np.mean([s[col] for s in sc if s[5] == sp]) for sp in sorted({s[5] for s in sc})}
                print(f"    {name} by species: " + " ".join(f"{sp[:6]} {v:.3f}" for sp, v in per.items()), flush=True)


def truth(dataset, split, d, q):
    rows = [r for r in read_manifest(Path(dataset)) if split == "all" or r["split"] == split]
    by = defaultdict(list)
    for r in rows:
        _, tt, _ = load_truth(Path(dataset) / r["plant_id"])
        t2 = share_crown(tt, float(d), float(q))
        n1 = [sum(1 for x in t.roots if x.parent < 0) for t in (tt, t2)]
        by[r["plant_id"].rsplit("-", 2)[0]].append(
            (sum(x.length for x in t2.roots) / sum(x.length for x in tt.roots), *n1)
        )
    for sp, v in sorted(by.items()):
        a = np.mean(v, axis=0)
        print(f"{sp:22s} total length x{a[0]:.3f}  first-order roots {a[1]:.1f} -> {a[2]:.1f}")


if __name__ == "__main__":
    if sys.argv[1] == "truth":
        truth(*sys.argv[2:6])
    else:
        sweep(sys.argv[2], sys.argv[3:] or [""], workers=1)
