"""Decomposition of a skeleton tree into individual roots (parent/child, order), as RSML does."""

from __future__ import annotations

import numpy as np

from .traits import ANGLE_ARC_RADII
from .types import Root, RootTree, SkeletonGraph

# children whose turn is within this many degrees of the straightest one compete on length
STRAIGHTNESS_SLACK_DEG = 20.0


def _rooted(graph: SkeletonGraph):
    k = len(graph.nodes)
    adj = [[] for _ in range(k)]
    for u, v in graph.edges:
        adj[u].append(v)
        adj[v].append(u)
    parent = np.full(k, -2, dtype=np.int64)
    parent[graph.base] = -1
    order, stack = [graph.base], [graph.base]
    while stack:
        u = stack.pop()
        for v in adj[u]:
            if parent[v] == -2:
                parent[v] = u
                order.append(v)
                stack.append(v)
    children = [[] for _ in range(k)]
    for v in order[1:]:
        children[parent[v]].append(v)
    return parent, children, order


def _walk(nodes, start, first, children, arc):
    """Return the point reached by following ``first`` then longest children for ``arc``."""
    prev, u, s = start, first, 0.0
    while True:
        s += np.linalg.norm(nodes[u] - nodes[prev])
        if s >= arc or not children[u]:
            return nodes[u]
        prev, u = u, children[u][0]


def decompose(graph: SkeletonGraph, units: str = "unknown", up=(0, 0, 1)) -> RootTree:
    """Return the RootTree of a skeleton: each root continues along its straightest child.

    At a branching node, the children whose direction (over an arc of ANGLE_ARC_RADII x
    the node's radius) turns least from the incoming direction, within
    STRAIGHTNESS_SLACK_DEG of the straightest, compete; the one with the longest path
    downstream continues the root, the others start laterals of the next order.
    Roots leaving the base itself are all first-order roots.
    """
    nodes, radii = graph.nodes, graph.radii
    parent, children, order = _rooted(graph)
    k = len(nodes)
    down = np.zeros(k)  # longest path length below each node
    for u in reversed(order):
        for v in children[u]:
            down[u] = max(down[u], down[v] + np.linalg.norm(nodes[v] - nodes[u]))
    for u in range(k):  # longest first, so _walk follows the main path
        children[u].sort(key=lambda v: -(down[v] + np.linalg.norm(nodes[v] - nodes[u])))
    roots: list = []
    down_dir = -np.asarray(up, float) / np.linalg.norm(up)
    # (start node, first node, parent root id, index in parent polyline, order)
    todo = [(graph.base, c, -1, -1, 1) for c in children[graph.base]]
    while todo:
        start, first, par, pnode, ordr = todo.pop(0)
        path = [start, first]
        laterals = []
        while children[path[-1]]:
            u = path[-1]
            kids = children[u]
            if len(kids) == 1:
                path.append(kids[0])
                continue
            arc = max(ANGLE_ARC_RADII * radii[u], 1e-12)
            din = nodes[u] - _walk_back(nodes, parent, u, arc)
            n = np.linalg.norm(din)
            din = din / n if n > 0 else down_dir
            turns = []
            for v in kids:
                dv = _walk(nodes, u, v, children, arc) - nodes[u]
                dv /= max(np.linalg.norm(dv), 1e-12)
                turns.append(np.degrees(np.arccos(np.clip(din @ dv, -1, 1))))
            turns = np.array(turns)
            ok = [v for v, t in zip(kids, turns) if t <= turns.min() + STRAIGHTNESS_SLACK_DEG]
            cont = max(ok, key=lambda v: down[v] + np.linalg.norm(nodes[v] - nodes[u]))
            laterals += [(u, v, len(path) - 1) for v in kids if v != cont]
            path.append(cont)
        rid = len(roots)
        rad = radii[path].copy()
        if len(path) > 1:
            rad[0] = rad[1]  # the start node carries the parent's radius, not this root's
        roots.append(Root(id=rid, points=nodes[path], radii=rad, parent=par, parent_node=pnode,
                          order=ordr))
        todo += [(u, v, rid, idx, ordr + 1) for u, v, idx in laterals]
    return RootTree(roots=roots, units=units, up=np.asarray(up, float), base=nodes[graph.base].copy())


def _walk_back(nodes, parent, u, arc):
    """Return the node an arc length upstream of u (or the base if it comes first)."""
    s, v = 0.0, u
    while parent[v] >= 0 and s < arc:
        s += np.linalg.norm(nodes[v] - nodes[parent[v]])
        v = parent[v]
    return nodes[v]
