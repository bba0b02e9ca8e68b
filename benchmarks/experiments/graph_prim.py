"""Experiment (issue 4): grow the tree from the base, straightest first (turn-aware Prim).

Kruskal's MST cuts every loop at its longest edge. Where two roots touch or cross, the
loop runs down one root, across the contact and back up the other, and its longest edge
is as likely to lie on a root's own axis as at the contact (vicia_faba-drought-0005: the
primary is cut 0.13 cm from where it goes on, and rejoined through 2 cm of laterals).
Here the tree is grown from the base over the same candidate edges (plus the gap
reconnection's), and a node joins through the edge of least
``length * (1 + BETA * (1 - cos turn) / 2)``, the turn taken from the direction in which
the growth arrived at the tree node (an average over the last few edges). A root is
followed through a contact before the growth turns into the other root, so the other root
ends at the contact instead of being cut at a random place of the loop.

Usage: python benchmarks/experiments/graph_prim.py BETA MEMORY TURN GAMMA [val|test|known|one P1,P2]
(see _harness.py). MEMORY (0-1) is how much of the arriving direction each edge keeps.
TURN > 0 grows by path cost (Dijkstra) instead of edge cost (Prim), and adds
TURN node spacings x (1 - cos turn) / 2 per edge. GAMMA > 0 then builds Kruskal's tree
again with each edge's length x (1 + GAMMA x (1 - its rise in growth cost / its length)):
edges across the growth (where two fronts meet, or across a thick root) come last.
Runs with the graph of before the loop cut (``legacy()``). Measured on five plants
(``one``), not adopted; the loop cut (``graph.cut_loops_at_fronts``) grew out of the TURN
variant: docs/benchmarks.md.
"""
import heapq
import sys

import numpy as np
from _harness import legacy, run

import rootscope.graph as G

if __name__ == "__main__":
    beta, memory, turn, gamma = (float(a) for a in sys.argv[1:5])
    mode = sys.argv[5] if len(sys.argv) > 5 else "val"
    only = sys.argv[6] if len(sys.argv) > 6 else None


def turn_aware_tree(nodes, edges, lengths, base, down, beta, memory, turn=0.0):
    """Return the tree edges grown from ``base`` over the undirected candidate ``edges``."""
    k = len(nodes)
    adj = [[] for _ in range(k)]
    for (u, v), ln in zip(edges.tolist(), lengths.tolist()):
        adj[u].append((v, ln))
        adj[v].append((u, ln))
    direction = np.zeros((k, 3))
    direction[base] = down
    done = np.zeros(k, bool)
    heap = [(0.0, base, -1)]
    out = []
    cost = np.full(k, np.inf)
    while heap:
        key, v, u = heapq.heappop(heap)
        if done[v]:
            continue
        done[v] = True
        cost[v] = key
        base_cost = key if turn > 0 else 0.0  # turn > 0: path costs (Dijkstra), else Prim
        if u >= 0:
            out.append((u, v))
            step = nodes[v] - nodes[u]
            step /= max(np.linalg.norm(step), 1e-12)
            d = memory * direction[u] + (1.0 - memory) * step
            direction[v] = d / max(np.linalg.norm(d), 1e-12)
        dv = direction[v]
        pv = nodes[v]
        for w, ln in adj[v]:
            if done[w]:
                continue
            g = nodes[w] - pv
            c = float(g @ dv) / max(ln, 1e-12)
            heapq.heappush(heap, (base_cost + ln * (1.0 + beta * 0.5 * (1.0 - c)) + turn * 0.5 * (1.0 - c), w, v))
    return np.array(out, dtype=np.int64).reshape(-1, 2), cost, direction


def build(contracted, original, pairs, h, up, cfg=None, base_point=None, resolution=None,
          tangents=None, debug=None):
    cfg = cfg or G.GraphConfig()
    spacing = cfg.node_spacing * h
    nodes, labels = G.cluster_nodes(contracted, spacing)
    e, ln = G.candidate_edges(nodes, labels, pairs[0], pairs[1], cfg.tau_d * spacing)
    mst = G.minimum_spanning_forest(len(nodes), e, ln)
    full = G.reconnect_gaps(nodes, mst, G.node_tangents(nodes, mst), cfg.tau_c * spacing, cfg.tau_t)
    extra = full[len(mst):]
    k = len(nodes)
    base = G.choose_base(nodes, full, labels, original, up, base_point)
    all_e = np.vstack([e, extra]) if len(extra) else e
    all_l = np.linalg.norm(nodes[all_e[:, 0]] - nodes[all_e[:, 1]], axis=1)
    tree, cost, _ = turn_aware_tree(nodes, all_e, all_l, base, -np.asarray(up, float), beta, memory, turn * spacing)
    if gamma > 0:  # Kruskal again, each edge weighted by how little it follows the growth
        ok = np.isfinite(cost[all_e[:, 0]]) & np.isfinite(cost[all_e[:, 1]])
        ee, ll = all_e[ok], all_l[ok]
        rise = np.abs(cost[ee[:, 0]] - cost[ee[:, 1]]) / np.maximum(ll, 1e-12)
        tree = G.minimum_spanning_forest(k, ee, ll * (1.0 + gamma * (1.0 - np.minimum(rise, 1.0))))
    res = cfg.resolution if cfg.resolution is not None else (resolution or 0.0)
    return G.root_tree_graph(nodes, tree, labels, original, up, cfg, spacing, res, base=base)


if __name__ == "__main__":
    run(build, mode, "prim", {"beta": beta, "memory": memory, "turn": turn, "gamma": gamma}, only, **legacy())
