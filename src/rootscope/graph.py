"""Skeleton graph from contracted points (paper Sec. III-C), as a loop-free tree at the base.

Stages, each callable alone:

1. ``cluster_nodes``: contracted points are grouped into skeleton nodes on a grid of
   ``node_spacing`` (so node count follows root length, not point count).
2. ``candidate_edges``: nodes are joined when any of their points were neighbours in the
   *input* cloud (the kNN graph G_0, built before contraction so that roots which touch
   only after contraction are not merged); edges longer than tau_d are dropped.
3. ``minimum_spanning_forest`` then ``reconnect_gaps``: the MST of G_0, and the paper's
   refined edges (distance < tau_c, |t_i^T t_j| > tau_t) used only to join *separate*
   pieces, so the result stays a tree (roots do not re-converge).
4. ``cut_loops_at_fronts``: where two roots touch or cross, G_0 has a loop that Kruskal
   cuts at its longest edge, as likely on a root's own axis as at the contact. A growth
   from the base that pays for each turn (``grow_from_base``) follows every root through
   the contact; each large loop is cut again where that growth's two fronts meet.
5. ``root_tree_graph``: keep the piece holding the base, orient it, smooth it, estimate
   radii from the input points, extend tips to the end of their points, and prune spurs
   by the visibility rule (a tip branch shorter than 3 x its parent's radius is a bump).
6. ``continue_crossings``: a tree cannot take two roots through one node, so a root
   crossing another ends at a tip beside it, and its far part hangs from the other root
   as a new lateral; that lateral is hung from the tip again.

Base (the paper takes the highest point): the base is the highest node of a thick stretch
of root above the system's horizontal middle (``_choose_base_profile``): a lateral rising
above the seed, and the tip blob it ends in, no longer become the base, nor does a fibrous
root's tip at the edge of the system (validation split: LRA < 100 roots 0.93 -> 0.96,
100-500 roots 0.86 -> 0.90, RCA unchanged).

Lengths in the config are in units of ``h`` (median nearest-neighbour spacing of the input).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree
from scipy.spatial import cKDTree

from .errors import RootscopeError
from .traits import VISIBILITY_PARENT_RADII, VISIBILITY_RESOLUTIONS
from .types import SkeletonGraph

# Pruning and tip rules, in radii of the parent (or of the tip's own root) unless noted:
# a root's unbranched apical zone, in multiples of the visibility limit (see _is_tip_fork)
APICAL_ZONE = 2.0
# two short terminal siblings whose tips lie this close are one split tip
FORK_SPREAD_RADII = 2.5
# a branch whose tip stays this close to its parent's nodes never left the parent's tube
PROTRUSION_RADII = 1.5
# the spur margin (one node spacing) is capped at this many parent radii: a junction blob
# is about as long as its parent is thick, and on thin roots a whole node spacing would
# hide the short laterals that the visibility rule counts
SPUR_MARGIN_RADII = 1.0
# while judging spurs a tip may reach this much further (a junction blob must not grow
# into a root); a surviving tip then goes to the end of its own points, up to FINAL_...
TIP_EXTENSION_RADII = 1.5
FINAL_EXTENSION_RADII = 4.0
# gap reconnection only joins pieces with at least this many nodes
MIN_PIECE_NODES = 4
# the base is searched among end nodes in this top fraction of the height (see _choose_base)
BASE_BAND = 0.05
# the base from the radius profile of whole roots (see _choose_base_profile); "band" is
# the former rule (_choose_base), kept for comparison
BASE_RULE = "profile"
BASE_PROFILE_BAND = 0.25
BASE_PROFILE_ARC = 0.05
BASE_THICK = 0.8
# the growth from the base (see grow_from_base, cut_loops_at_fronts): a full turn costs
# LOOP_TURN node spacings of path, each edge keeps LOOP_MEMORY of the arriving direction;
# loops with at most LOOP_MIN_STEPS nodes on either side (the node lattice inside a thick
# root) keep Kruskal's cut; a loop is re-cut only where the growth went on within
# acos(LOOP_MIN_COS) of its direction (a root going on, not a lateral leaving)
LOOP_TURN = 100.0
LOOP_MEMORY = 0.7
LOOP_MIN_STEPS = 8
LOOP_MIN_COS = 0.5
# ... and loops that stay within LOOP_MIN_RADII x the radius of the root above the loop of
# the new edge (the blob where a lateral leaves a thick root) keep it too
LOOP_MIN_RADII = 3.0
# a crossing (see continue_crossings): the lateral's junction lies within CROSS_REACH x
# (2 x the tip's radius + a node spacing) + 3 tip radii of the tip, its direction over
# CROSS_ARC_NODES nodes is within acos(CROSS_MIN_COS) of the tip's, and it goes on the
# tip's root better, by CROSS_MARGIN in cos, than its junction's root
CROSS_REACH = 1.0
CROSS_MIN_COS = 0.85
CROSS_ARC_NODES = 6
CROSS_MARGIN = 0.1


@dataclass
class GraphConfig:
    """Settings of graph construction and pruning.

    Parameters
    ----------
    node_spacing : float, default 2.5
        Grid size for grouping contracted points into nodes, in units of h.
    tau_d : float, default 3.0
        Edges of G_0 longer than tau_d x node_spacing are removed.
    tau_c : float, default 8.0
        Gap reconnection: largest gap bridged, in units of node_spacing.
    tau_t : float, default 0.7
        Gap reconnection: least |t_i^T t_j| between the two ends' directions.
    smooth_iterations : int, default 10
        Laplacian smoothing passes over chain nodes (junctions and tips stay fixed).
    min_root_length : float, default 0.0
        Absolute floor on a root's length (cloud units), on top of the visibility rule.
    resolution : float or None, default None
        Scanner resolution (cloud units); None takes the input's voxel size.
    spur_margin : float, default 1.0
        Extra length, in node spacings, a tip branch needs beyond the visibility rule.
    loop_cut : bool, default True
        Re-cut the MST's large loops where the growth from the base meets
        (``cut_loops_at_fronts``); False keeps the paper's plain MST.
    crossings : bool, default True
        Let a root that ends beside another go on as the lateral that leaves there in its
        direction (``continue_crossings``).
    """

    node_spacing: float = 2.5
    tau_d: float = 3.0
    tau_c: float = 8.0
    tau_t: float = 0.7
    smooth_iterations: int = 10
    min_root_length: float = 0.0
    resolution: float | None = None
    spur_margin: float = 1.0
    loop_cut: bool = True
    crossings: bool = True


# --------------------------------------------------------------------------- 1-3


def cluster_nodes(contracted: np.ndarray, spacing: float):
    """Return (node positions (K, 3), label of each point (N,))."""
    key = np.floor((contracted - contracted.min(0)) / spacing).astype(np.int64)
    dims = key.max(0) + 1
    flat = (key[:, 0] * dims[1] + key[:, 1]) * dims[2] + key[:, 2]
    _, labels = np.unique(flat, return_inverse=True)
    labels = labels.ravel()
    k = labels.max() + 1
    cnt = np.bincount(labels, minlength=k).astype(np.float64)
    nodes = np.stack([np.bincount(labels, contracted[:, a], k) for a in range(3)], 1) / cnt[:, None]
    return nodes, labels


def candidate_edges(nodes, labels, pi, pj, max_len):
    """Return unique node pairs (E, 2) joined by an input-neighbour pair, no longer than max_len."""
    a, b = labels[pi], labels[pj]
    m = a != b
    a, b = np.minimum(a[m], b[m]), np.maximum(a[m], b[m])
    k = len(nodes)
    key = np.unique(a.astype(np.int64) * k + b)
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


def _adjacency(k, edges):
    adj = [[] for _ in range(k)]
    for u, v in edges:
        adj[u].append(v)
        adj[v].append(u)
    return adj


def node_tangents(nodes, edges):
    """Return a unit direction per node from its graph neighbours (PCA of node + neighbours)."""
    k = len(nodes)
    t = np.zeros((k, 3))
    if len(edges) == 0:
        return t
    u, v = np.concatenate([edges[:, 0], edges[:, 1]]), np.concatenate([edges[:, 1], edges[:, 0]])
    cnt = 1.0 + np.bincount(u, minlength=k)
    s1 = nodes + np.stack([np.bincount(u, nodes[v, a], k) for a in range(3)], 1)
    outer = nodes[:, :, None] * nodes[:, None, :]
    s2 = outer.copy()
    ov = outer[v]
    for a in range(3):
        for b in range(3):
            s2[:, a, b] += np.bincount(u, ov[:, a, b], k)
    mean = s1 / cnt[:, None]
    cov = s2 / cnt[:, None, None] - mean[:, :, None] * mean[:, None, :]
    has = cnt > 1
    t[has] = np.linalg.eigh(cov[has])[1][:, :, 2]
    return t


def reconnect_gaps(nodes, edges, tangents, tau_c, tau_t):
    """Return edges plus refined edges that join separate pieces (never closing a loop).

    Candidates are pairs closer than tau_c with |t_i^T t_j| > tau_t (the paper's rule),
    where one end is a tip (degree <= 1) whose direction also points at the other node.
    Shortest candidates are taken first, union-find keeps the result a forest.
    """
    comp, ncomp, tips, real = gap_pieces(nodes, edges)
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


def gap_pieces(nodes, edges):
    """Return (piece of each node, number of pieces, tips that may be joined, real-piece mask).

    Pieces of a node or two (fewer than MIN_PIECE_NODES) are outliers that survived
    cleaning: joined one after the other they would draw long straight "roots" across
    the scan, so they take no part; a tip is a node of degree <= 1 of a real piece.
    """
    k = len(nodes)
    ncomp, comp = connected_components(
        sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(k, k)), directed=False)
    deg = np.bincount(edges.ravel(), minlength=k)
    size = np.bincount(comp, minlength=ncomp)
    real = size[comp] >= MIN_PIECE_NODES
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
    for d, u, v in sorted(cand):
        a, b = find(comp[u]), find(comp[v])
        if a != b:
            parent[a] = b
            extra.append((u, v))
    if not extra:
        return edges
    return np.vstack([edges, np.array(extra, dtype=np.int64)])


# --------------------------------------------------------------------------- 4


def grow_from_base(nodes, edges, base, down, turn, memory=LOOP_MEMORY):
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
    adj = [[] for _ in range(k)]
    for (u, v), ln in zip(edges.tolist(), lengths.tolist()):
        adj[u].append((v, ln))
        adj[v].append((u, ln))
    direction = np.zeros((k, 3))
    direction[base] = down
    cost = np.full(k, np.inf)
    heap = [(0.0, base, -1)]
    grown = []
    while heap:
        c, v, u = heapq.heappop(heap)
        if np.isfinite(cost[v]):
            continue
        cost[v] = c
        if u >= 0:
            grown.append((u, v))
            step = nodes[v] - nodes[u]
            d = memory * direction[u] + (1.0 - memory) * step / max(np.linalg.norm(step), 1e-12)
            direction[v] = d / max(np.linalg.norm(d), 1e-12)
        dv, pv = direction[v], nodes[v]
        for w, ln in adj[v]:
            if np.isfinite(cost[w]):
                continue
            cos = float((nodes[w] - pv) @ dv) / max(ln, 1e-12)
            heapq.heappush(heap, (c + ln + turn * 0.5 * (1.0 - cos), w, v))
    return cost, direction, np.array(grown, dtype=np.int64).reshape(-1, 2)


def _up(parent, u, limit):
    """Return u and its ancestors, at most ``limit`` steps up."""
    out = [u]
    while parent[out[-1]] >= 0 and len(out) <= limit:
        out.append(parent[out[-1]])
    return out


def cut_loops_at_fronts(nodes, tree, candidates, base, up, spacing, radii=None, min_steps=None,
                        min_cos=None, turn=None, memory=None, min_radii=None):
    """Return the spanning tree ``tree`` with its large loops cut where the growth meets.

    Kruskal cuts a loop of the ``candidates`` at its longest edge. Where two roots touch,
    the loop runs down one root, across the contact and along the other, and that edge
    is as likely to lie on a root's own axis (vicia_faba-drought-0005: the primary cut
    0.13 cm from where it goes on, its lower 18 cm hung from three small laterals).
    ``grow_from_base`` follows each root through the contact, so its fronts meet there.
    Every edge of that growth that the tree lacks, that went on within acos(min_cos) of
    the growth's direction, and that closes a loop with more than ``min_steps`` nodes on
    either side, is swapped in for the loop's edge of highest growth cost (where the
    fronts meet). Edges are taken nearest the base first; small loops (the lattice of
    nodes inside a thick root) keep Kruskal's cut, and so do loops that stay within
    ``min_radii`` x the radius of the root above the loop (the median ``radii`` over
    ``min_steps`` nodes up from its top) of the new edge (a junction blob). The result is
    still a spanning tree. Settings left None take the module's LOOP_* values.
    """
    min_steps = LOOP_MIN_STEPS if min_steps is None else min_steps
    min_cos = LOOP_MIN_COS if min_cos is None else min_cos
    turn = LOOP_TURN if turn is None else turn
    memory = LOOP_MEMORY if memory is None else memory
    min_radii = LOOP_MIN_RADII if min_radii is None else min_radii
    k = len(nodes)
    cost, direction, grown = grow_from_base(nodes, candidates, base, -np.asarray(up, float), turn * spacing,
                                            memory)
    parent = _Tree(k, tree, base).parent.copy()
    in_tree = {(min(u, v), max(u, v)) for u, v in tree.tolist()}
    for u, v in grown[np.argsort(cost[grown[:, 1]], kind="stable")].tolist():
        if (min(u, v), max(u, v)) in in_tree or parent[u] == -2 or parent[v] == -2:
            continue
        g = nodes[v] - nodes[u]
        if float(g @ direction[u]) < min_cos * float(np.linalg.norm(g)):
            continue  # the growth turned here: a lateral leaving, not a root going on
        near = set(_up(parent, u, min_steps))
        if any(x in near for x in _up(parent, v, min_steps)):
            continue  # a small loop
        pu, pv = _up(parent, u, k), _up(parent, v, k)
        at = {x: i for i, x in enumerate(pu)}
        j = next(i for i, x in enumerate(pv) if x in at)
        loop = pu[:at[pv[j]] + 1] + pv[:j][::-1]  # u ... common ancestor ... v
        if radii is not None:
            # not the new edge's own radii: at a junction it may run on a strand at the
            # surface of a thick root (too thin), at a contact two roots' points mix in
            # (too thick); the stretch of root above the loop gives the root's radius
            top = float(np.median(radii[_up(parent, pv[j], min_steps)]))
            reach = np.linalg.norm(nodes[loop] - 0.5 * (nodes[u] + nodes[v]), axis=1).max()
            if reach < min_radii * top:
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


# --------------------------------------------------------------------------- 5


class _Tree:
    """A rooted tree over node indices with parent pointers and child lists."""

    def __init__(self, k, edges, base):
        self.adj = _adjacency(k, edges)
        self.parent = np.full(k, -2, dtype=np.int64)
        self.parent[base] = -1
        order = [base]
        stack = [base]
        while stack:
            u = stack.pop()
            for v in self.adj[u]:
                if self.parent[v] == -2:
                    self.parent[v] = u
                    order.append(v)
                    stack.append(v)
        self.order = order  # parents before children
        self.alive = self.parent != -2
        self.children = [[] for _ in range(k)]
        for v in order[1:]:
            self.children[self.parent[v]].append(v)
        self.base = base

    def degree(self, u):
        return len(self.children[u]) + (self.parent[u] >= 0)

    def edges(self):
        return np.array([(self.parent[v], v) for v in self.order if self.parent[v] >= 0],
                        dtype=np.int64).reshape(-1, 2)


def _choose_base(nodes, comp_nodes, up, base_point, radii):
    """Return the base node: nearest to ``base_point``, else the top of the thickest root.

    The highest node alone is fragile: a shallow lateral that grows slightly upwards
    ends above the seed. So among the end nodes in the top band (BASE_BAND of the height,
    or 5 median radii if more), the one whose neighbourhood is thickest is the base.
    """
    if base_point is not None:
        return comp_nodes[np.argmin(np.linalg.norm(nodes[comp_nodes] - base_point, axis=1))]
    h = nodes[comp_nodes] @ up
    band = max(BASE_BAND * (h.max() - h.min()), 5.0 * float(np.median(radii[comp_nodes])))
    cand = comp_nodes[h >= h.max() - band]
    tree = cKDTree(nodes[comp_nodes])
    thick = [np.median(radii[comp_nodes[tree.query_ball_point(nodes[c], 3.0 * max(radii[c], 1e-12))]])
             for c in cand]
    best = float(np.max(thick))
    # the highest of the candidates that are (nearly) as thick as the thickest
    ok = cand[np.asarray(thick) >= 0.8 * best]
    return ok[np.argmax(nodes[ok] @ up)]


def _choose_base_profile(nodes, edges, comp_nodes, up, radii):
    """Return the base node from the radius profile of whole roots (see the module docstring).

    The former rule (``_choose_base``) looks only at end nodes in a thin top band and at
    a neighbourhood of a few radii, so a lateral that rises above the seed (its tip blob
    as thick as the primary) or a primary whose top is not an end node (a lateral leaves
    at the seed and continues it upwards) gave the wrong base. Here every node in the top
    BASE_PROFILE_BAND of the height is a candidate; its thickness is the median radius of
    the nodes within BASE_PROFILE_ARC x the height along the graph (a stretch of root
    well past junction and tip blobs). Among the candidates at least BASE_THICK x as
    thick as the thickest, the base is the one highest above the root system's
    horizontal middle (height minus horizontal distance from the median of the nodes):
    on a fibrous system, whose roots are all about as thick, a rising root's tip lies at
    the edge of the system and the crown above its middle.
    """
    from scipy.sparse.csgraph import dijkstra

    k = len(nodes)
    h = nodes @ up
    hc = h[comp_nodes]
    height = float(hc.max() - hc.min())
    cand = comp_nodes[hc >= hc.max() - BASE_PROFILE_BAND * height]
    w = np.maximum(np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1), 1e-12)
    G = sp.coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(k, k)).tocsr()
    arc = BASE_PROFILE_ARC * height
    thick = np.empty(len(cand))
    for a in range(0, len(cand), 256):  # in chunks, so the distance matrix stays small
        dist = dijkstra(G, directed=False, indices=cand[a:a + 256], limit=arc)
        for i, row in enumerate(dist):
            thick[a + i] = np.median(radii[np.isfinite(row)])
    ok = cand[thick >= BASE_THICK * thick.max()]
    flat = nodes - np.outer(h, up)  # horizontal positions
    mid = np.median(flat[comp_nodes], axis=0)
    score = h[ok] - np.linalg.norm(flat[ok] - mid, axis=1)
    return ok[np.argmax(score)]


def estimate_radii(nodes, tangents, labels, original):
    """Return per-node median distance of its input points to the node's axis line."""
    d = original - nodes[labels]
    t = tangents[labels]
    r = np.linalg.norm(d - (d * t).sum(1, keepdims=True) * t, axis=1)
    k = len(nodes)
    order = np.lexsort((r, labels))  # by node, then by distance
    starts = np.searchsorted(labels[order], np.arange(k))
    cnt = np.bincount(labels, minlength=k)
    out = np.zeros(k)
    has = cnt > 0
    lo = order[starts[has] + (cnt[has] - 1) // 2]
    hi = order[starts[has] + cnt[has] // 2]
    out[has] = 0.5 * (r[lo] + r[hi])
    return out


def choose_base(nodes, edges, labels, original, up, base_point=None, radii=None) -> int:
    """Return the base node of the piece with most input points (stray pieces are noise):
    the node nearest ``base_point`` if given, else by the radius profile (module docstring).
    ``radii``: the nodes' radii on this tree, if already estimated."""
    k = len(nodes)
    _, comp = connected_components(
        sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(k, k)), directed=False)
    npts = np.bincount(comp[labels], minlength=comp.max() + 1)
    keep_nodes = np.flatnonzero(comp == np.argmax(npts))
    pre_radii = radii if radii is not None else estimate_radii(nodes, node_tangents(nodes, edges), labels, original)
    if base_point is None and BASE_RULE == "profile" and len(edges):
        return int(_choose_base_profile(nodes, edges, keep_nodes, up, pre_radii))
    return int(_choose_base(nodes, keep_nodes, up, base_point, pre_radii))


def root_tree_graph(nodes, edges, labels, original, up, cfg: GraphConfig, spacing: float,
                    resolution: float, base_point=None, base=None) -> SkeletonGraph:
    """Return the pruned, tip-extended skeleton tree of the piece that holds the base
    (``base``, a node index, else ``choose_base``)."""
    k = len(nodes)
    if base is None:
        base = choose_base(nodes, edges, labels, original, up, base_point)
    T = _Tree(k, edges, base)
    nodes = nodes.copy()
    _smooth(T, nodes, cfg.smooth_iterations)
    tang = node_tangents(nodes, T.edges())
    radii = estimate_radii(nodes, tang, labels, original)
    members = _members(labels, k)
    _prune_spurs(T, nodes, radii, members, original,
                 max(VISIBILITY_RESOLUTIONS * resolution, cfg.min_root_length),
                 margin=cfg.spur_margin * spacing)
    for u in [u for u in T.order if T.alive[u] and T.degree(u) == 1]:
        axis, ext = _tip_extension(T, nodes, members, original, u, n_back=8, cap=FINAL_EXTENSION_RADII,
                                   radii=radii)
        nodes[u] = nodes[u] + ext * axis
    # a junction's own points mix parent and child: give it the parent's radius
    junctions = [u for u in T.order if T.alive[u] and T.degree(u) >= 3]
    radii[junctions] = [_upstream_radius(T, radii, u) for u in junctions]
    # compact: renumber living nodes
    alive = [u for u in T.order if T.alive[u]]
    remap = -np.ones(k, dtype=np.int64)
    remap[alive] = np.arange(len(alive))
    e = np.array([(remap[T.parent[v]], remap[v]) for v in alive if T.parent[v] >= 0],
                 dtype=np.int64).reshape(-1, 2)
    return SkeletonGraph(nodes=nodes[alive], edges=e, radii=radii[alive], base=int(remap[base]))


def _members(labels, k):
    """Return, per node, the indices of the input points grouped into it."""
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(k + 1))
    return [order[bounds[u]:bounds[u + 1]] for u in range(k)]


def _smooth(T: _Tree, nodes, iterations):
    """Average each chain node (degree 2) with its two neighbours; tips and junctions stay."""
    chain = [u for u in T.order if T.degree(u) == 2 and T.parent[u] >= 0]
    if not chain:
        return
    chain = np.array(chain)
    par = T.parent[chain]
    child = np.array([T.children[u][0] for u in chain])
    for _ in range(iterations):
        nodes[chain] = 0.5 * nodes[chain] + 0.25 * (nodes[par] + nodes[child])


def _tip_extension(T: _Tree, nodes, members, original, u, n_back=3, cap=None, radii=None):
    """Return (unit axis, distance) that moves end node u to the end of its points.

    Contraction pulls the end of a tube inwards by about a radius, so the end node is
    pushed out along the local axis to the farthest input point of the last few nodes
    (that lies within the tube around the axis, so a neighbour root's points don't count).
    """
    chain = [u]
    v = u
    for _ in range(n_back):
        nxt = T.parent[v] if T.parent[v] >= 0 and T.parent[v] not in chain else (
            T.children[v][0] if T.children[v] and T.children[v][0] not in chain else -1)
        if nxt < 0:
            break
        chain.append(nxt)
        v = nxt
    if len(chain) < 2:
        return np.zeros(3), 0.0
    axis = nodes[u] - nodes[chain[-1]]
    n = np.linalg.norm(axis)
    if n == 0:
        return np.zeros(3), 0.0
    axis /= n
    idx = np.concatenate([members[w] for w in chain])
    if len(idx) == 0:
        return axis, 0.0
    d = original[idx] - nodes[u]
    proj = d @ axis
    perp = np.linalg.norm(d - np.outer(proj, axis), axis=1)
    # the radius comes from the nodes' own (median) estimates: an outlier pulled into
    # the tip by contraction still has its far original position among the members
    r = max(float(np.median(radii[chain])) if radii is not None else float(np.median(perp)), 1e-12)
    near = perp <= 2.0 * r
    ext = float(proj[near].max()) if near.any() else 0.0
    # contraction retracts an end by about its radius; more would be another root's points
    return axis, float(np.clip(ext, 0.0, (TIP_EXTENSION_RADII if cap is None else cap) * r))


def _branch_from_tip(T: _Tree, tip):
    """Return the nodes from a tip up to (excluding) the first junction, and that junction."""
    path = [tip]
    u = T.parent[tip]
    while u >= 0 and T.degree(u) == 2 and u != T.base:
        path.append(u)
        u = T.parent[u]
    return path, u


def _upstream_radius(T: _Tree, radii, junction, n=3):
    vals = []
    u = junction
    for _ in range(n):
        u = T.parent[u]
        if u < 0:
            break
        vals.append(radii[u])
    vals.append(radii[junction])
    return float(np.median(vals))


def _branch_length(T, nodes, members, original, path, j, radii=None):
    pts = nodes[path + [j]]
    return (float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
            + _tip_extension(T, nodes, members, original, path[0], radii=radii)[1])


def _is_tip_fork(T, nodes, members, original, path, j, length, limit, radius):
    """True when the branch and a sibling both end close to the junction: a split tip.

    The end of a contracted tube is a small blob that the MST may split in two; both
    halves can pass the visibility length, but roots do not branch inside their apical
    zone, so of two short terminal siblings (each under APICAL_ZONE x limit) whose tips
    lie within the end of one tube (FORK_SPREAD_RADII x the parent radius) the shorter
    is a spur.
    """
    for c in T.children[j]:
        if c == path[-1]:
            continue
        sib = [c]
        while len(T.children[sib[-1]]) == 1:
            sib.append(T.children[sib[-1]][0])
        if T.children[sib[-1]]:
            continue  # the sibling branches again: not a terminal branch
        sib_len = _branch_length(T, nodes, members, original, sib[::-1], j)
        close = np.linalg.norm(nodes[sib[-1]] - nodes[path[0]]) < FORK_SPREAD_RADII * radius
        if close and sib_len < APICAL_ZONE * limit and length <= sib_len:
            return True
    return False


def _protrudes(T: _Tree, nodes, path, j, length, radius):
    """True when the branch's tip leaves the parent's tube (a visible root protrudes).

    Where two strands of one thick root survive contraction side by side, the MST cuts
    one into a short branch that runs along the parent and ends inside it: its tip lies
    within PROTRUSION_RADII x the parent radius of the parent's own nodes near j.
    """
    on_path = set(path)
    reach = length + 2.0 * radius
    seen = {j: 0.0}
    stack = [j]
    while stack:
        u = stack.pop()
        nbrs = list(T.children[u]) + ([T.parent[u]] if T.parent[u] >= 0 else [])
        for v in nbrs:
            if v in seen or v in on_path:
                continue
            dv = seen[u] + float(np.linalg.norm(nodes[v] - nodes[u]))
            if dv <= reach:
                seen[v] = dv
                stack.append(v)
    near = nodes[list(seen)]
    gap = float(np.linalg.norm(near - nodes[path[0]], axis=1).min())
    return gap >= PROTRUSION_RADII * radius


def _prune_spurs(T: _Tree, nodes, radii, members, original, floor, margin=0.0):
    """Remove tip branches that are not visible roots, shortest first, until none is left.

    A branch from a tip to its junction counts from the junction node (on the parent's
    axis), like a true lateral's length, plus the tip's extension to the end of its
    points; it must reach VISIBILITY_PARENT_RADII x the parent's radius there (taken
    upstream of the junction, where only the parent's points are) and ``floor``.
    A removed branch's points join the junction, so the parent's tip can still reach them.
    ``margin`` (one node spacing: the resolution of a skeleton length) is added to the
    radius rule, since a junction blob measures up to that much longer than it is.
    """
    changed = True
    while changed:
        changed = False
        tips = [u for u in T.order if T.alive[u] and u != T.base and not T.children[u]]
        spurs = []
        for tip in tips:
            path, j = _branch_from_tip(T, tip)
            at_base_fork = j == T.base and T.degree(j) >= 2
            if j < 0 or (T.degree(j) < 3 and not at_base_fork):
                continue  # the base's own chain: nothing to compare with
            length = _branch_length(T, nodes, members, original, path, j)
            pr = _upstream_radius(T, radii, j)
            limit = max(VISIBILITY_PARENT_RADII * pr + min(margin, SPUR_MARGIN_RADII * pr), floor)
            if (length < limit or _is_tip_fork(T, nodes, members, original, path, j, length, limit, pr)
                    or not _protrudes(T, nodes, path, j, length, pr)):
                spurs.append((length, path, j))
        seen_junctions = set()
        for length, path, j in sorted(spurs, key=lambda s: s[0]):
            if j in seen_junctions:
                continue  # re-evaluate the others once this junction has changed
            seen_junctions.add(j)
            for u in path:
                T.alive[u] = False
            members[j] = np.concatenate([members[j]] + [members[u] for u in path])
            T.children[j].remove(path[-1])
            changed = True


# --------------------------------------------------------------------------- 6


def continue_crossings(graph: SkeletonGraph, reach=None, min_cos=None) -> SkeletonGraph:
    """Return the skeleton with each root that ends at a crossing continued through it.

    Where root B crosses root A, B's upper part ends at a tip beside A and B's lower part
    leaves A's node as a new lateral: one root counted twice (sunflower P-deficit-0001:
    78 true roots each covered by 2-6 predicted roots). For each tip (in node order), the
    laterals leaving junctions near it (see CROSS_REACH) are candidates when they run on
    in the tip's direction (cos >= ``min_cos``), start ahead of the tip and go on the
    tip's root better than their junction's root (by CROSS_MARGIN in cos); the straightest
    is hung from the tip instead of its junction, unless that would hang the tip below it.
    ``reach`` and ``min_cos`` left None take CROSS_REACH and CROSS_MIN_COS.
    """
    reach = CROSS_REACH if reach is None else reach
    min_cos = CROSS_MIN_COS if min_cos is None else min_cos
    nodes, radii, k = graph.nodes, graph.radii, len(graph.nodes)
    if k < 3 or not len(graph.edges):
        return graph
    T = _Tree(k, graph.edges, graph.base)
    parent, children = T.parent.copy(), T.children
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
        return _unit(nodes[u] - nodes[x])

    kj = cKDTree(nodes[juncs])
    used, moves = set(), []
    for t in tips:
        a = back(t, CROSS_ARC_NODES)
        if a == t:
            continue
        dt = _unit(nodes[t] - nodes[a])
        anc = set(_up(parent, t, k))
        best = None
        for i in kj.query_ball_point(nodes[t], reach * (2 * float(radii[t]) + spacing) + 3 * float(radii[t])):
            x = juncs[i]
            dx = _unit(nodes[x] - nodes[back(x, CROSS_ARC_NODES)])
            for c in children[x]:
                if c in anc or c in used:
                    continue
                dc = ahead(x, c, CROSS_ARC_NODES)
                cos = float(dc @ dt)
                if cos < min_cos or float((nodes[c] - nodes[t]) @ dt) <= 0:
                    continue
                if float(dc @ dx) >= cos - CROSS_MARGIN:
                    continue  # c goes on x's own root at least as straight
                if best is None or cos > best[0]:
                    best = (cos, x, c)
        if best is not None:
            used.add(best[2])
            moves.append((best[1], best[2], t))
    edges = {(min(u, v), max(u, v)) for u, v in graph.edges.tolist()}
    for x, c, t in moves:
        if c in _up(parent, t, k):
            continue  # an earlier move hung the tip below c
        edges.discard((min(x, c), max(x, c)))
        edges.add((min(t, c), max(t, c)))
        parent[c] = t
    return SkeletonGraph(nodes=nodes, edges=np.array(sorted(edges), dtype=np.int64).reshape(-1, 2),
                         radii=radii, base=graph.base)


def _unit(x):
    n = np.linalg.norm(x)
    return x / n if n > 0 else x


# --------------------------------------------------------------------------- driver


def build_skeleton_graph(contracted, original, pairs, h, up, cfg: GraphConfig | None = None,
                         base_point=None, resolution=None, tangents=None, debug=None) -> SkeletonGraph:
    """Return the root skeleton tree (SkeletonGraph) from contracted points.

    ``pairs`` are the input kNN pairs (i, j) that define which points were neighbours
    before contraction. ``debug`` (a dict) receives the unpruned MST graph.
    """
    cfg = cfg or GraphConfig()
    spacing = cfg.node_spacing * h
    nodes, labels = cluster_nodes(contracted, spacing)
    if len(nodes) < 2:
        raise RootscopeError("the contracted cloud collapsed to a single node; "
                             "the scan is too small or too uniform for a skeleton")
    e, ln = candidate_edges(nodes, labels, pairs[0], pairs[1], cfg.tau_d * spacing)
    mst = minimum_spanning_forest(len(nodes), e, ln)
    tang = node_tangents(nodes, mst)
    tree = reconnect_gaps(nodes, mst, tang, cfg.tau_c * spacing, cfg.tau_t)
    if debug is not None:
        debug["mst"] = SkeletonGraph(nodes=nodes, edges=tree, radii=np.zeros(len(nodes)))
    res = cfg.resolution if cfg.resolution is not None else (resolution if resolution is not None else 0.0)
    return finish_skeleton_graph(nodes, labels, original, tree, np.vstack([e, tree[len(mst):]]), up, cfg,
                                 spacing, res, base_point)


def finish_skeleton_graph(nodes, labels, original, tree, candidates, up, cfg: GraphConfig, spacing: float,
                          resolution: float, base_point=None) -> SkeletonGraph:
    """Return the skeleton from the spanning tree ``tree`` of the ``candidates`` edges:
    the base, the loop cut (``cfg.loop_cut``), ``root_tree_graph`` and the crossings
    (``cfg.crossings``), stages 4-6 of the module docstring."""
    radii = estimate_radii(nodes, node_tangents(nodes, tree), labels, original)
    base = choose_base(nodes, tree, labels, original, up, base_point, radii)
    if cfg.loop_cut:
        tree = cut_loops_at_fronts(nodes, tree, candidates, base, up, spacing, radii)
    graph = root_tree_graph(nodes, tree, labels, original, up, cfg, spacing, resolution, base=base)
    return continue_crossings(graph) if cfg.crossings else graph
