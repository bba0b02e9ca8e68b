"""The functions ``skeletonize`` calls, one per stage: the one way to swap a stage.

``skeletonize(cloud, config, stages=Stages(spanning_tree=my_tree))`` runs the pipeline with
one step replaced; every other step and every setting stays as ``config`` says, and the
result records that config. A replacement takes the same arguments as the default and
returns the same type:

=============== =============================================================== ==============
stage           called as                                                       returns
=============== =============================================================== ==============
clean           ``clean(cloud, cfg.clean)``                                     CleanResult
contract        ``contract(points, cfg.contraction, provider)``                 Contraction
spanning_tree   ``spanning_tree(nodes, labels, edges, lengths, contraction,     (E, 2) edges
                cfg.graph, spacing)``
reconnect       ``reconnect(nodes, tree, cfg.graph, spacing)``                  (E, 2) edges,
                                                                                the tree's first
base            ``base(nodes, tree, labels, original, up, base_point, radii,    node index
                cfg.graph)``
loops           ``loops(nodes, tree, candidates, base, up, spacing, radii,      (E, 2) edges
                cfg.graph)``
prune           ``prune(nodes, tree, labels, original, up, cfg.graph, spacing,  SkeletonGraph
                resolution, base, debug)``
crossings       ``crossings(graph, cfg.graph)``                                 SkeletonGraph
roots           ``roots(graph, units, up, cfg.roots)``                          RootTree
traits          ``traits(tree, cfg.traits)``                                    Traits
=============== =============================================================== ==============

Lengths (``spacing``, the node grid) are in cloud units; ``nodes`` are (K, 3) positions and
``labels`` the node of each contraction input point (see ``graph.build_skeleton_graph``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from . import base, clean, contract, crossings, edges, loops, prune, roots, traits


@dataclass(frozen=True)
class Stages:
    """The stage functions of the skeleton path (defaults: rootscope's own)."""

    clean: Callable = clean.clean
    contract: Callable = contract.contract
    spanning_tree: Callable = edges.spanning_tree
    reconnect: Callable = edges.reconnect
    base: Callable = base.choose_base
    loops: Callable = loops.cut_loops
    prune: Callable = prune.root_tree_graph
    crossings: Callable = crossings.crossings_step
    roots: Callable = roots.decompose_and_refine
    traits: Callable = traits.compute_traits
