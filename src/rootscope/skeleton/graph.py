"""Skeleton graph from contracted points (paper Sec. III-C), as a loop-free tree at the base.

``build_skeleton_graph`` runs the graph's steps in this order; each is a stage of
``Stages`` that an experiment can replace, and each is a function that runs alone:

1. nodes (``nodes.cluster_nodes``): contracted points grouped on a grid of
   ``node_spacing``; candidate edges (``edges.candidate_edges``): G_0 up to tau_d.
2. ``spanning_tree`` (``edges.spanning_tree``): the MST of G_0.
3. ``reconnect`` (``edges.reconnect``): the paper's refined edges, joining pieces only.
4. ``base`` (``base.choose_base``): the node the tree is rooted at.
5. ``loops`` (``loops.cut_loops``): large loops re-cut where a growth from the base meets.
6. ``prune`` (``prune.root_tree_graph``): the base's piece, smoothed, radii, tips
   extended, spurs pruned by the visibility rule.
7. ``crossings`` (``crossings.crossings_step``): a root that ends at a crossing goes on.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import RootscopeError
from ..types import Contraction, SkeletonGraph
from .config import GraphConfig
from .edges import candidate_edges
from .nodes import cluster_nodes, estimate_radii, node_tangents
from .stages import Stages


def build_skeleton_graph(
    contraction: Contraction,
    up,
    cfg: GraphConfig | None = None,
    *,
    base_point=None,
    resolution: float | None = None,
    stages: Stages | None = None,
    debug: dict | None = None,
) -> SkeletonGraph:
    """Return the root skeleton tree (SkeletonGraph) of a contraction.

    ``contraction.pairs`` are the input kNN pairs (i, j) that say which points were
    neighbours before contraction. ``resolution`` is the scanner resolution the visibility
    rule uses when ``cfg.visibility.resolution`` is None. ``debug`` (a dict) receives the
    unpruned tree (``mst``) and what pruning removed (``pruned``).
    """
    cfg = cfg or GraphConfig()
    st = stages or Stages()
    original, pairs = contraction.original, contraction.pairs
    spacing = cfg.node_spacing * contraction.spacing
    nodes, labels = cluster_nodes(contraction.points, spacing)
    if len(nodes) < 2:
        raise RootscopeError(
            "the contracted cloud collapsed to a single node; the scan is too small or too uniform for a skeleton"
        )
    if pairs is None:
        raise RootscopeError("the contraction has no input-neighbour pairs (Contraction.pairs); the graph needs them")
    e, ln = candidate_edges(nodes, labels, pairs[0], pairs[1], cfg.tau_d * spacing)
    mst = st.spanning_tree(nodes, labels, e, ln, contraction, cfg, spacing)
    tree = st.reconnect(nodes, mst, cfg, spacing)
    if debug is not None:
        debug["mst"] = SkeletonGraph(nodes=nodes, edges=tree, radii=np.zeros(len(nodes)))
    res = cfg.visibility.resolution
    res = res if res is not None else (resolution if resolution is not None else 0.0)
    # the loop cut may use the gap reconnection's edges too: they are appended after the MST's
    candidates = np.vstack([e, tree[len(mst) :]])
    radii = estimate_radii(nodes, node_tangents(nodes, tree), labels, original)
    base = st.base(nodes, tree, labels, original, up, base_point, radii, cfg)
    tree = st.loops(nodes, tree, candidates, base, up, spacing, radii, cfg)
    graph = st.prune(nodes, tree, labels, original, up, cfg, spacing, res, base, debug)
    return dataclasses.replace(st.crossings(graph, cfg), resolution=float(res))
