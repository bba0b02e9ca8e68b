"""Experiment (issue 4): a local edge limit. Long candidate edges (between tau_s and tau_l
node spacings) are kept only where one end's direction points along the edge (a junction,
a gap along a root), and dropped where both ends run across it (two roots side by side).

Usage: python benchmarks/experiments/graph_local_edge.py NODE_SPACING TAU_SHORT TAU_LONG COS [val|test|known] [both|min]
(see _harness.py). Measured results: docs/benchmarks.md.
"""
import sys

import numpy as np
from _harness import builder, legacy, run

import rootscope.graph as G

ns, ts, tl, c = (float(a) for a in sys.argv[1:5])
mode = sys.argv[5] if len(sys.argv) > 5 else "val"
rule = sys.argv[6] if len(sys.argv) > 6 else "both"  # both: drop if both ends run across

def local_limit_mst(nodes, labels, pairs, cfg, spacing):
    e, ln = G.candidate_edges(nodes, labels, pairs[0], pairs[1], tl * spacing)
    short = ln <= ts * spacing
    t0 = G.node_tangents(nodes, G.minimum_spanning_forest(len(nodes), e[short], ln[short]))
    g = nodes[e[:, 1]] - nodes[e[:, 0]]
    g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
    au = np.abs((t0[e[:, 0]] * g).sum(1))
    av = np.abs((t0[e[:, 1]] * g).sum(1))
    along = (np.maximum(au, av) >= c) if rule == "both" else (np.minimum(au, av) >= c)
    keep = short | along
    return G.minimum_spanning_forest(len(nodes), e[keep], ln[keep])


if __name__ == "__main__":
    run(builder(local_limit_mst), mode, "local", {"ns": ns, "ts": ts, "tl": tl, "c": c, "rule": rule}, None, node_spacing=ns, **legacy())
