"""Experiment (issue 4): short edge limit (tau_d) plus a junction rule in the gap reconnection:
a tip whose own direction points at a node of another piece within `jg` node spacings is
joined to it whatever that node's direction (a lateral meets its parent at any angle).

Usage: python benchmarks/experiments/graph_join.py NODE_SPACING TAU_D JOIN_GAP TAU_T [val|test|known|one P1,P2]
(see _harness.py). Measured results: docs/benchmarks.md.
"""
import sys

from _harness import builder, legacy, run

import rootscope.graph as G

ns, td, jg, tt = (float(a) for a in sys.argv[1:5])
mode = sys.argv[5] if len(sys.argv) > 5 else "val"
only = sys.argv[6] if len(sys.argv) > 6 else None

def reconnect_with_junctions(nodes, mst, tangents, cfg, spacing):
    """``graph.reconnect_gaps`` plus the junction rule (module docstring)."""
    tau_c, tau_t, join_gap = cfg.tau_c * spacing, cfg.tau_t, jg * spacing
    comp, ncomp, tips, real = G.gap_pieces(nodes, mst)
    if ncomp <= 1:
        return mst
    cand = []
    for u, v, g, d in G.tip_neighbours(nodes, comp, tips, real, max(tau_c, join_gap)):
        if d == 0:
            cand.append((0.0, u, v))
            continue
        ok_t = abs(tangents[u] @ tangents[v]) > tau_t or not tangents[v].any()
        ok_gap = abs(tangents[u] @ g) / d > tau_t or not tangents[u].any()
        ok_j = d <= join_gap and (abs(tangents[u] @ g) / d > tt or not tangents[u].any())
        if (d <= tau_c and ok_t and ok_gap) or ok_j:
            cand.append((d, u, v))
    return G.join_pieces(mst, comp, ncomp, cand)


if __name__ == "__main__":
    run(builder(reconnect=reconnect_with_junctions), mode, "join", {"ns": ns, "td": td, "jg": jg, "tt": tt}, only, node_spacing=ns, tau_d=td, **legacy())
