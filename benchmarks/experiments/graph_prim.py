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
[--set NAME=VALUE ...] (see _harness.py). MEMORY (0-1) is how much of the arriving direction each
edge keeps. The grown tree replaces the ``loops`` stage (the tree after the gap reconnection).
TURN > 0 grows by path cost (``skeleton.loops.grow_from_base``, BETA 0) instead of edge cost (Prim),
and adds TURN node spacings x (1 - cos turn) / 2 per edge. GAMMA > 0 then builds Kruskal's tree
again with each edge's length x (1 + GAMMA x (1 - its rise in growth cost / its length)):
edges across the growth (where two fronts meet, or across a thick root) come last.
Runs with the graph of before the loop cut (``legacy()``). Measured on five plants
(``one``), not adopted; the loop cut (``graph.cut_loops_at_fronts``) grew out of the TURN
variant: docs/benchmarks.md.
"""

import heapq
import sys

import numpy as np

from _harness import ARGS, legacy, run
from rootscope.skeleton import Stages
from rootscope.skeleton.edges import minimum_spanning_forest
from rootscope.skeleton.loops import grow_from_base
from rootscope.skeleton.tree import adjacency

beta, memory, turn, gamma = (float(a) for a in ARGS[:4])
if turn > 0 and beta != 0 or gamma > 0 and turn == 0:
    sys.exit("BETA must be 0 when TURN > 0, and GAMMA needs TURN > 0")
mode = ARGS[4] if len(ARGS) > 4 else "val"
only = ARGS[5] if len(ARGS) > 5 else None


def prim_tree(nodes, edges, base, down, beta, memory):
    """Prim's tree from ``base``: a node joins through the edge of least
    ``length * (1 + beta * (1 - cos turn) / 2)``, the turn from the direction the growth
    arrived at the tree node in (each edge keeps ``memory`` of it)."""
    k = len(nodes)
    adj = adjacency(k, edges)
    direction = np.zeros((k, 3))
    direction[base] = down
    done = np.zeros(k, bool)
    heap = [(0.0, base, -1)]
    out = []
    while heap:
        _, v, u = heapq.heappop(heap)
        if done[v]:
            continue
        done[v] = True
        if u >= 0:
            out.append((u, v))
            step = nodes[v] - nodes[u]
            d = memory * direction[u] + (1.0 - memory) * step / max(np.linalg.norm(step), 1e-12)
            direction[v] = d / max(np.linalg.norm(d), 1e-12)
        for w in adj[v]:
            if not done[w]:
                g = nodes[w] - nodes[v]
                ln = float(np.linalg.norm(g))
                c = float(g @ direction[v]) / max(ln, 1e-12)
                heapq.heappush(heap, (ln * (1.0 + beta * 0.5 * (1.0 - c)), w, v))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def grown_tree(nodes, tree, candidates, base, up, spacing, radii, cfg):
    """The ``loops`` stage replaced by the tree grown from the base over the candidate edges
    (plus the gap reconnection's)."""
    all_e = candidates
    down = -np.asarray(up, float)
    if turn > 0:  # the growth by path cost (beta must be 0)
        cost, _, tree = grow_from_base(nodes, all_e, base, down, turn * spacing, memory)
    else:
        tree = prim_tree(nodes, all_e, base, down, beta, memory)
    if gamma > 0:  # Kruskal again, each edge weighted by how little it follows the growth
        ok = np.isfinite(cost[all_e[:, 0]]) & np.isfinite(cost[all_e[:, 1]])
        ee = all_e[ok]
        ll = np.linalg.norm(nodes[ee[:, 0]] - nodes[ee[:, 1]], axis=1)
        rise = np.abs(cost[ee[:, 0]] - cost[ee[:, 1]]) / np.maximum(ll, 1e-12)
        tree = minimum_spanning_forest(len(nodes), ee, ll * (1.0 + gamma * (1.0 - np.minimum(rise, 1.0))))
    return tree


if __name__ == "__main__":
    run(
        mode,
        "prim",
        {"beta": beta, "memory": memory, "turn": turn, "gamma": gamma},
        only,
        legacy(),
        Stages(loops=grown_tree),
    )
