"""Graph settings swept on cached contractions (issue 16).

The contraction does not depend on ``GraphConfig`` or ``RootsConfig``: contract a split
once, keep the contractions, and score graph settings without contracting again (about a
third of a scan's time each).

    python benchmarks/experiments/graph_sweep.py cache DATASET SPLIT OUT.pkl [WORKERS]
    python benchmarks/experiments/graph_sweep.py sweep OUT.pkl 'NAME=VALUE;...' ... [--workers N]

A setting is ``with_settings`` names (``turn=200``, ``graph__loops__memory=0.8``),
``;``-separated, values as Python literals; "" is the default. ``sweep`` prints RCA / LRA by
bucket and TLA, and the same per container when the data set has a container slice.
"""

import ast
import pickle
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from rootscope import load
from rootscope.dataset import bucket, load_truth, read_manifest
from rootscope.evaluation.skeleton import accuracy, own_config
from rootscope.skeleton import Stages, compute_traits, skeletonize
from rootscope.skeleton.config import with_settings
from rootscope.skeleton.edges import minimum_spanning_forest
from rootscope.skeleton.graph import build_skeleton_graph
from rootscope.skeleton.roots import decompose_and_refine


def skeleton_record(dataset, row, **kw):
    """Return (the wlbc skeleton of a manifest row's scan, the default or under the
    ``with_settings`` names ``kw``, the data set's resolution, the fields every cache keeps:
    plant id, container, bucket, truth, units)."""
    truth, _, res = load_truth(Path(dataset) / row["plant_id"])
    sk = skeletonize(load(Path(dataset) / row["scan"]), with_settings(own_config("wlbc", res), **kw))
    rec = {
        "plant_id": row["plant_id"],
        "container": row.get("container") or "none",
        "bucket": bucket(int(truth["root_count"])),
        "truth": truth,
        "units": sk.tree.units,
    }
    return sk, res, rec


def _one(args):
    sk, res, rec = skeleton_record(*args)
    return {**rec, "resolution": res, "contraction": sk.contraction, "voxel_size": sk.voxel_size}


def cache_split(dataset, split, out, workers, one, what):
    """Run ``one((dataset, manifest row))`` on each plant of ``split`` and pickle the results."""
    rows = [r for r in read_manifest(Path(dataset)) if split == "all" or r["split"] == split]
    with ProcessPoolExecutor(int(workers)) as ex:
        got = list(ex.map(one, [(dataset, r) for r in rows], chunksize=4))
    with open(out, "wb") as f:
        pickle.dump(got, f, protocol=pickle.HIGHEST_PROTOCOL)
    print(f"{len(got)} {what} -> {out}")


def cache(dataset, split, out, workers=2):
    cache_split(dataset, split, out, workers, _one, "contractions")


def setting(text):
    kw = {}
    for part in filter(None, (p.strip() for p in text.split(";"))):
        k, v = part.split("=", 1)
        kw[k.strip()] = ast.literal_eval(v.strip())
    return kw


_ITEMS: list = []


def _load(path):
    global _ITEMS
    with open(path, "rb") as f:
        _ITEMS = pickle.load(f)


def _across_tree(cross_d, cross_cos, penalty=0.0):
    """A spanning-tree stage that first drops the G_0 edges longer than ``cross_d`` node
    spacings that run across the roots at both ends (|cos(edge, t)| < ``cross_cos`` for the
    mean input tangent t of each node's points): a contact between two roots side by side,
    where a gap along one root runs along its tangent."""

    def stage(nodes, labels, edges, lengths, contraction, cfg, spacing):
        t = _node_axes(labels, contraction.tangents, len(nodes))
        d = nodes[edges[:, 1]] - nodes[edges[:, 0]]
        d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        ca = np.abs((d * t[edges[:, 0]]).sum(1))
        cb = np.abs((d * t[edges[:, 1]]).sum(1))
        if cross_cos < 0:  # keep a long edge only where it runs along both ends' roots
            across = (np.minimum(ca, cb) < -cross_cos) & (lengths > cross_d * spacing)
        else:
            across = (ca < cross_cos) & (cb < cross_cos) & (lengths > cross_d * spacing)
        if penalty > 0:  # keep them, at a higher weight: used only where nothing else joins
            return minimum_spanning_forest(len(nodes), edges, np.where(across, penalty * lengths, lengths))
        return minimum_spanning_forest(len(nodes), edges[~across], lengths[~across])

    return stage


def _node_axes(labels, tangents, k):
    """Sign-free mean input tangent of each node's points (principal axis of sum t t^T)."""
    m = np.zeros((k, 3, 3))
    np.add.at(m, labels, tangents[:, :, None] * tangents[:, None, :])
    return np.linalg.eigh(m)[1][:, :, 2]


def _filtered_candidates(tangents, cross_d, cross_cos):
    """``edges.candidate_edges`` without the edges longer than ``cross_d`` x its max_len / tau_d
    that run across both ends' roots (|cos| < ``cross_cos``): for the MST and the loop cut."""
    from rootscope.skeleton import edges as E

    def candidates(nodes, labels, pi, pj, max_len):
        e, ln = E.candidate_edges(nodes, labels, pi, pj, max_len)
        t = _node_axes(labels, tangents, len(nodes))
        d = (nodes[e[:, 1]] - nodes[e[:, 0]]) / np.maximum(ln[:, None], 1e-12)
        ca, cb = np.abs((d * t[e[:, 0]]).sum(1)), np.abs((d * t[e[:, 1]]).sum(1))
        spacing = max_len / 3.0  # tau_d's default: max_len is tau_d x node spacing
        across = (ca < cross_cos) & (cb < cross_cos) & (ln > cross_d * spacing)
        return e[~across], ln[~across]

    return candidates


def _score(args):
    i, kw = args
    it = _ITEMS[i]
    kw = dict(kw)
    stages = None
    import rootscope.skeleton.graph as G
    from rootscope.skeleton import edges as E

    G.candidate_edges = E.candidate_edges
    if "all_d" in kw:  # the across filter on G_0 itself (the MST and the loop cut's candidates)
        G.candidate_edges = _filtered_candidates(it["contraction"].tangents, kw.pop("all_d"), kw.pop("all_cos", 0.5))
    if "cross_d" in kw:
        stages = Stages(spanning_tree=_across_tree(kw.pop("cross_d"), kw.pop("cross_cos", 0.5), kw.pop("penalty", 0.0)))
    cfg, _, tree = item_tree(it, kw, stages)
    return scores(it, compute_traits(tree, cfg.traits).to_dict())


def item_tree(it, kw, stages=None, debug=None):
    """Return (the resolved settings, the graph, the root tree) of a cached item under the
    ``with_settings`` names ``kw``: the graph and roots stages on its cached contraction
    (``debug``, a dict, gets the graph stage's debug record)."""
    cfg = with_settings(own_config("wlbc", it["resolution"]), **kw).resolved()
    up = np.asarray(cfg.up, float)
    up = up / np.linalg.norm(up)
    graph = build_skeleton_graph(
        it["contraction"],
        up,
        cfg.graph,
        base_point=cfg.base_point,
        resolution=it["voxel_size"],
        stages=stages,
        debug=debug,
    )
    return cfg, graph, decompose_and_refine(graph, it["units"], up, cfg.roots)


def scores(it, p):
    """Return (container, bucket, RCA, LRA, TLA) of predicted traits ``p`` against the item's truth."""
    t = it["truth"]
    return (
        it["container"],
        it["bucket"],
        accuracy(p["root_count"], t["root_count"]),
        accuracy(p["longest_root_length"], t["longest_root_length"]),
        accuracy(p["total_length"], t["total_length"]),
    )


def score_line(sc):
    """RCA / LRA by bucket and TLA of (container, bucket, rca, lra, tla) scores."""

    def m(i, b=None):
        v = [s[i] for s in sc if b is None or s[1] == b]
        return f"{np.mean(v):.3f}" if v else "  -  "

    rca, lra = f"{m(2, 'lt100')} / {m(2, '100to500')}", f"{m(3, 'lt100')} / {m(3, '100to500')}"
    return f"RCA {rca}  LRA {lra}  TLA {m(4)}  n={len(sc)}"


def sweep(path, settings, workers=2):
    _load(path)  # and each worker once (no contraction is sent to a worker)
    boxes = sorted({it["container"] for it in _ITEMS})
    with ProcessPoolExecutor(workers, initializer=_load, initargs=(path,)) as ex:
        for text in settings:
            sc = list(ex.map(_score, [(i, setting(text)) for i in range(len(_ITEMS))], chunksize=4))
            print(f"[{text or 'default'}] {score_line(sc)}", flush=True)
            if len(boxes) > 1:
                for b in boxes:
                    print(f"    {b:10s} {score_line([s for s in sc if s[0] == b])}", flush=True)


def pop_option(args: list, flag: str, default=None):
    """Remove ``FLAG VALUE`` from the command-line ``args`` and return VALUE (``default`` without it)."""
    if flag not in args:
        return default
    i = args.index(flag)
    value = args[i + 1]
    del args[i : i + 2]
    return value


def pop_workers(args: list, default: int = 2) -> int:
    """Remove ``--workers N`` from the command-line ``args`` and return N (``default`` without it)."""
    return int(pop_option(args, "--workers", default))


if __name__ == "__main__":
    args = sys.argv[1:]
    workers = pop_workers(args)
    if args[0] == "cache":
        cache(*args[1:])
    else:
        sweep(args[1], args[2:] or [""], workers)
