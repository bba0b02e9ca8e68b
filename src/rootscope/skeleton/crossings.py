"""Roots continued through a crossing.

A tree cannot take two roots through one node, so where root B crosses root A, B's upper
part ends at a tip beside A and B's lower part leaves A's node as a new lateral: one root
counted twice (sunflower P-deficit-0001: 78 true roots each covered by 2-6 predicted
roots). That lateral is hung from the tip again.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..types import SkeletonGraph
from .arrays import unit
from .config import Crossings, GraphConfig
from .tree import RootedTree, up_path


def crossings_step(graph: SkeletonGraph, cfg: GraphConfig) -> SkeletonGraph:
    """Return the skeleton with crossings continued (the ``crossings`` stage), or ``graph``
    itself when ``cfg.crossings.enabled`` is off."""
    return continue_crossings(graph, cfg.crossings) if cfg.crossings.enabled else graph


def continue_crossings(graph: SkeletonGraph, rule: Crossings | None = None) -> SkeletonGraph:
    """Return the skeleton with each root that ends at a crossing continued through it.

    For each tip (in node order), the laterals leaving junctions near it (within
    ``rule.reach`` x (2 x the tip's radius + a node spacing) + 3 tip radii) are candidates
    when they run on in the tip's direction (cos >= ``rule.min_cos``), start ahead of the
    tip and go on the tip's root better than their junction's root (by ``rule.margin`` in
    cos); the straightest is hung from the tip instead of its junction, unless that would
    hang the tip below it.
    """
    rule = rule or Crossings()
    nodes, radii, k = graph.nodes, graph.radii, len(graph.nodes)
    if k < 3 or not len(graph.edges):
        return graph
    T = RootedTree(k, graph.edges, graph.base)
    parent, children = list(T.parents), T.children  # a list: walked node by node below
    spacing = float(np.median(graph.edge_lengths()))
    tips = [u for u in range(k) if T.alive[u] and not children[u] and parent[u] >= 0]
    juncs = np.array([u for u in range(k) if T.alive[u] and T.degree(u) >= 3], dtype=np.int64)
    if not len(juncs) or not tips:
        return graph

    def back(u, n):
        for _ in range(n):
            if parent[u] < 0:
                break
            u = parent[u]
        return u

    def ahead(x, c, n):  # along the child's main line: the child with most children
        u = c
        for _ in range(n):
            if not children[u]:
                break
            u = children[u][0] if len(children[u]) == 1 else max(children[u], key=lambda w: len(children[w]))
        return unit(nodes[u] - nodes[x])

    kj = cKDTree(nodes[juncs])
    used, moves = set(), []
    for t in tips:
        a = back(t, rule.arc_nodes)
        if a == t:
            continue
        dt = unit(nodes[t] - nodes[a])
        anc = set(up_path(parent, t, k))
        best = None
        for i in kj.query_ball_point(nodes[t], rule.reach * (2 * float(radii[t]) + spacing) + 3 * float(radii[t])):
            x = juncs[i]
            dx = unit(nodes[x] - nodes[back(x, rule.arc_nodes)])
            for c in children[x]:
                if c in anc or c in used:
                    continue
                dc = ahead(x, c, rule.arc_nodes)
                cos = float(dc @ dt)
                if cos < rule.min_cos or float((nodes[c] - nodes[t]) @ dt) <= 0:
                    continue
                if float(dc @ dx) >= cos - rule.margin:
                    continue  # c goes on x's own root at least as straight
                if best is None or cos > best[0]:
                    best = (cos, x, c)
        if best is not None:
            used.add(best[2])
            moves.append((best[1], best[2], t))
    edges = {(min(u, v), max(u, v)) for u, v in graph.edges.tolist()}
    for x, c, t in moves:
        if c in up_path(parent, t, k):
            continue  # an earlier move hung the tip below c
        edges.discard((min(x, c), max(x, c)))
        edges.add((min(t, c), max(t, c)))
        parent[c] = t
    return SkeletonGraph(
        nodes=nodes, edges=np.array(sorted(edges), dtype=np.int64).reshape(-1, 2), radii=radii, base=graph.base
    )
