"""Experiment (issue 4): MST edge weights. A loop closed by two touching laterals is cut by the
MST at its longest edge, which can lie on the thick parent's axis (vicia_faba-drought-0005: the
primary is cut at 11.7 cm and rejoined through 2 cm of laterals). Weighting an edge by its
length over its support (the number of input-neighbour pairs joining the two nodes) ** p cuts
loops at the weakest link instead.

Usage: python benchmarks/experiments/graph_weight.py NODE_SPACING TAU_D POWER [val|test|known|one PLANT]
(the benchmark data set from ROOTSCOPE_BENCHMARK, default data/benchmark; results printed
as one JSON line and written to the working folder). Measured results: docs/benchmarks.md.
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

ns, td, pw = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
split = sys.argv[4] if len(sys.argv) > 4 else "val"
only = sys.argv[5] if len(sys.argv) > 5 else None

def candidate_edges(nodes, labels, pi, pj, max_len):
    a, b = labels[pi], labels[pj]
    m = a != b
    a, b = np.minimum(a[m], b[m]), np.maximum(a[m], b[m])
    k = len(nodes)
    key, cnt = np.unique(a.astype(np.int64) * k + b, return_counts=True)
    e = np.stack([key // k, key % k], 1)
    ln = np.linalg.norm(nodes[e[:, 0]] - nodes[e[:, 1]], axis=1)
    ok = ln <= max_len
    return e[ok], ln[ok], cnt[ok]

def build(contracted, original, pairs, h, up, cfg=None, base_point=None, resolution=None,
          tangents=None, debug=None):
    cfg = cfg or G.GraphConfig()
    spacing = cfg.node_spacing * h
    nodes, labels = G.cluster_nodes(contracted, spacing)
    e, ln, sup = candidate_edges(nodes, labels, pairs[0], pairs[1], cfg.tau_d * spacing)
    mst = G.minimum_spanning_forest(len(nodes), e, ln / sup.astype(float) ** pw)
    tang = G.node_tangents(nodes, mst)
    mst = G.reconnect_gaps(nodes, mst, tang, cfg.tau_c * spacing, cfg.tau_t)
    if debug is not None:
        debug["mst"] = G.SkeletonGraph(nodes=nodes, edges=mst, radii=np.zeros(len(nodes)))
    res = cfg.resolution if cfg.resolution is not None else (resolution or 0.0)
    return G.root_tree_graph(nodes, mst, labels, original, up, cfg, spacing, res, base_point)

P.build_skeleton_graph = build
def cfg(**kw):
    return dataclasses.replace(G.GraphConfig(), node_spacing=ns, tau_d=td, **kw)

def run_own_method(method, scan, resolution):
    from rootscope import load
    t0 = time.perf_counter()
    sk = P.skeletonize(load(scan), P.SkeletonConfig(method=method, graph=cfg(resolution=resolution)))
    return sk.tree, time.perf_counter() - t0
S.run_own_method = run_own_method

if split == "known":
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "core"))
    import test_skeleton_known_answers as K

    from rootscope.traits import compute_traits
    for name, f in sorted(K.SHAPES.items()):
        tree = f(); truth = compute_traits(tree)
        got = P.skeletonize(K.scan(tree), P.SkeletonConfig(graph=cfg())).traits
        print(name, got.root_count, truth.root_count, round(got.total_length / truth.total_length, 3),
              round(got.longest_root_length / truth.longest_root_length, 3),
              round(got.mean_branching_angle_deg - truth.mean_branching_angle_deg, 1))
    sys.exit()
if split == "one":
    from rootscope import load
    d = Path(DATASET) / only
    truth, ttree, res = S.load_truth(d)
    t = P.skeletonize(load(d / "scan.ply"), P.SkeletonConfig(graph=cfg(resolution=res))).traits
    print(only, "longest", round(t.longest_root_length, 1), "true", round(truth["longest_root_length"], 1),
          "count", t.root_count, "true", truth["root_count"])
    sys.exit()
t0 = time.perf_counter()
rep = S.evaluate_skeleton(DATASET, split=split, methods=("wlbc",), workers=1)
m = rep["methods"]["wlbc"]
print(json.dumps({"ns": ns, "td": td, "pw": pw, "split": split, "rca": m["rca"], "lra": m["lra"],
                  "tla": m["tla"]["all"], "sec": m["seconds"]["all"], "wall": round(time.perf_counter() - t0)}))
with open(f"weight_{split}_{ns}_{td}_{pw}.json", "w") as fh:
    json.dump(rep, fh)
