"""Edges of the skeleton graph (paper Sec. III-C): G_0, its MST and the gap reconnection.

Nodes are joined when any of their points were neighbours in the *input* cloud (the kNN
graph G_0, built before contraction, so that roots which touch only after contraction are
not merged); edges longer than tau_d are dropped. The MST of G_0 is then completed by the
paper's refined edges (distance < tau_c, |t_i^T t_j| > tau_t), used only to join
*separate* pieces, so the result stays a tree (roots do not re-converge).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree
from scipy.spatial import cKDTree

from ..types import Contraction
from .arrays import unique_sorted
from .config import GraphConfig
from .nodes import node_tangents


def candidate_edges(nodes, labels, pi, pj, max_len):
    """Return unique node pairs (E, 2) joined by an input-neighbour pair, no longer than
    max_len, and their lengths (E,)."""
    a, b = labels[pi], labels[pj]
    m = a != b
    a, b = np.minimum(a[m], b[m]), np.maximum(a[m], b[m])
    k = len(nodes)
    key = unique_sorted(a.astype(np.int64) * k + b)
    e = np.stack([key // k, key % k], 1)
    ln = np.linalg.norm(nodes[e[:, 0]] - nodes[e[:, 1]], axis=1)
    return e[ln <= max_len], ln[ln <= max_len]


def minimum_spanning_forest(k, edges, lengths):
    """Return the MST edges (per connected piece) of the weighted node graph."""
    if len(edges) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    w = np.maximum(lengths, 1e-12)
    G = sp.coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(k, k)).tocsr()
    T = minimum_spanning_tree(G).tocoo()
    return np.stack([T.row, T.col], 1).astype(np.int64)


def spanning_tree(nodes, labels, edges, lengths, contraction: Contraction, cfg: GraphConfig, spacing: float):
    """Return the tree before the gap reconnection (the ``spanning_tree`` stage): the MST
    of the candidate edges, weighted by length."""
    return minimum_spanning_forest(len(nodes), edges, lengths)


def reconnect(nodes, tree, cfg: GraphConfig, spacing: float):
    """Return ``tree`` plus the refined edges that join its pieces (the ``reconnect`` stage)."""
    return reconnect_gaps(nodes, tree, node_tangents(nodes, tree), cfg.tau_c * spacing, cfg.tau_t, cfg.min_piece_nodes)


def reconnect_gaps(nodes, edges, tangents, tau_c, tau_t, min_piece_nodes=4):
    """Return edges plus refined edges that join separate pieces (never closing a loop).

    Candidates are pairs closer than tau_c with |t_i^T t_j| > tau_t (the paper's rule),
    where one end is a tip (degree <= 1) whose direction also points at the other node.
    Shortest candidates are taken first, union-find keeps the result a forest.
    """
    comp, ncomp, tips, real = gap_pieces(nodes, edges, min_piece_nodes)
    if ncomp <= 1:
        return edges
    cand = []
    for u, v, g, d in tip_neighbours(nodes, comp, tips, real, tau_c):
        if d == 0:
            cand.append((0.0, u, v))
            continue
        ok_t = abs(tangents[u] @ tangents[v]) > tau_t or not tangents[v].any()
        ok_gap = abs(tangents[u] @ g) / d > tau_t or not tangents[u].any()
        if ok_t and ok_gap:
            cand.append((d, u, v))
    return join_pieces(edges, comp, ncomp, cand)


def tip_neighbours(nodes, comp, tips, real, radius):
    """Yield (u, v, gap vector, its length) for each tip u and each node v of another real
    piece within ``radius`` of it (the pairs a gap reconnection may join)."""
    tree = cKDTree(nodes)
    for u in tips:
        for v in tree.query_ball_point(nodes[u], radius):
            if comp[v] != comp[u] and real[v]:
                g = nodes[v] - nodes[u]
                yield u, v, g, np.linalg.norm(g)


def gap_pieces(nodes, edges, min_piece_nodes=4):
    """Return (piece of each node, number of pieces, tips that may be joined, real-piece mask).

    Pieces of fewer than ``min_piece_nodes`` nodes are outliers that survived cleaning:
    joined one after the other they would draw long straight "roots" across the scan, so
    they take no part; a tip is a node of degree <= 1 of a real piece.
    """
    k = len(nodes)
    ncomp, comp = connected_components(
        sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(k, k)), directed=False
    )
    deg = np.bincount(edges.ravel(), minlength=k)
    size = np.bincount(comp, minlength=ncomp)
    real = size[comp] >= min_piece_nodes
    return comp, ncomp, np.flatnonzero((deg <= 1) & real), real


def join_pieces(edges, comp, ncomp, cand):
    """Return edges plus the candidate ``(distance, u, v)`` pairs, shortest first, that
    join two pieces not yet joined (union-find: the result stays a forest)."""
    parent = np.arange(ncomp)

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    extra = []
    for _d, u, v in sorted(cand):
        a, b = find(comp[u]), find(comp[v])
        if a != b:
            parent[a] = b
            extra.append((u, v))
    if not extra:
        return edges
    return np.vstack([edges, np.array(extra, dtype=np.int64)])
