"""The base of the root system: where the skeleton tree is rooted.

The paper takes the highest point. A lateral rising above the seed, and the tip blob it
ends in, would then become the base, and so would a fibrous root's tip at the edge of the
system. Here the base is the highest node of a thick stretch of root above the system's
horizontal middle (validation split: LRA < 100 roots 0.93 -> 0.96, 100-500 roots
0.86 -> 0.90, RCA unchanged, against the highest thick end node of a thin top band).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from .config import BaseRule, GraphConfig
from .nodes import estimate_radii, node_tangents


def choose_base(nodes, edges, labels, original, up, base_point=None, radii=None, cfg: GraphConfig | None = None) -> int:
    """Return the base node of the piece with most input points (stray pieces are noise):
    the node nearest ``base_point`` if given, else by the radius profile (``profile_base``).
    ``radii``: the nodes' radii on this tree, if already estimated."""
    rule = (cfg or GraphConfig()).base
    k = len(nodes)
    _, comp = connected_components(
        sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(k, k)), directed=False
    )
    npts = np.bincount(comp[labels], minlength=comp.max() + 1)
    keep_nodes = np.flatnonzero(comp == np.argmax(npts))
    if base_point is not None:
        return int(keep_nodes[np.argmin(np.linalg.norm(nodes[keep_nodes] - np.asarray(base_point), axis=1))])
    if radii is None:
        radii = estimate_radii(nodes, node_tangents(nodes, edges), labels, original)
    return int(profile_base(nodes, edges, keep_nodes, up, radii, rule))


def profile_base(nodes, edges, comp_nodes, up, radii, rule: BaseRule):
    """Return the base node from the radius profile of whole roots.

    Every node in the top ``rule.band`` of the height is a candidate; its thickness is the
    median radius of the nodes within ``rule.arc`` x the height along the graph (a stretch
    of root well past junction and tip blobs, so a rising lateral's tip blob, as thick as
    the primary, does not count). Among the candidates at least ``rule.thick`` x as thick
    as the thickest, the base is the one highest above the root system's horizontal middle
    (height minus horizontal distance from the median of the nodes): on a fibrous system,
    whose roots are all about as thick, a rising root's tip lies at the edge of the system
    and the crown above its middle.
    """
    k = len(nodes)
    h = nodes @ up
    hc = h[comp_nodes]
    height = float(hc.max() - hc.min())
    cand = comp_nodes[hc >= hc.max() - rule.band * height]
    w = np.maximum(np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1), 1e-12)
    G = sp.coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(k, k)).tocsr()
    arc = rule.arc * height
    thick = np.empty(len(cand))
    for a in range(0, len(cand), 256):  # in chunks, so the distance matrix stays small
        dist = dijkstra(G, directed=False, indices=cand[a : a + 256], limit=arc)
        for i, row in enumerate(dist):
            thick[a + i] = np.median(radii[np.isfinite(row)])
    ok = cand[thick >= rule.thick * thick.max()]
    flat = nodes - np.outer(h, up)  # horizontal positions
    mid = np.median(flat[comp_nodes], axis=0)
    score = h[ok] - np.linalg.norm(flat[ok] - mid, axis=1)
    return ok[np.argmax(score)]
