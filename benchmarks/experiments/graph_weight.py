"""Experiment (issue 4): MST edge weights. A loop closed by two touching laterals is cut by the
MST at its longest edge, which can lie on the thick parent's axis (vicia_faba-drought-0005: the
primary is cut at 11.7 cm and rejoined through 2 cm of laterals). Weighting an edge by its
length over its support (the number of input-neighbour pairs joining the two nodes) ** p cuts
loops at the weakest link instead.

Usage: python benchmarks/experiments/graph_weight.py NODE_SPACING TAU_D POWER [val|test|known|one P1,P2]
(see _harness.py). Measured results: docs/benchmarks.md.
"""
import sys

from _harness import builder, legacy, run
from _harness import candidate_edges_with_support as candidate_edges

import rootscope.graph as G

ns, td, pw = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
mode = sys.argv[4] if len(sys.argv) > 4 else "val"
only = sys.argv[5] if len(sys.argv) > 5 else None


def weighted_mst(nodes, labels, pairs, cfg, spacing):
    e, ln, sup = candidate_edges(nodes, labels, pairs[0], pairs[1], cfg.tau_d * spacing)
    return G.minimum_spanning_forest(len(nodes), e, ln / sup.astype(float) ** pw)


if __name__ == "__main__":
    run(builder(weighted_mst), mode, "weight", {"ns": ns, "td": td, "pw": pw}, only, node_spacing=ns, tau_d=td, **legacy())
