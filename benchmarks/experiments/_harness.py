"""Shared harness of the graph experiments: run a replacement graph builder on the
known-answer shapes (``known``), on named plants (``one P1,P2``) or on a split of the
benchmark data set (``val``, ``test``), with a replacement ``GraphConfig``.

The data set is ``ROOTSCOPE_BENCHMARK`` (default ``data/benchmark``);
``ROOTSCOPE_PATCH="module.NAME=value;..."`` sets module constants first (e.g. the
decomposition's ``rootscope.roots.STRAIGHTNESS_SLACK_DEG``) and ``ROOTSCOPE_TARGET_POINTS``
the contraction's budget. A split's scores are
printed as one JSON line and its report is written to ``<tag>_<split>_<params>.json`` in the
working folder.
"""

import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

import rootscope.evaluation.skeleton as S
import rootscope.graph as G
import rootscope.pipeline as P

DATASET = os.environ.get("ROOTSCOPE_BENCHMARK", "data/benchmark")


def candidate_edges_with_support(nodes, labels, pi, pj, max_len):
    """``graph.candidate_edges`` plus each edge's support: the number of input-neighbour
    pairs that join its two nodes."""
    a, b = labels[pi], labels[pj]
    m = a != b
    a, b = np.minimum(a[m], b[m]), np.maximum(a[m], b[m])
    k = len(nodes)
    key, cnt = np.unique(a.astype(np.int64) * k + b, return_counts=True)
    e = np.stack([key // k, key % k], 1)
    ln = np.linalg.norm(nodes[e[:, 0]] - nodes[e[:, 1]], axis=1)
    ok = ln <= max_len
    return e[ok], ln[ok], cnt[ok]


def graph_start(contracted, pairs, h, cfg):
    """The pipeline's graph up to the gap reconnection: return (spacing, nodes, labels,
    candidate edges, MST, MST + reconnection edges)."""
    spacing = cfg.node_spacing * h
    nodes, labels = G.cluster_nodes(contracted, spacing)
    e, ln = G.candidate_edges(nodes, labels, pairs[0], pairs[1], cfg.tau_d * spacing)
    mst = G.minimum_spanning_forest(len(nodes), e, ln)
    tree = G.reconnect_gaps(nodes, mst, G.node_tangents(nodes, mst), cfg.tau_c * spacing, cfg.tau_t)
    return spacing, nodes, labels, e, mst, tree


def paper_mst(nodes, labels, pairs, cfg, spacing):
    """The pipeline's MST: candidate edges up to tau_d node spacings, weighted by length."""
    e, ln = G.candidate_edges(nodes, labels, pairs[0], pairs[1], cfg.tau_d * spacing)
    return G.minimum_spanning_forest(len(nodes), e, ln)


def paper_reconnect(nodes, mst, tangents, cfg, spacing):
    """The pipeline's gap reconnection (``graph.reconnect_gaps``)."""
    return G.reconnect_gaps(nodes, mst, tangents, cfg.tau_c * spacing, cfg.tau_t)


def builder(make_mst=paper_mst, reconnect=paper_reconnect):
    """Return a replacement of ``graph.build_skeleton_graph`` that differs from it only in
    ``make_mst(nodes, labels, pairs, cfg, spacing)`` (the tree before the gap
    reconnection) and ``reconnect(nodes, mst, tangents, cfg, spacing)``. The loop cut and
    the crossings follow ``cfg.loop_cut`` and ``cfg.crossings`` as in the pipeline (the
    experiments before them ran with both off: ``loop_cut=False, crossings=False``)."""
    def build(contracted, original, pairs, h, up, cfg=None, base_point=None, resolution=None,
              tangents=None, debug=None):
        cfg = cfg or G.GraphConfig()
        spacing = cfg.node_spacing * h
        nodes, labels = G.cluster_nodes(contracted, spacing)
        mst = make_mst(nodes, labels, pairs, cfg, spacing)
        tree = reconnect(nodes, mst, G.node_tangents(nodes, mst), cfg, spacing)
        e, _ = G.candidate_edges(nodes, labels, pairs[0], pairs[1], cfg.tau_d * spacing)
        res = cfg.resolution if cfg.resolution is not None else (resolution or 0.0)
        return G.finish_skeleton_graph(nodes, labels, original, tree, np.vstack([e, tree[len(mst):]]), up, cfg,
                                       spacing, res, base_point)

    return build


def _patch_constants() -> dict:
    """Set module constants from ``ROOTSCOPE_PATCH`` ("module.NAME=value;..."), e.g.
    ``rootscope.roots.STRAIGHTNESS_SLACK_DEG=30``, and return them for the report's tag."""
    import importlib

    out = {}
    for item in filter(None, os.environ.get("ROOTSCOPE_PATCH", "").split(";")):
        name, value = item.split("=")
        mod, attr = name.rsplit(".", 1)
        setattr(importlib.import_module(mod), attr, float(value))
        out[attr] = float(value)
    return out


def skeleton_config() -> dict:
    """``SkeletonConfig`` fields from ``ROOTSCOPE_TARGET_POINTS`` (the contraction's budget)."""
    tp = os.environ.get("ROOTSCOPE_TARGET_POINTS")
    return {"target_points": int(tp)} if tp else {}


def legacy() -> dict:
    """Graph settings of the experiments measured before the loop cut (2026-12-14): no loop
    cut, no crossings step, and the decomposition's straightness slack at 20 degrees.
    Pass as ``run(..., **legacy())`` to reproduce their recorded numbers."""
    import rootscope.roots as R

    R.STRAIGHTNESS_SLACK_DEG = 20.0
    return {"loop_cut": False, "crossings": False}


def run(build, mode: str, tag: str, params: dict, only: str | None = None, **config) -> None:
    """Replace the pipeline's graph builder by ``build`` and the graph settings by ``config``."""
    params = {**params, **_patch_constants(), **skeleton_config()}
    def cfg(**kw):
        return dataclasses.replace(G.GraphConfig(), **config, **kw)

    def run_own_method(method, scan, resolution):
        from rootscope import load

        t0 = time.perf_counter()
        sk = P.skeletonize(load(scan), P.SkeletonConfig(method=method, graph=cfg(resolution=resolution),
                                                        **skeleton_config()))
        return sk.tree, time.perf_counter() - t0

    P.build_skeleton_graph = build
    S.run_own_method = run_own_method
    if mode == "known":
        sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "core"))
        import test_skeleton_known_answers as K

        from rootscope.traits import compute_traits

        for name, f in sorted(K.SHAPES.items()):
            tree = f()
            truth = compute_traits(tree)
            got = P.skeletonize(K.scan(tree), P.SkeletonConfig(graph=cfg(), **skeleton_config())).traits
            print(name, "roots", got.root_count, "of", truth.root_count,
                  "total length ratio", round(got.total_length / truth.total_length, 3),
                  "longest ratio", round(got.longest_root_length / truth.longest_root_length, 3),
                  "angle error", round(got.mean_branching_angle_deg - truth.mean_branching_angle_deg, 1))
        return
    if mode == "one":
        from rootscope import load

        for plant in (only or "").split(","):
            d = Path(DATASET) / plant
            truth, _, res = S.load_truth(d)
            t = P.skeletonize(load(d / "scan.ply"), P.SkeletonConfig(graph=cfg(resolution=res),
                                                                  **skeleton_config())).traits
            print(plant, "longest", round(t.longest_root_length, 1), "true", round(truth["longest_root_length"], 1),
                  "count", t.root_count, "true", truth["root_count"])
        return
    t0 = time.perf_counter()
    rep = S.evaluate_skeleton(DATASET, split=mode, methods=("wlbc",), workers=1)
    m = rep["methods"]["wlbc"]
    print(json.dumps({**params, "split": mode, "rca": m["rca"], "lra": m["lra"], "tla": m["tla"]["all"],
                      "sec": m["seconds"]["all"], "wall": round(time.perf_counter() - t0)}))
    with open(f"{tag}_{mode}_{'_'.join(str(v) for v in params.values())}.json", "w") as fh:
        json.dump(rep, fh)
