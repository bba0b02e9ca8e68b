"""Experiment (issue 4): short edge limit (tau_d) plus a junction rule in the gap reconnection:
a tip whose own direction points at a node of another piece within `jg` node spacings is
joined to it whatever that node's direction (a lateral meets its parent at any angle).

Usage: python benchmarks/experiments/graph_join.py NODE_SPACING TAU_D JOIN_GAP TAU_T [val|test|known|one P1,P2]
(see _harness.py). Measured results: docs/benchmarks.md.
"""
import sys

import numpy as np
import scipy.sparse as sp
from _harness import run
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

import rootscope.graph as G

ns, td, jg, tt = (float(a) for a in sys.argv[1:5])
mode = sys.argv[5] if len(sys.argv) > 5 else "val"
only = sys.argv[6] if len(sys.argv) > 6 else None

def reconnect(nodes, edges, tangents, tau_c, tau_t, join_gap):
    k = len(nodes)
    ncomp, comp = connected_components(
        sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(k, k)), directed=False)
    if ncomp <= 1:
        return edges
    deg = np.bincount(edges.ravel(), minlength=k)
    size = np.bincount(comp, minlength=ncomp)
    real = size[comp] >= G.MIN_PIECE_NODES
    tips = np.flatnonzero((deg <= 1) & real)
    tree = cKDTree(nodes)
    cand = []
    for u in tips:
        for v in tree.query_ball_point(nodes[u], max(tau_c, join_gap)):
            if comp[v] == comp[u] or not real[v]:
                continue
            g = nodes[v] - nodes[u]
            d = np.linalg.norm(g)
            if d == 0:
                cand.append((0.0, u, v)); continue
            ok_t = abs(tangents[u] @ tangents[v]) > tau_t or not tangents[v].any()
            ok_gap = abs(tangents[u] @ g) / d > tau_t or not tangents[u].any()
            ok_j = d <= join_gap and (abs(tangents[u] @ g) / d > tt or not tangents[u].any())
            if (d <= tau_c and ok_t and ok_gap) or ok_j:
                cand.append((d, u, v))
    parent = np.arange(ncomp)
    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]; a = parent[a]
        return a
    extra = []
    for d, u, v in sorted(cand):
        a, b = find(comp[u]), find(comp[v])
        if a != b:
            parent[a] = b; extra.append((u, v))
    return np.vstack([edges, np.array(extra, dtype=np.int64)]) if extra else edges

def build(contracted, original, pairs, h, up, cfg=None, base_point=None, resolution=None,
          tangents=None, debug=None):
    cfg = cfg or G.GraphConfig()
    spacing = cfg.node_spacing * h
    nodes, labels = G.cluster_nodes(contracted, spacing)
    e, ln = G.candidate_edges(nodes, labels, pairs[0], pairs[1], cfg.tau_d * spacing)
    mst = G.minimum_spanning_forest(len(nodes), e, ln)
    tang = G.node_tangents(nodes, mst)
    mst = reconnect(nodes, mst, tang, cfg.tau_c * spacing, cfg.tau_t, jg * spacing)
    res = cfg.resolution if cfg.resolution is not None else (resolution or 0.0)
    return G.root_tree_graph(nodes, mst, labels, original, up, cfg, spacing, res, base_point)


if __name__ == "__main__":
    run(build, mode, "join", {"ns": ns, "td": td, "jg": jg, "tt": tt}, only, node_spacing=ns, tau_d=td)
