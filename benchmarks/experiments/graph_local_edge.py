"""Experiment (issue 4): a local edge limit. Long candidate edges (between tau_s and tau_l
node spacings) are kept only where one end's direction points along the edge (a junction,
a gap along a root), and dropped where both ends run across it (two roots side by side).

Usage: python benchmarks/experiments/graph_local_edge.py NODE_SPACING TAU_SHORT TAU_LONG COS [val|test|known] [both|min]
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

ns, ts, tl, c = (float(a) for a in sys.argv[1:5])
split = sys.argv[5] if len(sys.argv) > 5 else "val"
mode = sys.argv[6] if len(sys.argv) > 6 else "both"   # both: drop if both ends run across

def build(contracted, original, pairs, h, up, cfg=None, base_point=None, resolution=None,
          tangents=None, debug=None):
    cfg = cfg or G.GraphConfig()
    spacing = cfg.node_spacing * h
    nodes, labels = G.cluster_nodes(contracted, spacing)
    e, ln = G.candidate_edges(nodes, labels, pairs[0], pairs[1], tl * spacing)
    short = ln <= ts * spacing
    t0 = G.node_tangents(nodes, G.minimum_spanning_forest(len(nodes), e[short], ln[short]))
    g = nodes[e[:, 1]] - nodes[e[:, 0]]
    g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
    au = np.abs((t0[e[:, 0]] * g).sum(1))
    av = np.abs((t0[e[:, 1]] * g).sum(1))
    along = (np.maximum(au, av) >= c) if mode == "both" else (np.minimum(au, av) >= c)
    keep = short | along
    mst = G.minimum_spanning_forest(len(nodes), e[keep], ln[keep])
    tang = G.node_tangents(nodes, mst)
    mst = G.reconnect_gaps(nodes, mst, tang, cfg.tau_c * spacing, cfg.tau_t)
    res = cfg.resolution if cfg.resolution is not None else (resolution or 0.0)
    return G.root_tree_graph(nodes, mst, labels, original, up, cfg, spacing, res, base_point)

P.build_skeleton_graph = build
orig = G.GraphConfig
def cfg(**kw):
    return dataclasses.replace(orig(), node_spacing=ns, **kw)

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
              round(got.longest_root_length / truth.longest_root_length, 3))
    sys.exit()
t0 = time.perf_counter()
rep = S.evaluate_skeleton(DATASET, split=split, methods=("wlbc",), workers=1)
m = rep["methods"]["wlbc"]
print(json.dumps({"ns": ns, "ts": ts, "tl": tl, "c": c, "mode": mode, "split": split, "rca": m["rca"], "lra": m["lra"],
                  "tla": m["tla"]["all"], "sec": m["seconds"]["all"], "wall": round(time.perf_counter() - t0)}))
with open(f"local_{split}_{ns}_{ts}_{tl}_{c}_{mode}.json", "w") as fh:
    json.dump(rep, fh)
