"""The pruned skeleton tree: the base's piece, oriented, smoothed, tips extended, spurs removed.

Contraction leaves bumps: a junction blob, a split tip, a strand of a thick root that
survived beside its axis. Each is a short tip branch, and the visibility rule (a branch
shorter than ``parent_radii`` x its parent's radius does not protrude) removes it.
"""

from __future__ import annotations

import numpy as np

from ..types import SkeletonGraph
from .config import GraphConfig, Pruning
from .nodes import estimate_radii, members, node_tangents
from .tree import RootedTree, parent_distances, up_path


def root_tree_graph(
    nodes,
    edges,
    labels,
    original,
    up,
    cfg: GraphConfig,
    spacing: float,
    resolution: float,
    base: int,
    debug: dict | None = None,
) -> SkeletonGraph:
    """Return the pruned, tip-extended skeleton tree of the piece that holds ``base`` (the
    ``prune`` stage). ``debug`` (a dict) receives ``pruned``: each removed branch's tip
    position, its nodes, its length and its parent's radius as the spur rule measured them,
    and what a diagnosis of the rule reads: its junction, its own input points, the
    junction's upstream nodes and its other children's first nodes
    (``benchmarks/experiments/spur_features.py``)."""
    rule = cfg.prune
    k = len(nodes)
    T = RootedTree(k, edges, base)
    nodes = nodes.copy()
    _smooth(T, nodes, rule.smooth_iterations)
    tang = node_tangents(nodes, T.edges())
    radii = estimate_radii(nodes, tang, labels, original)
    own = members(labels, k)
    vis = cfg.visibility
    pruned = _prune_spurs(
        T,
        nodes,
        radii,
        own,
        original,
        max(vis.resolutions * resolution, vis.min_root_length, rule.min_spacings * spacing),
        rule,
        margin=rule.spur_margin * spacing,
        parent_radii=vis.parent_radii,
        detail=debug is not None,
    )
    if debug is not None:
        debug["pruned"] = pruned
    for u in [u for u in T.order if T.alive[u] and T.degree(u) == 1]:
        axis, ext = _tip_extension(T, nodes, own, original, u, n_back=8, cap=rule.final_extension_radii, radii=radii)
        nodes[u] = nodes[u] + ext * axis
    # a junction's own points mix parent and child: give it the parent's radius
    junctions = [u for u in T.order if T.alive[u] and T.degree(u) >= 3]
    radii[junctions] = [_upstream_radius(T, radii, u) for u in junctions]
    # compact: renumber living nodes
    alive = [u for u in T.order if T.alive[u]]
    remap = -np.ones(k, dtype=np.int64)
    remap[alive] = np.arange(len(alive))
    e = np.array([(remap[T.parents[v]], remap[v]) for v in alive if T.parents[v] >= 0], dtype=np.int64).reshape(-1, 2)
    return SkeletonGraph(nodes=nodes[alive], edges=e, radii=radii[alive], base=int(remap[base]))


def _smooth(T: RootedTree, nodes, iterations):
    """Average each chain node (degree 2) with its two neighbours; tips and junctions stay."""
    chain_nodes = [u for u in T.order if T.degree(u) == 2 and T.parents[u] >= 0]
    if not chain_nodes:
        return
    chain = np.array(chain_nodes)
    par = T.parent[chain]
    child = np.array([T.children[u][0] for u in chain])
    for _ in range(iterations):
        nodes[chain] = 0.5 * nodes[chain] + 0.25 * (nodes[par] + nodes[child])


def _tip_extension(T: RootedTree, nodes, own, original, u, n_back=3, cap=1.5, radii=None):
    """Return (unit axis, distance) that moves end node u to the end of its points.

    Contraction pulls the end of a tube inwards by about a radius, so the end node is
    pushed out along the local axis to the farthest input point of the last few nodes
    (that lies within the tube around the axis, so a neighbour root's points don't count),
    at most ``cap`` radii.
    """
    chain = [u]
    v = u
    parents = T.parents
    for _ in range(n_back):
        nxt = (
            parents[v]
            if parents[v] >= 0 and parents[v] not in chain
            else (T.children[v][0] if T.children[v] and T.children[v][0] not in chain else -1)
        )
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
    idx = np.concatenate([own[w] for w in chain])
    if len(idx) == 0:
        return axis, 0.0
    d = original[idx] - nodes[u]
    proj = d @ axis
    perp = np.linalg.norm(d - np.outer(proj, axis), axis=1)
    # the radius comes from the nodes' own (median) estimates: an outlier pulled into
    # the tip by contraction still has its far original position among the members
    r = max(_median(radii[chain].tolist()) if radii is not None else float(np.median(perp)), 1e-12)
    near = perp <= 2.0 * r
    ext = float(proj[near].max()) if near.any() else 0.0
    # contraction retracts an end by about its radius; more would be another root's points
    return axis, float(np.clip(ext, 0.0, cap * r))


def _branch_from_tip(T: RootedTree, tip):
    """Return the nodes from a tip up to (excluding) the first junction, and that junction."""
    path = [tip]
    u = T.parents[tip]
    while u >= 0 and T.degree(u) == 2 and u != T.base:
        path.append(u)
        u = T.parents[u]
    return path, u


def _upstream_radius(T: RootedTree, radii, junction, n=3):
    vals = []
    u = junction
    for _ in range(n):
        u = T.parents[u]
        if u < 0:
            break
        vals.append(float(radii[u]))
    vals.append(float(radii[junction]))
    return _median(vals)


def _median(values: list) -> float:
    """``np.median`` of a few floats (the same value), without its per-call overhead."""
    v = sorted(values)
    m = len(v) // 2
    return v[m] if len(v) % 2 else (v[m - 1] + v[m]) / 2.0


def _branch_length(T, nodes, own, original, path, j, cap, radii=None):
    pts = nodes[path + [j]]
    return (
        float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        + _tip_extension(T, nodes, own, original, path[0], cap=cap, radii=radii)[1]
    )


def _is_tip_fork(T, nodes, own, original, path, j, length, limit, radius, rule: Pruning):
    """True when the branch and a sibling both end close to the junction: a split tip.

    The end of a contracted tube is a small blob that the MST may split in two; both
    halves can pass the visibility length, but roots do not branch inside their apical
    zone, so of two short terminal siblings (each under ``apical_zone`` x limit) whose tips
    lie within the end of one tube (``fork_spread_radii`` x the parent radius) the shorter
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
        sib_len = _branch_length(T, nodes, own, original, sib[::-1], j, rule.tip_extension_radii)
        close = np.linalg.norm(nodes[sib[-1]] - nodes[path[0]]) < rule.fork_spread_radii * radius
        if close and sib_len < rule.apical_zone * limit and length <= sib_len:
            return True
    return False


def _protrudes(T: RootedTree, nodes, path, j, length, radius, protrusion_radii, edges=None):
    """True when the branch's tip leaves the parent's tube (a visible root protrudes).

    Where two strands of one thick root survive contraction side by side, the MST cuts
    one into a short branch that runs along the parent and ends inside it: its tip lies
    within ``protrusion_radii`` x the parent radius of the parent's own nodes near j.
    ``edges`` is ``_edge_lengths(T, nodes)``, computed once per pruning pass (the walk
    below runs for every tip of every pass).
    """
    edge, parent = edges if edges is not None else _edge_lengths(T, nodes)
    on_path = set(path)
    reach = length + 2.0 * radius
    seen = {j: 0.0}
    stack = [j]
    children = T.children
    while stack:
        u = stack.pop()
        du = seen[u]
        for v in children[u]:
            if v not in seen and v not in on_path:
                dv = du + edge[v]
                if dv <= reach:
                    seen[v] = dv
                    stack.append(v)
        v = parent[u]
        if v >= 0 and v not in seen and v not in on_path:
            dv = du + edge[u]
            if dv <= reach:
                seen[v] = dv
                stack.append(v)
    near = nodes[list(seen)]
    gap = float(np.linalg.norm(near - nodes[path[0]], axis=1).min())
    return gap >= protrusion_radii * radius


def _edge_lengths(T: RootedTree, nodes) -> tuple:
    """Each node's distance to its parent (0 at the base and unreached nodes) and the
    parents, as lists: a tree's parents stay as built while it is pruned."""
    return parent_distances(nodes, T.parents), list(T.parents)


def _prune_spurs(
    T: RootedTree, nodes, radii, own, original, floor, rule: Pruning, margin=0.0, parent_radii=3.0, detail=False
) -> list:
    """Remove tip branches that are not visible roots, shortest first, until none is left;
    return what was removed (tip position, nodes, length, parent radius per branch).

    A branch from a tip to its junction counts from the junction node (on the parent's
    axis), like a true lateral's length, plus the tip's extension to the end of its
    points; it must reach ``parent_radii`` x the parent's radius there (taken upstream of
    the junction, where only the parent's points are) and ``floor``.
    A removed branch's points join the junction, so the parent's tip can still reach them.
    ``margin`` (one node spacing: the resolution of a skeleton length) is added to the
    radius rule, since a junction blob measures up to that much longer than it is.
    With ``detail`` each record also holds the junction's position, the branch's own input
    points, and the positions of the junction's (up to 8) upstream nodes and of its other
    children.
    """
    removed = []
    edges = _edge_lengths(T, nodes)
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
            length = _branch_length(T, nodes, own, original, path, j, rule.tip_extension_radii)
            pr = _upstream_radius(T, radii, j)
            limit = max(parent_radii * pr + min(margin, rule.spur_margin_radii * pr), floor)
            if (
                length < limit
                or _is_tip_fork(T, nodes, own, original, path, j, length, limit, pr, rule)
                or not _protrudes(T, nodes, path, j, length, pr, rule.protrusion_radii, edges)
            ):
                spurs.append((length, path, j, pr))
        seen_junctions = set()
        for length, path, j, pr in sorted(spurs, key=lambda s: s[0]):
            if j in seen_junctions:
                continue  # re-evaluate the others once this junction has changed
            seen_junctions.add(j)
            rec = {"tip": nodes[path[0]].copy(), "nodes": nodes[path].copy(), "length": length, "parent_radius": pr}
            if detail:
                ups = up_path(T.parents, j, 8)[1:]
                rec["junction"] = nodes[j].copy()
                rec["points"] = original[np.concatenate([own[u] for u in path])]
                rec["upstream"] = nodes[ups].copy()
                rec["children"] = [nodes[c].copy() for c in T.children[j] if c != path[-1]]
            removed.append(rec)
            for u in path:
                T.alive[u] = False
            own[j] = np.concatenate([own[j]] + [own[u] for u in path])
            T.children[j].remove(path[-1])
            changed = True
    return removed
