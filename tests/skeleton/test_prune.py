"""Issue 16's rules for short branches and fine roots: the spur floor in node spacings
(``Pruning.min_spacings``), tips that do not protrude (``RootsConfig.visible_tips``) and the
contraction's neighbour reach on lines (``WLBCConfig.reach``)."""

import dataclasses

import numpy as np
import pytest

from rootscope.skeleton.config import GraphConfig, WLBCConfig
from rootscope.skeleton.contract import _within_reach
from rootscope.skeleton.directions import knn
from rootscope.skeleton.prune import root_tree_graph
from rootscope.skeleton.roots import drop_hidden_tips
from rootscope.types import Root, RootTree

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


def _lateral(rid, parent, start, length, radius=0.2):
    pts = np.array([start, (start[0] + length, start[1], start[2])])
    return Root(rid, pts, np.full(2, radius), parent=parent, parent_node=1, order=2)


def test_a_tip_lateral_shorter_than_three_parent_radii_is_dropped():
    primary = Root(0, np.array([(0.0, 0, 0), (0, 0, -5.0), (0, 0, -10.0)]), np.full(3, 1.0))
    short = _lateral(1, 0, (0.0, 0, -5.0), 2.0)  # 2 < 3 x 1.0: does not protrude
    long = _lateral(2, 0, (0.0, 0, -5.0), 4.0)
    stub = _lateral(3, 0, (0.0, 0, -5.0), 2.0)  # as short, but it carries a lateral of its own
    child = Root(4, np.array([(2.0, 0, -5.0), (2.0, 3.0, -5.0)]), np.full(2, 0.1), parent=3, parent_node=1, order=3)
    tree = RootTree([primary, short, long, stub, child], units="mm")
    assert sorted(r.id for r in drop_hidden_tips(tree, 3.0).roots) == [0, 2, 3, 4]
    assert drop_hidden_tips(tree, 0.0) is tree


def test_the_reach_trims_neighbours_on_a_line_only():
    line = np.stack([np.arange(40) * 1.0, np.zeros(40), np.zeros(40)], 1)  # a root thinner than the voxel
    gx, gy = np.meshgrid(np.arange(10.0), np.arange(10.0))
    sheet = np.stack([gx.ravel(), gy.ravel(), np.full(100, 50.0)], 1)  # a thick root's surface, far away
    pts = np.vstack([line, sheet])
    dist, nbrs = knn(pts, 12)
    got = _within_reach(pts, dist, nbrs, WLBCConfig())
    own = np.arange(len(pts))[:, None]
    kept = (got != own).sum(1)
    assert (kept[5:35] == 6).all()  # mid-line: the 4th nearest is 2 away, so 3 spacings either way
    assert (kept[40:] == 12).all()  # the sheet is no line: every neighbour stays
    assert (_within_reach(pts, dist, nbrs, WLBCConfig(reach=0.0)) == nbrs).all()


def test_the_debug_record_of_a_spur_holds_its_junction_points_and_parent_axis():
    nodes, edges, labels, original = _comb([1.5, 2.5, 4.0])
    cfg = GraphConfig()
    cfg = dataclasses.replace(cfg, prune=dataclasses.replace(cfg.prune, min_spacings=2.0, smooth_iterations=0))
    debug: dict = {}
    root_tree_graph(nodes, edges, labels, original, np.array([0.0, 0.0, 1.0]), cfg, SPACING, 0.01, 0, debug)
    (spur,) = debug["pruned"]  # the branch of 1.5 spacings at node 5
    np.testing.assert_array_equal(spur["junction"], (0.0, 0.0, -5.0))
    np.testing.assert_array_equal(spur["points"], [(1.5, 0.0, -5.0), (1.0, 0.0, -5.0)])  # tip first
    np.testing.assert_array_equal(spur["upstream"][:, 2], [-4.0, -3.0, -2.0, -1.0, 0.0])
    np.testing.assert_array_equal(np.array(spur["children"]), [(0.0, 0.0, -6.0)])
