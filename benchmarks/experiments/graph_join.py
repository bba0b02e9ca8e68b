"""Experiment (issue 4): short edge limit (tau_d) plus a junction rule in the gap reconnection:
a tip whose own direction points at a node of another piece within `jg` node spacings is
joined to it whatever that node's direction (a lateral meets its parent at any angle).

Usage: python benchmarks/experiments/graph_join.py NODE_SPACING TAU_D JOIN_GAP TAU_T [val|test|known|one P1,P2]
[--set NAME=VALUE ...] (see _harness.py). Measured results: docs/benchmarks.md.
"""

from _harness import ARGS, legacy, run
from rootscope.skeleton import Stages
from rootscope.skeleton.edges import gap_pieces, join_pieces, tip_neighbours
from rootscope.skeleton.nodes import node_tangents

ns, td, jg, tt = (float(a) for a in ARGS[:4])
mode = ARGS[4] if len(ARGS) > 4 else "val"
only = ARGS[5] if len(ARGS) > 5 else None


def reconnect_with_junctions(nodes, mst, cfg, spacing):
    """The ``reconnect`` stage (``edges.reconnect_gaps``) plus the junction rule (module docstring)."""
    tangents = node_tangents(nodes, mst)
    tau_c, tau_t, join_gap = cfg.tau_c * spacing, cfg.tau_t, jg * spacing
    comp, ncomp, tips, real = gap_pieces(nodes, mst, cfg.min_piece_nodes)
    if ncomp <= 1:
        return mst
    cand = []
    for u, v, g, d in tip_neighbours(nodes, comp, tips, real, max(tau_c, join_gap)):
        if d == 0:
            cand.append((0.0, u, v))
            continue
        ok_t = abs(tangents[u] @ tangents[v]) > tau_t or not tangents[v].any()
        ok_gap = abs(tangents[u] @ g) / d > tau_t or not tangents[u].any()
        ok_j = d <= join_gap and (abs(tangents[u] @ g) / d > tt or not tangents[u].any())
        if (d <= tau_c and ok_t and ok_gap) or ok_j:
            cand.append((d, u, v))
    return join_pieces(mst, comp, ncomp, cand)


if __name__ == "__main__":
    run(
        mode,
        "join",
        {"ns": ns, "td": td, "jg": jg, "tt": tt},
        only,
        legacy(node_spacing=ns, tau_d=td),
        Stages(reconnect=reconnect_with_junctions),
    )
