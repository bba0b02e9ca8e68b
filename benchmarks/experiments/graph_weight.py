"""Experiment (issue 4): MST edge weights. A loop closed by two touching laterals is cut by the
MST at its longest edge, which can lie on the thick parent's axis (vicia_faba-drought-0005: the
primary is cut at 11.7 cm and rejoined through 2 cm of laterals). Weighting an edge by its
length over its support (the number of input-neighbour pairs joining the two nodes) ** p cuts
loops at the weakest link instead.

Usage: python benchmarks/experiments/graph_weight.py NODE_SPACING TAU_D POWER [val|test|known|one P1,P2]
[--set NAME=VALUE ...] (see _harness.py). Measured results: docs/benchmarks.md.
"""

from _harness import ARGS, legacy, run
from _harness import candidate_edges_with_support as candidate_edges
from rootscope.skeleton import Stages
from rootscope.skeleton.edges import minimum_spanning_forest

ns, td, pw = float(ARGS[0]), float(ARGS[1]), float(ARGS[2])
mode = ARGS[3] if len(ARGS) > 3 else "val"
only = ARGS[4] if len(ARGS) > 4 else None


def weighted_mst(nodes, labels, edges, lengths, contraction, cfg, spacing):
    """The ``spanning_tree`` stage with each edge weighted by length / support ** POWER."""
    pairs = contraction.pairs
    e, ln, sup = candidate_edges(nodes, labels, pairs[0], pairs[1], cfg.tau_d * spacing)
    return minimum_spanning_forest(len(nodes), e, ln / sup.astype(float) ** pw)


if __name__ == "__main__":
    run(
        mode,
        "weight",
        {"ns": ns, "td": td, "pw": pw},
        only,
        legacy(node_spacing=ns, tau_d=td),
        Stages(spanning_tree=weighted_mst),
    )
