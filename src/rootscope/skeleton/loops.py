"""Loops where two roots touch: cut again where a growth from the base meets itself.

Where two roots touch or cross, G_0 has a loop that Kruskal cuts at its longest edge, as
likely on a root's own axis as at the contact (vicia_faba-drought-0005: the primary cut
0.13 cm from where it goes on, its lower 18 cm hung from three small laterals). A growth
from the base that pays for each turn (``grow_from_base``) follows every root through the
contact; each large loop is cut again where that growth's two fronts meet.
"""

from __future__ import annotations

import heapq
import math
from itertools import pairwise

import numpy as np

from .config import GraphConfig, LoopCut
from .tree import RootedTree, up_path


def grow_from_base(nodes, edges, base, down, turn, memory=LoopCut.memory):
    """Return (cost, direction, grown edges) of a growth from ``base`` that pays for turns.

    A shortest-path growth (Dijkstra) over the undirected ``edges``, where an edge u -> v
    costs its length plus ``turn`` x (1 - cos a) / 2, a being the angle between the edge
    and the direction the growth arrived at u in (each edge keeps ``memory`` of it; the
    base starts along ``down``). So the growth follows a root through a place where it
    touches another and turns only where nothing goes on straight. ``grown`` holds the
    edge (u, v) by which each node v was reached, in the order reached.
    """
    k = len(nodes)
    lengths = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1)
    adj: list = [[] for _ in range(k)]
    for (u, v), ln in zip(edges.tolist(), lengths.tolist(), strict=True):
        adj[u].append((v, ln))
        adj[v].append((u, ln))
    # plain floats: a heap step on 3-vectors is mostly numpy's per-call overhead
    pos = nodes.tolist()
    direction: list = [None] * k
    direction[base] = [float(c) for c in down]
    cost = [math.inf] * k
    heap = [(0.0, base, -1)]
    grown = []
    keep = 1.0 - memory
    while heap:
        c, v, u = heapq.heappop(heap)
        if cost[v] != math.inf:
            continue
        cost[v] = c
        px, py, pz = pos[v]
        if u >= 0:
            grown.append((u, v))
            ux, uy, uz = pos[u]
            sx, sy, sz = px - ux, py - uy, pz - uz
            sn = max(math.sqrt(sx * sx + sy * sy + sz * sz), 1e-12)
            du = direction[u]
            dx = memory * du[0] + keep * sx / sn
            dy = memory * du[1] + keep * sy / sn
            dz = memory * du[2] + keep * sz / sn
            dn = max(math.sqrt(dx * dx + dy * dy + dz * dz), 1e-12)
            direction[v] = [dx / dn, dy / dn, dz / dn]
        dx, dy, dz = direction[v]
        for w, ln in adj[v]:
            if cost[w] != math.inf:
                continue
            wx, wy, wz = pos[w]
            cos = ((wx - px) * dx + (wy - py) * dy + (wz - pz) * dz) / max(ln, 1e-12)
            heapq.heappush(heap, (c + ln + turn * 0.5 * (1.0 - cos), w, v))
    dirs = np.array([d if d is not None else (0.0, 0.0, 0.0) for d in direction], dtype=np.float64).reshape(k, 3)
    return np.array(cost, dtype=np.float64), dirs, np.array(grown, dtype=np.int64).reshape(-1, 2)


def cut_loops(nodes, tree, candidates, base, up, spacing, radii, cfg: GraphConfig):
    """Return the tree with its large loops re-cut (the ``loops`` stage), or ``tree`` itself
    when ``cfg.loops.enabled`` is off."""
    if not cfg.loops.enabled:
        return tree
    return cut_loops_at_fronts(nodes, tree, candidates, base, up, spacing, radii, cfg.loops)


def cut_loops_at_fronts(nodes, tree, candidates, base, up, spacing, radii=None, rule: LoopCut | None = None):
    """Return the spanning tree ``tree`` with its large loops cut where the growth meets.

    Kruskal cuts a loop of the ``candidates`` at its longest edge; ``grow_from_base``
    follows each root through a contact, so its fronts meet there. Every edge of that
    growth that the tree lacks, that went on within acos(min_cos) of the growth's
    direction, and that closes a loop with more than ``min_steps`` nodes on either side,
    is swapped in for the loop's edge of highest growth cost (where the fronts meet).
    Edges are taken nearest the base first; small loops (the lattice of nodes inside a
    thick root) keep Kruskal's cut, and so do loops that stay within ``min_radii`` x the
    radius of the root above the loop (the median ``radii`` over ``min_steps`` nodes up
    from its top) of the new edge (a junction blob). The result is still a spanning tree.
    """
    rule = rule or LoopCut()
    k = len(nodes)
    cost, direction, grown = grow_from_base(
        nodes, candidates, base, -np.asarray(up, float), rule.turn * spacing, rule.memory
    )
    parent = list(RootedTree(k, tree, base).parents)  # a list: walked node by node below
    in_tree = {(min(u, v), max(u, v)) for u, v in tree.tolist()}
    for u, v in grown[np.argsort(cost[grown[:, 1]], kind="stable")].tolist():
        if (min(u, v), max(u, v)) in in_tree or parent[u] == -2 or parent[v] == -2:
            continue
        g = nodes[v] - nodes[u]
        if float(g @ direction[u]) < rule.min_cos * float(np.linalg.norm(g)):
            continue  # the growth turned here: a lateral leaving, not a root going on
        near = set(up_path(parent, u, rule.min_steps))
        if any(x in near for x in up_path(parent, v, rule.min_steps)):
            continue  # a small loop
        pu, pv = up_path(parent, u, k), up_path(parent, v, k)
        at = {x: i for i, x in enumerate(pu)}
        j = next(i for i, x in enumerate(pv) if x in at)
        loop = pu[: at[pv[j]] + 1] + pv[:j][::-1]  # u ... common ancestor ... v
        if radii is not None:
            # not the new edge's own radii: at a junction it may run on a strand at the
            # surface of a thick root (too thin), at a contact two roots' points mix in
            # (too thick); the stretch of root above the loop gives the root's radius
            top = float(np.median(radii[up_path(parent, pv[j], rule.min_steps)]))
            reach = np.linalg.norm(nodes[loop] - 0.5 * (nodes[u] + nodes[v]), axis=1).max()
            if reach < rule.min_radii * top:
                continue  # the loop stays inside the root's own blob
        x, y = max(pairwise(loop), key=lambda e: min(cost[e[0]], cost[e[1]]))
        in_tree.discard((min(x, y), max(x, y)))
        in_tree.add((min(u, v), max(u, v)))
        # the side cut off below (x, y) now hangs from the new edge: reverse the parent
        # pointers from its end of the new edge up to the cut
        low = x if parent[x] == y else y
        a, b = (u, v) if low in at else (v, u)  # the cut lies on u's side of the loop
        prev, w = b, a
        while True:
            nxt = parent[w]
            parent[w] = prev
            if w == low:
                break
            prev, w = w, nxt
    return np.array(sorted(in_tree), dtype=np.int64).reshape(-1, 2)
