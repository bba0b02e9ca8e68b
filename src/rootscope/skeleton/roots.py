"""Decomposition of a skeleton tree into individual roots (parent/child, order), as RSML does."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from ..types import Root, RootTree, SkeletonGraph
from .arrays import unit
from .config import RootsConfig
from .traits import branch_radius, with_roots
from .tree import RootedTree, parent_distances


def _walk(nodes, elen, first, children, arc):
    """Return the point reached by following ``first`` then longest children for ``arc``
    (``elen``: each node's distance to its parent)."""
    u, s = first, 0.0
    while True:
        s += elen[u]
        if s >= arc or not children[u]:
            return nodes[u]
        u = children[u][0]


def decompose_and_refine(
    graph: SkeletonGraph, units: str = "unknown", up=(0, 0, 1), cfg: RootsConfig | None = None
) -> RootTree:
    """Return the RootTree of a skeleton with its junctions refined (the ``roots`` stage):
    ``join_broken_roots(drop_hidden_tips(refine_junctions(decompose(...))))``, the join at
    the graph's node spacing (its median edge) and resolution."""
    cfg = cfg or RootsConfig()
    tree = drop_hidden_tips(refine_junctions(decompose(graph, units, up, cfg), cfg), cfg.visible_tips)
    return join_broken_roots(tree, node_spacing(graph), graph.resolution, cfg)


def node_spacing(graph: SkeletonGraph) -> float:
    """Return the graph's node spacing: its median edge length (0 without edges)."""
    return float(np.median(graph.edge_lengths())) if len(graph.edges) else 0.0


def join_broken_roots(tree: RootTree, spacing: float, resolution: float, cfg: RootsConfig | None = None) -> RootTree:
    """Return the tree with the roots the skeleton broke joined back (a new tree).

    Where the contraction loses a stretch of a thin root (its cloud a string of points
    the scanner resolution apart), the root's tip ends and the rest of it hangs from a
    neighbour as a lateral: one true root counted twice, its length split. A lateral B
    whose first half passes within ``cfg.join_gap`` x ``spacing`` of the tip of another
    root A, B going on in A's direction (cos >= ``cfg.join_cos`` over ``cfg.join_span``
    nodes, the gap itself within 60 degrees of it), both thinner than ``cfg.join_radii``
    x ``resolution``, becomes A's continuation from its point nearest A's tip: A + B[j:],
    B's laterals move to A, B's stub before j is dropped. Candidates are taken nearest
    first, each root joins at most once, never onto its own ancestor
    (benchmarks/experiments/join_sweep.py and docs/benchmarks.md, "Joining a root the
    skeleton broke", measure it).
    """
    cfg = cfg or RootsConfig()
    gap, rmax = cfg.join_gap * spacing, cfg.join_radii * resolution
    if gap <= 0 or rmax <= 0 or len(tree.roots) < 2:
        return tree
    candidates = sorted(_join_candidates(tree.roots, gap, cfg.join_cos, cfg.join_span, rmax))
    if not candidates:
        return tree
    roots = [dataclasses.replace(r) for r in tree.roots]  # joining rebinds arrays, never writes into them
    by = {r.id: r for r in roots}

    def ancestors(x):
        out = set()
        while x in by:
            out.add(x)
            x = by[x].parent
        return out

    done: set = set()
    for _, aid, bid, j in candidates:
        if {aid, bid} & done or bid in ancestors(aid):
            continue
        a, b = by[aid], by[bid]
        n0 = len(a.points)
        a.points = np.vstack([a.points, b.points[j:]])
        a.radii = np.concatenate([a.radii, b.radii[j:]])
        for c in roots:
            if c.parent == bid:
                c.parent, c.parent_node = aid, n0 + max(c.parent_node - j, 0)
        done |= {aid, bid}
        by.pop(bid)
    if len(by) == len(roots):
        return tree
    kept: list = []
    seen: set = set()

    def visit(r):  # parents before children, orders renewed
        if r.id in seen:
            return
        if r.parent in by:
            visit(by[r.parent])
        seen.add(r.id)
        r.order = by[r.parent].order + 1 if r.parent in by else 1
        kept.append(r)

    for r in roots:
        if r.id in by:
            visit(r)
    return with_roots(tree, kept)


def _join_candidates(roots, gap, cos_min, span, rmax):
    """Yield (distance, A id, B id, j) for each tip of a root A that a lateral B's first
    half passes within ``gap`` of at B's node j, B going on in A's direction."""
    tips = [r for r in roots if len(r.points) > span and np.median(r.radii[-span:]) <= rmax]
    if not tips:
        return
    kd = cKDTree(np.array([r.points[-1] for r in tips]))
    for b in roots:
        if b.parent < 0 or len(b.points) < span + 2 or np.median(b.radii) > rmax:
            continue
        early = b.points[: max(2, len(b.points) // 2)]
        for ia in sorted({x for near in kd.query_ball_point(early, gap) for x in near}):
            a = tips[ia]
            if a.id in (b.id, b.parent):
                continue
            d = np.linalg.norm(early - a.points[-1], axis=1)
            j = int(np.argmin(d))
            if j + span >= len(b.points):
                continue
            da = unit(a.points[-1] - a.points[-1 - span])
            if da @ unit(b.points[j + span] - b.points[j]) < cos_min:
                continue
            g = b.points[j] - a.points[-1]
            if np.linalg.norm(g) > 1e-9 and unit(g) @ da < 0.5:
                continue
            yield float(d[j]), a.id, b.id, j


def drop_hidden_tips(tree: RootTree, parent_radii: float) -> RootTree:
    """Return the tree without the laterals that have no laterals of their own and are
    shorter than ``parent_radii`` x their parent's radius at the branching node: roots
    that do not protrude beyond their parent, by the visibility rule the truth is counted
    with. The pruning judged the graph's branch; the junction refinement then re-attached
    it along the parent's axis, and a branch at a thick root's junction blob can come out
    of it shorter than the rule (second-order known answers: a 1.8 mm root beside a 1.2 mm
    primary). 0 keeps every root."""
    if parent_radii <= 0:
        return tree
    by_id = tree.by_id()
    parents = {r.parent for r in tree.roots}
    hidden = set()
    for r in tree.roots:
        if r.parent < 0 or r.id in parents or r.parent not in by_id:
            continue
        if r.length < parent_radii * branch_radius(by_id[r.parent], r):
            hidden.add(r.id)
    if not hidden:
        return tree
    return with_roots(tree, [r for r in tree.roots if r.id not in hidden])


def decompose(graph: SkeletonGraph, units: str = "unknown", up=(0, 0, 1), cfg: RootsConfig | None = None) -> RootTree:
    """Return the RootTree of a skeleton: each root continues along its straightest child.

    At a branching node, the children whose direction (over an arc of ``cfg.arc_radii`` x
    the root's radius, at least ``cfg.arc_edges`` node spacings) turns least from the
    incoming direction, within ``cfg.straightness_slack_deg`` of the straightest, compete;
    the one with the longest path downstream continues the root, the others start
    laterals of the next order. Roots leaving the base itself are all first-order roots.
    """
    cfg = cfg or RootsConfig()
    nodes, radii = graph.nodes, graph.radii
    T = RootedTree(len(nodes), graph.edges, graph.base)
    parent, children, order = T.parents, T.children, T.order
    spacing = node_spacing(graph)
    k = len(nodes)
    elen = parent_distances(nodes, parent)
    down = [0.0] * k  # longest path length below each node
    for u in reversed(order):
        for v in children[u]:
            down[u] = max(down[u], down[v] + elen[v])
    for u in range(k):  # longest first, so _walk follows the main path
        children[u].sort(key=lambda v: -(down[v] + elen[v]))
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
            arc = max(cfg.arc_radii * np.median(radii[path[-10:]]), cfg.arc_edges * spacing)
            # each direction is read between arc and 2 arc from the node, past the blob
            din = _walk_back(nodes, elen, parent, u, arc) - _walk_back(nodes, elen, parent, u, 2 * arc)
            n = np.linalg.norm(din)
            din = din / n if n > 0 else down_dir
            turn_list = []
            for v in kids:
                dv = _walk(nodes, elen, v, children, 2 * arc) - _walk(nodes, elen, v, children, arc)
                if np.linalg.norm(dv) < 1e-9:  # a short child: from the node to its end
                    dv = _walk(nodes, elen, v, children, 2 * arc) - nodes[u]
                dv /= max(np.linalg.norm(dv), 1e-12)
                turn_list.append(np.degrees(np.arccos(np.clip(din @ dv, -1, 1))))
            turns = np.array(turn_list)
            ok = [v for v, t in zip(kids, turns, strict=True) if t <= turns.min() + cfg.straightness_slack_deg]
            if cfg.thin_ratio > 0:
                ok = _by_radius(nodes, radii, parent, children, path, u, kids, turns, ok, arc, cfg)
            cont = max(ok, key=lambda v: down[v] + elen[v])
            laterals += [(u, v, len(path) - 1) for v in kids if v != cont]
            path.append(cont)
        rid = len(roots)
        rad = radii[path].copy()
        if len(path) > 1:
            rad[0] = rad[1]  # the start node carries the parent's radius, not this root's
        roots.append(Root(id=rid, points=nodes[path], radii=rad, parent=par, parent_node=pnode, order=ordr))
        todo += [(u, v, rid, idx, ordr + 1) for u, v, idx in laterals]
    if cfg.split_ratio > 0 and spacing > 0:
        roots = split_at_radius_drops(roots, spacing, cfg)
    return RootTree(roots=roots, units=units, up=np.asarray(up, float), base=nodes[graph.base].copy())


def split_at_radius_drops(roots: list, spacing: float, cfg: RootsConfig) -> list:
    """Return the roots with each one that goes on clearly thinner split where it thins.

    Where the tip of a root beyond its last lateral was pruned (a stub shorter than the
    spur margin), the lateral is the only child left and the walk runs on into it: the
    root comes out too long. A root whose median radius over ``cfg.split_window`` node
    spacings ahead of a node (past ``cfg.split_gap`` spacings, the blob) is below
    ``cfg.split_ratio`` x its median over the same spacings behind it ends at the node
    of the sharpest drop, and the rest becomes its lateral (CPlantBox's roots, like real
    ones, keep their radius; a lateral is thinner than its parent). The thin part must
    be at least 2 x (gap + window) spacings long (a thinning tip is no lateral). Ids
    are renumbered, parents first.
    """
    out = [r for r in roots]
    i = 0
    while i < len(out):
        r = out[i]
        k = _drop_node(r, spacing, cfg)
        if k is not None:
            new_id = max(x.id for x in out) + 1
            child = Root(
                id=new_id,
                points=r.points[k:].copy(),
                radii=r.radii[k:].copy(),
                parent=r.id,
                parent_node=k,
                order=r.order + 1,
                label=r.label,
            )
            child.radii[0] = child.radii[1] if len(child.radii) > 1 else child.radii[0]
            for x in out:  # laterals on the thin part move to it
                if x.parent == r.id and x.parent_node > k:
                    x.parent, x.parent_node = new_id, x.parent_node - k
            r.points, r.radii = r.points[: k + 1].copy(), r.radii[: k + 1].copy()
            out.append(child)
            continue  # the shortened root may hold another drop
        i += 1
    return _renumber(out)


def _drop_node(r: Root, spacing: float, cfg: RootsConfig):
    """Return the node index of the sharpest radius drop of a root past ``cfg.split_ratio``, or None."""
    n = len(r.points)
    gap, win = cfg.split_gap * spacing, cfg.split_window * spacing
    if n < 4:
        return None
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(r.points, axis=0), axis=1))])
    if s[-1] < 2 * (gap + win):
        return None
    rad = r.radii
    # candidates: a full window behind (from the second node on) and a full thin part ahead
    ks = np.nonzero((s - gap - win >= s[1]) & (s + gap + win <= s[-1]))[0]
    if len(ks) == 0:
        return None
    b0 = np.searchsorted(s, s[ks] - gap - win, side="left")
    b1 = np.searchsorted(s, s[ks] - gap, side="right")
    a0 = np.searchsorted(s, s[ks] + gap, side="left")
    a1 = np.searchsorted(s, s[ks] + gap + win, side="right")
    # window means first (vectorised), medians only where the means already drop
    c = np.concatenate([[0.0], np.cumsum(rad)])
    with np.errstate(divide="ignore", invalid="ignore"):
        mb = (c[b1] - c[b0]) / (b1 - b0)
        ma = (c[a1] - c[a0]) / (a1 - a0)
        ok = (b1 - b0 >= 2) & (a1 - a0 >= 2) & (ma > 0) & (mb * cfg.split_ratio > 0.8 * ma)
    hit = [
        j
        for j in np.nonzero(ok)[0]
        if float(np.median(rad[a0[j] : a1[j]])) * 1.0 < cfg.split_ratio * float(np.median(rad[b0[j] : b1[j]]))
    ]
    if not hit:
        return None
    # the first drop: its plateau of candidates, then the node of the sharpest step in the
    # means over gap + window on either side (medians are flat across the gap)
    run = [hit[0]]
    for j in hit[1:]:
        if j != run[-1] + 1:
            break
        run.append(j)
    best, best_k = -np.inf, None
    for j in run:
        k = int(ks[j])
        lo = np.searchsorted(s, s[k] - gap - win, side="left")
        hi = np.searchsorted(s, s[k] + gap + win, side="right")
        step = float(rad[lo : k + 1].mean()) / max(float(rad[k + 1 : hi].mean()), 1e-12)
        if step > best:
            best, best_k = step, k
    if best_k is None or s[-1] - s[best_k] < 2 * (gap + win):
        return None
    return best_k


def _renumber(roots: list) -> list:
    """Return the roots parents first (breadth first from the first-order ones), ids = positions."""
    kids: dict = {}
    for r in roots:
        kids.setdefault(r.parent, []).append(r)
    ordered, queue = [], list(kids.get(-1, []))
    while queue:
        r = queue.pop(0)
        ordered.append(r)
        queue += sorted(kids.get(r.id, []), key=lambda x: x.parent_node)
    new = {r.id: i for i, r in enumerate(ordered)}
    for r in ordered:
        r.id = new[r.id]
        if r.parent >= 0:
            r.parent = new[r.parent]
            r.order = ordered[r.parent].order + 1 if r.parent < r.id else r.order
    return ordered


def _by_radius(nodes, radii, parent, children, path, u, kids, turns, ok, arc, cfg: RootsConfig) -> list:
    """Return the children of branching node u that may continue the root, by radius.

    ``ok`` are the children within the straightness slack. A child clearly thinner than
    the reference (below ``cfg.thin_ratio`` x it, radii read past the junction blob) is a
    lateral: among ``ok`` only those that match the radius compete on length. When every
    child in ``ok`` is thin, a matching child that turns at most ``cfg.bend_max_deg``
    (a primary turned by a floor or a wall) continues instead, the straightest of them
    and those within the slack of it competing. With no matching child, ``ok`` stands.
    The reference is the root's own radius above u (``cfg.radius_reference`` "own"), or
    the smaller of it and the thickest child's ("min").
    """
    hi = (1.0 + cfg.radius_window) * arc
    own = _window_radius(nodes, radii, path[:0:-1], arc, hi)  # upstream, the start node left out
    rc = {}
    for v in kids:
        line = [u, v]
        while children[line[-1]]:
            line.append(children[line[-1]][0])  # the longest path (children sorted longest first)
        rc[v] = _window_radius(nodes, radii, line, arc, hi)
    ref = min(own, max(rc.values())) if cfg.radius_reference == "min" else own
    if not ref > 0:
        return ok
    match = {v for v in kids if rc[v] >= cfg.thin_ratio * ref}
    keep = [v for v in ok if v in match]
    if keep:
        return keep
    turn = dict(zip(kids, turns, strict=True))
    bent = [v for v in kids if v in match and turn[v] <= cfg.bend_max_deg]
    if not bent:
        return ok
    t0 = min(turn[v] for v in bent)
    return [v for v in bent if turn[v] <= t0 + cfg.straightness_slack_deg]


def _window_radius(nodes, radii, line, lo: float, hi: float) -> float:
    """Median radius of the nodes of ``line`` (from its first node on) between arc ``lo``
    and ``hi`` from its first node; from half its length when it is shorter than ``lo``."""
    line = np.asarray(line, dtype=np.int64)
    if len(line) < 2:
        return float(radii[line[0]]) if len(line) else 0.0
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(nodes[line], axis=0), axis=1))])
    lo = min(lo, 0.5 * s[-1])
    sel = line[(s >= lo) & (s <= hi) & (s > 0)]
    if len(sel) == 0:
        sel = line[1:]
    return float(np.median(radii[sel]))


def _walk_back(nodes, elen, parent, u, arc):
    """Return the node an arc length upstream of u (or the base if it comes first)."""
    s, v = 0.0, u
    while parent[v] >= 0 and s < arc:
        s += elen[v]
        v = parent[v]
    return nodes[v]


def refine_junctions(tree: RootTree, cfg: RootsConfig | None = None) -> RootTree:
    """Return the tree with each lateral re-attached where its own axis meets the parent.

    Near a branching node the contracted points of parent and child merge into a blob,
    and the MST joins the child to the parent wherever the blob is nearest, typically
    a little down the parent and at a kink. The child's axis is read past the blob
    (from ``cfg.blob_radii`` to ``blob_radii + fit_radii`` parent radii along the child),
    extended backwards, and the parent node closest to that line (within ``cfg.window``
    nodes) becomes the branching node; the child's blob nodes are dropped. Lengths and
    branching angles then follow the straight emergence of a real lateral.
    """
    cfg = cfg or RootsConfig()
    blob_radii, fit_radii, window = cfg.blob_radii, cfg.fit_radii, cfg.window
    by_id = tree.by_id()
    shift: dict = {}  # root id -> (old start index kept, new index offset)
    for r in tree.roots:
        if r.parent < 0 or r.parent not in by_id:
            continue
        p = by_id[r.parent]
        node = r.parent_node
        if r.parent in shift:
            node = _remap(node, *shift[r.parent])
        pr = float(np.median(p.radii[max(node - 5, 0) : node + 1])) if len(p.radii) else 0.0
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(r.points, axis=0), axis=1))])
        a, b = blob_radii * pr, (blob_radii + fit_radii) * pr
        if pr <= 0 or s[-1] < b or len(r.points) < 4:
            r.parent_node = node
            continue
        qa, d = _chord(r.points, s, a, b)
        # a shallow child hugs its parent longer: the surfaces part after about
        # (r_parent + r_child) / sin(angle) along the child, so read its axis past that
        pd = _parent_direction(p.points, node)
        sin_t = np.sqrt(max(1.0 - float(pd @ d) ** 2, 0.0))
        rc = float(np.median(r.radii))
        a2 = max(a, cfg.shallow_blob * (pr + rc) / max(sin_t, 0.3))
        if a2 > a and s[-1] >= a2 + fit_radii * pr:
            a, b = a2, a2 + fit_radii * pr
            qa, d = _chord(r.points, s, a, b)
        ia = int(np.searchsorted(s, a))
        lo, hi = max(node - window, 0), min(node + window + 1, len(p.points))
        cand = p.points[lo:hi] - qa
        t = np.minimum(cand @ d, 0.0)  # only behind the child's start counts
        dist = np.linalg.norm(cand - t[:, None] * d, axis=1)
        k = lo + int(np.argmin(dist))
        ring = cfg.parent_ring_radii
        _straighten_parent(p, k, qa, d, max(a, ring[0] * pr), ring[1] * pr)
        r.points = np.vstack([p.points[k], r.points[ia:]])
        r.radii = np.concatenate([[r.radii[ia]], r.radii[ia:]])
        r.parent_node = k
        shift[r.id] = (ia, 1 - ia)
    # straightening a parent can move a node where an earlier sibling starts: every
    # lateral starts exactly on its parent's branching node again
    for r in tree.roots:
        if r.parent >= 0 and r.parent in by_id:
            p = by_id[r.parent]
            r.points[0] = p.points[min(max(r.parent_node, 0), len(p.points) - 1)]
    return tree


def _chord(points, s, a, b):
    """Return (point at arc a, unit direction from arc a to arc b) along a polyline."""
    qa = np.array([np.interp(a, s, points[:, k]) for k in range(3)])
    qb = np.array([np.interp(b, s, points[:, k]) for k in range(3)])
    d = qb - qa
    return qa, d / max(np.linalg.norm(d), 1e-12)


def _parent_direction(points, node, span=5):
    d = points[min(node + span, len(points) - 1)] - points[max(node - span, 0)]
    return d / max(np.linalg.norm(d), 1e-12)


def _straighten_parent(p: Root, k: int, qa, d, inner: float, outer: float) -> None:
    """Put the parent's blob nodes around k back on its own axis, k where the child's meets it.

    The parent's axis is fitted through its nodes between ``inner`` and ``outer`` arc
    length on either side of k (outside the blob); nodes within ``inner`` are projected
    onto it, and node k goes to the point of that axis closest to the child's line.
    """
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p.points, axis=0), axis=1))])
    off = s - s[k]
    ring = (np.abs(off) >= inner) & (np.abs(off) <= outer)
    if ring.sum() < 3 or not (off[ring] < 0).any() or not (off[ring] > 0).any():
        return  # near an end of the parent: no axis on both sides to trust
    q = p.points[ring]
    c = q.mean(0)
    e = np.linalg.svd(q - c, full_matrices=False)[2][0]
    blob = np.abs(off) < inner
    p.points[blob] = c + np.outer((p.points[blob] - c) @ e, e)
    # closest point on the parent axis (c, e) to the child's line (qa, d)
    w = c - qa
    b = e @ d
    den = 1.0 - b * b
    if den > 1e-6:
        t = (b * (w @ d) - (w @ e)) / den
        new = c + t * e
        # nearly parallel lines meet far away: then the junction stays where it was
        if np.linalg.norm(new - p.points[k]) <= inner:
            p.points[k] = new


def _remap(index: int, first_kept: int, offset: int) -> int:
    """Map an index in a root's old polyline to its refined one (blob nodes -> the start)."""
    return max(index + offset, 0) if index >= first_kept else 0
