"""A root broken by the skeleton, its second piece hung from a neighbour: join it back (issue 16).

``split_diagnosis.py`` shows the over-count of thin-rooted plants is mostly true roots split
in two: a stretch the skeleton lost, then a piece that hangs from another root. Here a
lateral B whose early points (its first half) come within ``gap`` node spacings of the tip
of another root A, B going on in A's direction (cos >= ``cos`` over ``span`` nodes; the gap
itself no more than 60 degrees off it), both thinner than ``rmax`` x the scanner
resolution (the roots whose cloud is a string of points), becomes A's continuation from
its nearest point on: A + B[j:], B's laterals moved to A, the stub of B before j dropped.
Candidates are taken nearest first, each root joins at most once, never onto its own
ancestor. Scored on cached contractions, and applied to the *true* trees too, which it
should leave alone (their count after the rule, per species, should stay 1).

    python benchmarks/experiments/join_sweep.py CONTRACTIONS.pkl DATASET 'gap=8;rmax=1' ... [--workers N]

Settings: ``gap`` (node spacings, the graph's median edge), ``cos``, ``rmax`` (resolutions),
plus any ``with_settings`` names; "" is the default skeleton. docs/benchmarks.md, "Joining
a root the skeleton broke", has the figures.
"""

import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import graph_sweep as GS
from rootscope.dataset import load_truth
from rootscope.evaluation.skeleton import within_tolerance
from rootscope.skeleton import compute_traits
from rootscope.skeleton.traits import with_roots
from rootscope.types import Root

DATASET = Path("data/benchmark")


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def _candidates(roots, gap, cos_min, span, rmax):
    """Yield (distance, A id, B id, j) for every tip of A that B's first half passes within ``gap`` of."""
    tips = [r for r in roots if len(r.points) > span and np.median(r.radii[-span:]) <= rmax]
    if not tips:
        return
    kd = cKDTree(np.array([r.points[-1] for r in tips]))
    for b in roots:
        if b.parent < 0 or len(b.points) < span + 2 or np.median(b.radii) > rmax:
            continue
        early = b.points[: max(2, len(b.points) // 2)]
        for ia in {x for near in kd.query_ball_point(early, gap) for x in near}:
            a = tips[ia]
            if a.id in (b.id, b.parent):
                continue
            d = np.linalg.norm(early - a.points[-1], axis=1)
            j = int(np.argmin(d))
            if j + span >= len(b.points):
                continue
            da = _unit(a.points[-1] - a.points[-1 - span])
            if da @ _unit(b.points[j + span] - b.points[j]) < cos_min:
                continue
            g = b.points[j] - a.points[-1]
            if np.linalg.norm(g) > 1e-9 and _unit(g) @ da < 0.5:
                continue
            yield d[j], a.id, b.id, j


def join_at_tips(tree, gap, cos_min=0.8, span=4, rmax=float("inf")):
    """Return the tree with broken roots joined (a copy; ``gap`` 0 changes nothing)."""
    if gap <= 0:
        return tree
    roots = [Root(r.id, r.points.copy(), r.radii.copy(), r.parent, r.parent_node, r.order, r.label) for r in tree.roots]
    by = {r.id: r for r in roots}

    def ancestors(x):
        out = set()
        while x in by:
            out.add(x)
            x = by[x].parent
        return out

    done: set = set()
    for _, aid, bid, j in sorted(_candidates(roots, gap, cos_min, span, rmax)):
        if {aid, bid} & done or bid in ancestors(aid):
            continue
        a, b = by[aid], by[bid]
        n0 = len(a.points)
        a.points = np.vstack([a.points, b.points[j:]])
        a.radii = np.concatenate([a.radii, b.radii[j:]])
        for c in roots:
            if c.parent == bid:
                c.parent, c.parent_node = aid, n0 + max(c.parent_node - j, 0)
        done |= {aid, bid}
        by.pop(bid)
    kept, seen = [], set()

    def visit(r):  # parents before children
        if r.id in seen:
            return
        if r.parent in by:
            visit(by[r.parent])
        seen.add(r.id)
        r.order = by[r.parent].order + 1 if r.parent in by else 1
        kept.append(r)

    for r in roots:
        if r.id in by:
            visit(r)
    return with_roots(tree, kept)


def _score(args):
    i, kw = args
    it = GS._ITEMS[i]
    kw = dict(kw)
    gap, cos_min, rmax = kw.pop("gap", 0.0), kw.pop("cos", 0.8), kw.pop("rmax", float("inf"))
    cfg, graph, tree = GS.item_tree(it, kw)
    spacing = float(np.median(graph.edge_lengths()))
    rule = {"cos_min": cos_min, "rmax": rmax * it["resolution"]}
    p, t = compute_traits(join_at_tips(tree, gap * spacing, **rule), cfg.traits).to_dict(), it["truth"]
    _, truth, _ = load_truth(DATASET / it["plant_id"])
    return (
        *GS.scores(it, p),
        it["plant_id"].rsplit("-", 2)[0],
        within_tolerance("root_count", p["root_count"], t["root_count"]),
        within_tolerance("total_length", p["total_length"], t["total_length"]),
        p["root_count"] / t["root_count"],
        len(join_at_tips(truth, gap * spacing, **rule).roots) / len(truth.roots),
    )


def _init(path, dataset):
    global DATASET
    DATASET = Path(dataset)
    GS._load(path)


def sweep(path, dataset, settings, workers=2):
    _init(path, dataset)
    with ProcessPoolExecutor(workers, initializer=_init, initargs=(path, dataset)) as ex:
        for text in settings:
            sc = list(ex.map(_score, [(i, GS.setting(text)) for i in range(len(GS._ITEMS))], chunksize=4))
            within = f"count {np.nanmean([s[6] for s in sc]):.3f}, total length {np.nanmean([s[7] for s in sc]):.3f}"
            print(f"[{text or 'default'}] {GS.score_line(sc)}  within 10 %: {within}")
            species = sorted({s[5] for s in sc})
            for col, name in ((8, "median count ratio"), (9, "true trees' count after the rule")):
                per = " ".join(f"{sp[:6]} {np.median([s[col] for s in sc if s[5] == sp]):.3f}" for sp in species)
                print(f"    {name}: {per}", flush=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    workers = GS.pop_workers(args)
    sweep(args[0], args[1], args[2:] or [""], workers)
