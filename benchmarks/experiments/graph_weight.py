"""Experiment (issue 4): MST edge weights. A loop closed by two touching laterals is cut by the
MST at its longest edge, which can lie on the thick parent's axis (vicia_faba-drought-0005: the
primary is cut at 11.7 cm and rejoined through 2 cm of laterals). Weighting an edge by its
length over its support (the number of input-neighbour pairs joining the two nodes) ** p cuts
loops at the weakest link instead.

Usage: python benchmarks/experiments/graph_weight.py NODE_SPACING TAU_D POWER [val|test|known|one P1,P2]
(see _harness.py). Measured results: docs/benchmarks.md.
"""
import sys

import numpy as np
from _harness import candidate_edges_with_support as candidate_edges
from _harness import run

import rootscope.graph as G

ns, td, pw = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
mode = sys.argv[4] if len(sys.argv) > 4 else "val"
only = sys.argv[5] if len(sys.argv) > 5 else None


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


if __name__ == "__main__":
    run(build, mode, "weight", {"ns": ns, "td": td, "pw": pw}, only, node_spacing=ns, tau_d=td)
