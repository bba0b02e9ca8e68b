"""Known answers for rootscope.skeleton.roots.join_broken_roots: a thin root the skeleton
broke, its rest hung from a neighbour, is joined back; anything else is left alone.

The trees are built by hand: a vertical primary, a lateral A running +x whose tip ends at
(5, 0, -10) (the skeleton lost the stretch after it), and a lateral B from lower on the
primary whose early part comes within one node of A's tip and then runs on along +x: the
rest of A. Node spacing 1, radii 0.05, scanner resolution 0.1.
"""

from dataclasses import replace

import numpy as np
import pytest

from rootscope.skeleton.config import RootsConfig
from rootscope.skeleton.roots import join_broken_roots
from rootscope.types import Root, RootTree

RADIUS, RESOLUTION, SPACING = 0.05, 0.1, 1.0


def root(rid, points, parent=-1, parent_node=-1, order=1, radius=RADIUS):
    pts = np.array(points, float)
    return Root(rid, pts, np.full(len(pts), radius), parent, parent_node, order)


PRIMARY = [(0.0, 0.0, -float(z)) for z in range(21)]
A = [(float(x), 0.0, -10.0) for x in range(6)]  # from primary node 10, tip (5, 0, -10)
B_STUB = [(0.0, 0.0, -12.0), (2.0, 0.0, -12.0), (4.0, 0.0, -11.5), (5.5, 0.0, -11.0)]
B_REST = [(float(x), 0.0, -10.0) for x in range(6, 17)]  # (6, 0, -10) is node 4 of B


def tree(b_rest=B_REST, radius=RADIUS, extra=()):
    roots = [
        root(0, PRIMARY, radius=radius),
        root(1, A, 0, 10, 2, radius=radius),
        root(2, B_STUB + list(b_rest), 0, 12, 2, radius=radius),
        *extra,
    ]
    return RootTree(roots=roots, units="cm")


def test_a_broken_thin_root_is_joined_into_one_root_with_both_lengths():
    t = tree()
    out = join_broken_roots(t, SPACING, RESOLUTION)
    assert [r.id for r in out.roots] == [0, 1]
    a = out.by_id()[1]
    # A's six nodes, then B from its node nearest A's tip on: 5 + 1 + 10 long
    np.testing.assert_allclose(a.points, np.array(A + B_REST))
    assert a.length == pytest.approx(16.0)
    assert (a.parent, a.parent_node, a.order) == (0, 10, 2)
    assert len(t.roots) == 3, "the input tree is left as it was"


def test_laterals_of_the_joined_piece_move_to_the_root_it_joins_at_the_same_point():
    c = root(3, [B_REST[6], (10.0, 0.0, -13.0), (10.0, 0.0, -16.0)], 2, 4 + 6, 3)
    out = join_broken_roots(tree(extra=[c]), SPACING, RESOLUTION)
    moved = out.by_id()[3]
    a = out.by_id()[1]
    assert moved.parent == 1 and moved.order == 3
    np.testing.assert_allclose(a.points[moved.parent_node], moved.points[0])


def test_a_lateral_that_turns_away_from_the_tip_is_not_joined():
    down = [(5.5, 0.0, -10.0 - k) for k in range(1, 12)]  # passes the tip, then turns straight down
    out = join_broken_roots(tree(b_rest=[(5.5, 0.0, -10.0)] + down), SPACING, RESOLUTION)
    assert len(out.roots) == 3


def test_a_lateral_that_passes_the_tip_farther_than_the_gap_is_not_joined():
    cfg = RootsConfig(join_gap=0.5)  # B's nearest node is 1 node spacing from A's tip
    assert len(join_broken_roots(tree(), SPACING, RESOLUTION, cfg).roots) == 3
    assert len(join_broken_roots(tree(), SPACING, RESOLUTION, replace(cfg, join_gap=1.5)).roots) == 2


def test_roots_thicker_than_the_resolution_are_not_joined():
    assert len(join_broken_roots(tree(radius=0.3), SPACING, RESOLUTION).roots) == 3


@pytest.mark.parametrize(
    "spacing,resolution,cfg", [(1.0, 0.0, None), (1.0, 0.1, RootsConfig(join_gap=0.0)), (0.0, 0.1, None)]
)
def test_no_resolution_or_no_gap_leaves_the_tree_as_it_is(spacing, resolution, cfg):
    t = tree()
    assert join_broken_roots(t, spacing, resolution, cfg) is t


def test_a_lateral_is_not_joined_onto_the_tip_of_its_own_parent():
    # B hangs from A: the decomposition already chose which of the two continues A
    t = tree()
    b = t.roots[2]
    b.parent, b.parent_node = 1, 3
    out = join_broken_roots(t, SPACING, RESOLUTION)
    assert len(out.roots) == 3
