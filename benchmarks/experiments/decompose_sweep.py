"""Decomposition settings swept on cached skeleton graphs (issue 16).

The graph a scan's skeleton builds does not depend on ``RootsConfig``: skeletonize a
split once, keep the graphs, and score any number of decomposition settings in seconds.

    python benchmarks/experiments/decompose_sweep.py cache DATASET SPLIT OUT.pkl [WORKERS]
    python benchmarks/experiments/decompose_sweep.py sweep OUT.pkl 'NAME=VALUE;NAME=VALUE' ...
    python benchmarks/experiments/decompose_sweep.py path OUT.pkl DATASET PLANT...

``sweep`` prints, per setting ("" is the default), RCA / LRA by bucket and TLA over the
cached plants, and the same per container when the data set has a container slice. A
setting is ``RootsConfig`` fields, ``;``-separated, values as Python literals.

``path`` asks where a plant's true longest root is lost: how much of it the graph covers
(within 2 radii or 2 x the resolution, + 1 mm), and the graph's own path from the base to
the deepest covered point along it: its length and the share of its nodes on the true root.
A path much shorter than the true root, on it, is a tree that takes a short cut across
touching turns of the same root; a path off it hops through other roots.
"""

import dataclasses
import pickle
import sys
from pathlib import Path

import numpy as np

from graph_sweep import cache_split, score_line, setting, skeleton_record
from rootscope.dataset import load_truth
from rootscope.evaluation.skeleton import accuracy
from rootscope.skeleton import compute_traits
from rootscope.skeleton.roots import decompose_and_refine


def _one(args):
    sk, _, rec = skeleton_record(*args)
    return {**rec, "graph": sk.graph, "up": sk.config.up, "roots": sk.config.roots, "traits_cfg": sk.config.traits}


def cache(dataset, split, out, workers=2):
    cache_split(dataset, split, out, workers, _one, "graphs")


def _scores(items, kw):
    """(container, bucket, RCA, LRA, TLA) of each cached plant decomposed with ``kw``."""
    out = []
    for it in items:
        cfg = dataclasses.replace(it["roots"], **kw)
        tree = decompose_and_refine(it["graph"], it["units"], it["up"], cfg)
        p = compute_traits(tree, it["traits_cfg"]).to_dict()
        t = it["truth"]
        out.append(
            (
                it["container"],
                it["bucket"],
                accuracy(p["root_count"], t["root_count"]),
                accuracy(p["longest_root_length"], t["longest_root_length"]),
                accuracy(p["total_length"], t["total_length"]),
            )
        )
    return out


def sweep(path, settings):
    with open(path, "rb") as f:
        items = pickle.load(f)
    boxes = sorted({it["container"] for it in items})
    for text in settings:
        sc = _scores(items, setting(text))
        print(f"[{text or 'default'}] {score_line(sc)}")
        if len(boxes) > 1:
            for b in boxes:
                print(f"    {b:10s} {score_line([s for s in sc if s[0] == b])}")


def _dense(p, step=0.05):
    out = [p[:1]]
    for a, b in zip(p[:-1], p[1:], strict=True):
        n = max(int(np.linalg.norm(b - a) / step), 1)
        out.append(a + np.outer(np.linspace(0, 1, n + 1)[1:], b - a))
    return np.vstack(out)


def path(pkl, dataset, plants):
    from scipy.spatial import cKDTree

    from rootscope.skeleton.tree import RootedTree

    with open(pkl, "rb") as f:
        items = {it["plant_id"]: it for it in pickle.load(f)}
    for pid in plants:
        g = items[pid]["graph"]
        _, true_tree, res = load_truth(Path(dataset) / pid)
        lr = max(true_tree.roots, key=lambda r: r.length)
        samp = _dense(lr.points)
        tol = max(2 * float(np.median(lr.radii)), 2 * res) + 0.1
        d, near = cKDTree(g.nodes).query(samp)
        covered = np.nonzero(d <= tol)[0]
        T = RootedTree(len(g.nodes), g.edges, g.base)
        walk = [near[covered[-1]]]
        while T.parent[walk[-1]] >= 0:
            walk.append(T.parent[walk[-1]])
        P = g.nodes[walk]
        on, _ = cKDTree(samp).query(P)
        print(
            f"{pid}: true longest {lr.length:.1f}; graph covers {len(covered) / len(samp):.2f} of it, to "
            f"{covered[-1] * 0.05:.1f} along it; the graph's path from the base there: "
            f"{np.linalg.norm(np.diff(P, axis=0), axis=1).sum():.1f}, "
            f"{np.mean(on <= tol):.2f} of its nodes on the true root"
        )


if __name__ == "__main__":
    if sys.argv[1] == "cache":
        cache(*sys.argv[2:])
    elif sys.argv[1] == "path":
        path(sys.argv[2], sys.argv[3], sys.argv[4:])
    else:
        sweep(sys.argv[2], sys.argv[3:] or [""])
