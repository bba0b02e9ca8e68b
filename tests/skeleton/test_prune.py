"""The spur rule's floor in node spacings (``Pruning.min_spacings``, issue 16)."""

import dataclasses

import numpy as np
import pytest

from rootscope.skeleton.config import GraphConfig
from rootscope.skeleton.prune import root_tree_graph

SPACING = 1.0


def _comb(branch_lengths):
    """A straight parent of 21 nodes along -z (the base on top) with one side branch per
    entry, leaving every 5th node along +x in whole node spacings (the last node of a branch
    of length 1.5 sits half a spacing further). Every node is its own input point, so the
    radii are 0 and only the floor decides."""
    nodes = [(0.0, 0.0, -float(i)) for i in range(21)]
    edges = [(i, i + 1) for i in range(20)]
    for b, length in enumerate(branch_lengths):
        at = 5 * (b + 1)
        prev, x = at, 0.0
        steps = int(np.ceil(length))
        for s in range(steps):
            x = min(float(s + 1), length)
            nodes.append((x, 0.0, -float(at)))
            edges.append((prev, len(nodes) - 1))
            prev = len(nodes) - 1
    nodes = np.array(nodes)
    return nodes, np.array(edges), np.arange(len(nodes)), nodes.copy()


def _tips(min_spacings, branch_lengths):
    nodes, edges, labels, original = _comb(branch_lengths)
    cfg = GraphConfig()
    cfg = dataclasses.replace(cfg, prune=dataclasses.replace(cfg.prune, min_spacings=min_spacings, smooth_iterations=0))
    g = root_tree_graph(nodes, edges, labels, original, np.array([0.0, 0.0, 1.0]), cfg, SPACING, 0.01, 0)
    deg = np.bincount(g.edges.ravel(), minlength=len(g.nodes))
    return sorted(round(float(g.nodes[u, 0]), 3) for u in np.flatnonzero(deg == 1) if u != g.base)


def test_a_branch_shorter_than_two_spacings_is_a_spur():
    # the parent's own tip (x = 0) and the branches of 2.5 and 4 spacings stay; 1.5 goes
    assert _tips(2.0, [1.5, 2.5, 4.0]) == [0.0, 2.5, 4.0]


@pytest.mark.parametrize("min_spacings", [0.0, 1.0])
def test_a_lower_floor_keeps_the_short_branch(min_spacings):
    assert _tips(min_spacings, [1.5, 2.5, 4.0]) == [0.0, 1.5, 2.5, 4.0]
