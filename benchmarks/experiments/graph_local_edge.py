"""Experiment (issue 4): a local edge limit. Long candidate edges (between tau_s and tau_l
node spacings) are kept only where one end's direction points along the edge (a junction,
a gap along a root), and dropped where both ends run across it (two roots side by side).

Usage: python benchmarks/experiments/graph_local_edge.py NODE_SPACING TAU_SHORT TAU_LONG COS [val|test|known] [both|min]
[--set NAME=VALUE ...] (see _harness.py). Measured results: docs/benchmarks.md.
"""

import numpy as np

from _harness import ARGS, legacy, run
from rootscope.skeleton import Stages
from rootscope.skeleton.edges import candidate_edges, minimum_spanning_forest
from rootscope.skeleton.nodes import node_tangents

ns, ts, tl, c = (float(a) for a in ARGS[:4])
mode = ARGS[4] if len(ARGS) > 4 else "val"
rule = ARGS[5] if len(ARGS) > 5 else "both"  # both: drop if both ends run across


def local_limit_mst(nodes, labels, edges, lengths, contraction, cfg, spacing):
    """The ``spanning_tree`` stage with the local edge limit (module docstring)."""
    pairs = contraction.pairs
    e, ln = candidate_edges(nodes, labels, pairs[0], pairs[1], tl * spacing)
    short = ln <= ts * spacing
    t0 = node_tangents(nodes, minimum_spanning_forest(len(nodes), e[short], ln[short]))
    g = nodes[e[:, 1]] - nodes[e[:, 0]]
    g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
    au = np.abs((t0[e[:, 0]] * g).sum(1))
    av = np.abs((t0[e[:, 1]] * g).sum(1))
    along = (np.maximum(au, av) >= c) if rule == "both" else (np.minimum(au, av) >= c)
    keep = short | along
    return minimum_spanning_forest(len(nodes), e[keep], ln[keep])


if __name__ == "__main__":
    run(
        mode,
        "local",
        {"ns": ns, "ts": ts, "tl": tl, "c": c, "rule": rule},
        None,
        legacy(node_spacing=ns),
        Stages(spanning_tree=local_limit_mst),
    )
