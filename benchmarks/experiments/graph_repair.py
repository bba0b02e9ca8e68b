"""Experiment (issue 4): loop repair after the MST, for the tap roots the MST cuts where two
laterals touch (docs/benchmarks.md, "Where the longest root breaks").

A candidate edge the MST left out, no longer than 2 node spacings, is a broken axis when its
tree path is a long detour (longer than R x the edge and than P node spacings) and the edge
runs along the root at both ends (|t . e| >= C, t the node's axis from the contraction's
point tangents). It then replaces the least supported edge of the detour (support: the
number of input-neighbour pairs joining two nodes) when that one has under F x its support.
Detours that share nodes are settled over up to 3 rounds.

Usage: python benchmarks/experiments/graph_repair.py R P C F [val|test|known|one P1,P2]
[--set NAME=VALUE ...] (see _harness.py). Measured results: docs/benchmarks.md.
"""

import numpy as np

from _harness import ARGS, legacy, run
from _harness import candidate_edges_with_support as candidate_edges
from rootscope.skeleton import Stages
from rootscope.skeleton.edges import minimum_spanning_forest
from rootscope.skeleton.tree import RootedTree

R, PS, C, F = (float(a) for a in ARGS[:4])
mode = ARGS[4] if len(ARGS) > 4 else "val"
only = ARGS[5] if len(ARGS) > 5 else None


def node_axes(labels, t, k):
    """Per node, the principal direction of its points' (unsigned) tangents ``t``."""
    M = np.zeros((k, 3, 3))
    for i in range(3):
        for j in range(3):
            M[:, i, j] = np.bincount(labels, t[:, i] * t[:, j], k)
    return np.linalg.eigh(M)[1][:, :, 2]


def _rooted(nodes, tree):
    """Return (parent, distance from the piece's root, piece, depth) of every node, each
    piece of the forest rooted at its lowest node index."""
    k = len(nodes)
    T = RootedTree.forest(k, np.array(sorted(tree), dtype=np.int64).reshape(-1, 2))
    par, dist, comp, depth = np.full(k, -1), np.zeros(k), np.full(k, -1), np.zeros(k, int)
    for v in T.order:
        u = T.parent[v]
        if u < 0:
            comp[v] = v
            continue
        comp[v], par[v], depth[v] = comp[u], u, depth[u] + 1
        dist[v] = dist[u] + np.linalg.norm(nodes[v] - nodes[u])
    return par, dist, comp, depth


def _tree_path(par, depth, a, b):
    u, v, pu, pv = a, b, [a], [b]
    while depth[u] > depth[v]:
        u = par[u]
        pu.append(u)
    while depth[v] > depth[u]:
        v = par[v]
        pv.append(v)
    while u != v:
        u, v = par[u], par[v]
        pu.append(u)
        pv.append(v)
    return pu + pv[-2::-1], u


def repair(nodes, labels, tangents, e, ln, sup, mst, spacing, rounds=3):
    k = len(nodes)
    support = {(int(a), int(b)): int(s) for (a, b), s in zip(e, sup, strict=True)}
    tree = {(min(int(a), int(b)), max(int(a), int(b))) for a, b in mst}
    axes = node_axes(labels, tangents, k)
    for _ in range(rounds):
        par, dist, comp, depth = _rooted(nodes, tree)
        cand = []
        for (a, b), length, s in zip(e, ln, sup, strict=True):
            a, b = int(a), int(b)
            if (a, b) in tree or comp[a] != comp[b] or length > 2 * spacing:
                continue
            g = (nodes[b] - nodes[a]) / max(length, 1e-12)
            if abs(axes[a] @ g) < C or abs(axes[b] @ g) < C:
                continue
            path, top = _tree_path(par, depth, a, b)
            detour = dist[a] + dist[b] - 2 * dist[top]
            if detour < R * length or detour < PS * spacing:
                continue
            steps = [(min(path[i], path[i + 1]), max(path[i], path[i + 1])) for i in range(len(path) - 1)]
            weak = min(steps, key=lambda x: support.get(x, 1))
            if support.get(weak, 1) < F * s:
                cand.append((detour - length, (a, b), weak, set(path)))
        used = set()
        for _, add, cut, path in sorted(cand, key=lambda c: -c[0]):
            if not path & used:
                used |= path
                tree.discard(cut)
                tree.add(add)
        if not cand:
            break
    return np.array(sorted(tree), dtype=np.int64).reshape(-1, 2)


def repaired_mst(nodes, labels, edges, lengths, contraction, cfg, spacing):
    """The ``spanning_tree`` stage followed by the loop repair (module docstring)."""
    pairs = contraction.pairs
    e, ln, sup = candidate_edges(nodes, labels, pairs[0], pairs[1], cfg.tau_d * spacing)
    return repair(nodes, labels, contraction.tangents, e, ln, sup, minimum_spanning_forest(len(nodes), e, ln), spacing)


if __name__ == "__main__":
    run(mode, "repair", {"R": R, "P": PS, "C": C, "F": F}, only, legacy(), Stages(spanning_tree=repaired_mst))
