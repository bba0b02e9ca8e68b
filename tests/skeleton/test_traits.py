"""Known answers for rootscope.skeleton.traits on tiny trees written out by hand.

Every expected value is worked out from the coordinates in the test (a comment or a literal
expression), never by running the trait code on another input: a wrong formula fails here
even though the skeleton-vs-truth comparisons in test_known_answers.py would pass it.
"""

from math import cos, degrees, radians, sin, sqrt

import numpy as np
import pytest

from rootscope.skeleton.config import TraitsConfig, Visibility
from rootscope.skeleton.traits import (
    branching_angle,
    compute_traits,
    is_visible,
    path_lengths,
    per_root_table,
    visible_tree,
)
from rootscope.types import Root, RootTree

S2 = sqrt(2.0)


def approx(x):
    return pytest.approx(x, rel=1e-9, abs=1e-12)


def root(rid, points, radius, parent=-1, parent_node=-1, order=1):
    """A Root from explicit points; ``radius`` is one value for all points or one per point."""
    radii = np.broadcast_to(np.asarray(radius, float), (len(points),)).copy()
    return Root(
        id=rid, points=np.array(points, float), radii=radii, parent=parent, parent_node=parent_node, order=order
    )


# --------------------------------------------------------------------------- the trees


def straight():
    """One vertical root, 10 long, radius 2 -> 1 -> 0.5 down its two segments (4 and 6 long)."""
    return RootTree([root(0, [(0, 0, 0), (0, 0, -4), (0, 0, -10)], [2.0, 1.0, 0.5])])


def l_shape():
    """One root: 3 down, then 4 along x (4 points, all in the plane y = 0), radius 0.5."""
    return RootTree([root(0, [(0, 0, 0), (0, 0, -3), (2, 0, -3), (4, 0, -3)], 0.5)])


def comb():
    """A primary 10 long down the z axis (radius 0.5) with two laterals (radius 0.25):
    root 1 at node 3, (0,0,-3) -> (4,0,-3), perpendicular (90 deg), 4 long;
    root 2 at node 6, (0,0,-6) -> (0,3,-9), 45 deg down in the y-z plane, 3 sqrt2 long."""
    return RootTree(
        [
            root(0, [(0, 0, -i) for i in range(11)], 0.5),
            root(1, [(0, 0, -3), (2, 0, -3), (4, 0, -3)], 0.25, parent=0, parent_node=3, order=2),
            root(2, [(0, 0, -6), (0, 3, -9)], 0.25, parent=0, parent_node=6, order=2),
        ]
    )


def second_order():
    """comb() plus root 3 on root 1 at its node 1, (2,0,-3) -> (2,0,-12): 9 long, straight down
    (90 deg to its horizontal parent), radius 0.1, order 3."""
    t = comb()
    t.roots.append(root(3, [(2, 0, -3), (2, 0, -12)], 0.1, parent=1, parent_node=1, order=3))
    return t


# comb's length-weighted mean radius: 10 x 0.5 on the primary, (4 + 3 sqrt2) x 0.25 on the laterals
COMB_TOTAL = 10 + 4 + 3 * S2
COMB_RADIUS = (10 * 0.5 + (4 + 3 * S2) * 0.25) / COMB_TOTAL


# --------------------------------------------------------------------------- whole-plant traits


def test_root_count_counts_roots_with_two_or_more_points():
    assert compute_traits(straight()).root_count == 1
    assert compute_traits(comb()).root_count == 3
    assert compute_traits(second_order()).root_count == 4
    # a one-point root has no polyline: 1, not 2
    t = straight()
    t.roots.append(root(1, [(0, 0, -4)], 1.0, parent=0, parent_node=1, order=2))
    assert compute_traits(t).root_count == 1


def test_total_length_sums_root_polylines_laterals_from_branching_node():
    assert compute_traits(straight()).total_length == approx(4 + 6)
    assert compute_traits(l_shape()).total_length == approx(3 + 2 + 2)
    assert compute_traits(comb()).total_length == approx(10 + 4 + 3 * S2)
    assert compute_traits(second_order()).total_length == approx(10 + 4 + 3 * S2 + 9)


def test_longest_root_length_is_longest_single_root():
    assert compute_traits(straight()).longest_root_length == approx(10)
    assert compute_traits(l_shape()).longest_root_length == approx(7)
    assert compute_traits(comb()).longest_root_length == approx(10)  # not the 6 + 3 sqrt2 path


def test_path_lengths_base_to_each_tip():
    # root 1: 3 down the primary + 4; root 2: 6 + 3 sqrt2; root 3: 3 + 2 along root 1 + 9
    assert path_lengths(second_order()) == {
        0: approx(10),
        1: approx(3 + 4),
        2: approx(6 + 3 * S2),
        3: approx(3 + 2 + 9),
    }


def test_depth_is_longest_base_to_tip_path():
    assert compute_traits(straight()).depth == approx(10)
    assert compute_traits(l_shape()).depth == approx(7)
    # 6 along the primary then the 3 sqrt2 lateral = 10.24 > the primary's 10
    assert compute_traits(comb()).depth == approx(6 + 3 * S2)
    # 3 down the primary, 2 along root 1, 9 down root 3
    assert compute_traits(second_order()).depth == approx(14)


def test_max_depth_is_extent_along_up():
    assert compute_traits(straight()).max_depth == approx(10)
    assert compute_traits(l_shape()).max_depth == approx(3)  # the 4 along x adds none
    assert compute_traits(comb()).max_depth == approx(10)
    assert compute_traits(second_order()).max_depth == approx(12)  # root 3 ends at z = -12


def test_depth_is_never_less_than_the_reach_below_the_base():
    # the path to a point is at least its drop below the base
    for tree in (straight(), l_shape(), comb(), second_order()):
        t = compute_traits(tree)
        h = tree.all_points() @ tree.up
        assert t.depth >= float(tree.base @ tree.up) - h.min() - 1e-12
        assert t.max_depth == approx(float(tree.base @ tree.up) - h.min())  # nothing above the base


def test_max_depth_exceeds_depth_only_by_what_lies_above_the_base():
    # a lateral from 2 below the base up to 5 above it, 7 sqrt2 long: the extent is 5 + 10,
    # the longest path 2 + 7 sqrt2 = 11.9, so max_depth > depth, by no more than the 5 above
    t = comb()
    t.roots.append(root(3, [(0, 0, -2), (0, -7, 5)], 0.25, parent=0, parent_node=2, order=2))
    tr = compute_traits(t)
    assert tr.max_depth == approx(15)
    assert tr.depth == approx(max(6 + 3 * S2, 2 + sqrt(49 + 49)))
    assert tr.max_depth > tr.depth
    above = float((t.all_points() @ t.up).max() - t.base @ t.up)
    assert tr.max_depth - above <= tr.depth  # what is below the base is within the depth


def test_mean_branching_angle_straight_parent_and_child_give_geometric_angles():
    assert np.isnan(compute_traits(straight()).mean_branching_angle_deg)  # no laterals
    assert compute_traits(comb()).mean_branching_angle_deg == approx((90 + 45) / 2)
    assert compute_traits(second_order()).mean_branching_angle_deg == approx((90 + 45 + 90) / 3)


def test_width_is_largest_horizontal_extent():
    assert compute_traits(straight()).width == approx(0)  # vertical: one horizontal point
    assert compute_traits(l_shape()).width == approx(4)
    # horizontal points (0,0), (2,0), (4,0), (0,3): farthest pair (4,0)-(0,3) = 5
    assert compute_traits(comb()).width == approx(5)


def test_mean_radius_is_length_weighted_mean_of_segment_radii():
    # segments: 4 long at (2 + 1)/2 = 1.5, 6 long at (1 + 0.5)/2 = 0.75 -> (6 + 4.5) / 10
    assert compute_traits(straight()).mean_radius == approx((4 * 1.5 + 6 * 0.75) / 10)
    assert compute_traits(straight()).mean_radius == approx(1.05)
    assert compute_traits(l_shape()).mean_radius == approx(0.5)
    assert compute_traits(comb()).mean_radius == approx(COMB_RADIUS)


def test_root_density_is_length_over_box_padded_by_mean_radius():
    # straight: the centre-line box is 0 x 0 x 10, padded by 1.05 on every side
    assert compute_traits(straight()).root_density == approx(10 / (2.1 * 2.1 * 12.1))
    # L: box 4 x 0 x 3, padded by 0.5 -> 5 x 1 x 4
    assert compute_traits(l_shape()).root_density == approx(7 / 20)
    # comb: box x [0, 4], y [0, 3], z [-10, 0]
    m = COMB_RADIUS
    assert compute_traits(comb()).root_density == approx(COMB_TOTAL / ((4 + 2 * m) * (3 + 2 * m) * (10 + 2 * m)))


def test_convex_hull_volume_tetrahedron_box_and_flat():
    # comb's hull is the tetrahedron (0,0,0), (0,0,-10), (4,0,-3), (0,3,-9) (the other points lie
    # on its edge or its y = 0 face): |det[[0,0,-10],[4,0,-3],[0,3,-9]]| / 6 = |-10 x 12| / 6
    assert compute_traits(comb()).convex_hull_volume == approx(20)
    # a root through the 8 corners of a 1 x 2 x 3 box
    corners = [(0, 0, 0), (1, 0, 0), (1, 2, 0), (0, 2, 0), (0, 2, -3), (1, 2, -3), (1, 0, -3), (0, 0, -3)]
    assert compute_traits(RootTree([root(0, corners, 0.1)])).convex_hull_volume == approx(6)
    assert compute_traits(l_shape()).convex_hull_volume == 0.0  # 4 coplanar points
    assert compute_traits(straight()).convex_hull_volume == 0.0  # fewer than 4 points


def test_count_per_order():
    assert compute_traits(straight()).count_per_order == {1: 1}
    assert compute_traits(comb()).count_per_order == {1: 1, 2: 2}
    assert compute_traits(second_order()).count_per_order == {1: 1, 2: 2, 3: 1}


def test_units_pass_through():
    t = comb()
    t.units = "mm"
    assert compute_traits(t).units == "mm"


# --------------------------------------------------------------------------- the branching-angle rule


def test_angle_arc_is_capped_at_half_a_short_child():
    # parent radius 1 -> arc 8, but the child is 2 long: arc 1 reaches (1,0,-10), 90 deg;
    # the uncapped arc would reach its end (1,0,-11), 45 deg
    parent = root(0, [(0, 0, -i) for i in range(21)], 1.0)
    child = root(1, [(0, 0, -10), (1, 0, -10), (1, 0, -11)], 0.2, parent=0, parent_node=10, order=2)
    assert branching_angle(parent, child) == approx(90)


def test_angle_arc_is_8_parent_radii_on_a_long_child():
    # parent radius 0.5 -> arc 4 (half the 24-long child is 12): (4,0,-10) - (0,0,-10), 90 deg;
    # an arc of 12 would reach (4,0,-18): atan2(4, 8) off the vertical instead
    parent = root(0, [(0, 0, 0), (0, 0, -10), (0, 0, -20), (10, 0, -30)], 0.5)
    child = root(1, [(0, 0, -10), (4, 0, -10), (4, 0, -30)], 0.2, parent=0, parent_node=1, order=2)
    assert branching_angle(parent, child) == approx(90)


def test_angle_radii_come_from_traits_config():
    # as above with angle_arc_radii = 24: arc 12 reaches (4,0,-18), 4 + 8 along the child; the parent
    # chord runs from arc 10 - 12 < 0, so it is shifted to [0, 24]: (0,0,0) -> (0,0,-20) then
    # 4 along (10,0,-10)/(10 sqrt2), i.e. (2 sqrt2, 0, -20 - 2 sqrt2)
    parent = root(0, [(0, 0, 0), (0, 0, -10), (0, 0, -20), (10, 0, -30)], 0.5)
    child = root(1, [(0, 0, -10), (4, 0, -10), (4, 0, -30)], 0.2, parent=0, parent_node=1, order=2)
    t = RootTree([parent, child])
    dp = np.array([2 * S2, 0, -20 - 2 * S2])
    dc = np.array([4, 0, -8])
    want = degrees(np.arccos(dp @ dc / (np.linalg.norm(dp) * np.linalg.norm(dc))))
    assert compute_traits(t, TraitsConfig(angle_arc_radii=24)).mean_branching_angle_deg == approx(want)


def test_angle_parent_chord_is_centred_on_branching_node():
    # parent bends at the node; arc 8 x 0.5 = 4 each way: from (0,0,-6) to 4 along (1,0,-1)/sqrt2
    # past (0,0,-10), i.e. (2 sqrt2, 0, -10 - 2 sqrt2); child (-1,0,0)
    parent = root(0, [(0, 0, 0), (0, 0, -10), (10, 0, -20)], 0.5)
    child = root(1, [(0, 0, -10), (-10, 0, -10)], 0.2, parent=0, parent_node=1, order=2)
    dp = (2 * S2, 0.0, -4 - 2 * S2)
    want = degrees(np.arccos(-dp[0] / sqrt(dp[0] ** 2 + dp[2] ** 2)))
    assert branching_angle(parent, child) == approx(want)


def test_angle_parent_chord_shifted_inside_parent_start():
    # node at arc 1, arc 4: [-3, 5] is shifted to [0, 8]; parent arc 8 is 3/5 of the way from
    # (0,0,-5) to (3,0,-9): (1.8, 0, -7.4); child (1,0,0)
    parent = root(0, [(0, 0, 0), (0, 0, -1), (0, 0, -5), (3, 0, -9)], 0.5)
    child = root(1, [(0, 0, -1), (10, 0, -1)], 0.2, parent=0, parent_node=1, order=2)
    want = degrees(np.arccos(1.8 / sqrt(1.8**2 + 7.4**2)))
    assert branching_angle(parent, child) == approx(want)


def test_angle_parent_chord_shifted_inside_parent_tip():
    # parent arcs 0, 5, 10, 11; node at arc 10, arc 4: [6, 14] is shifted to [11 - 8, 11] = [3, 11]:
    # arc 3 is (1.8, 0, -2.4), arc 11 is (3, 0, -10); child (1,0,0)
    parent = root(0, [(0, 0, 0), (3, 0, -4), (3, 0, -9), (3, 0, -10)], 0.5)
    child = root(1, [(3, 0, -9), (13, 0, -9)], 0.2, parent=0, parent_node=2, order=2)
    want = degrees(np.arccos(1.2 / sqrt(1.2**2 + 7.6**2)))
    assert branching_angle(parent, child) == approx(want)


def test_angle_with_zero_parent_radius_uses_half_the_child():
    # 8 x 0 = 0: the arc is half the 4-long child, reaching (2,0,-10): 90 deg (its end: 45)
    parent = root(0, [(0, 0, -i) for i in range(21)], 0.0)
    child = root(1, [(0, 0, -10), (2, 0, -10), (2, 0, -12)], 0.2, parent=0, parent_node=10, order=2)
    assert branching_angle(parent, child) == approx(90)


def test_angle_of_a_60_degree_lateral():
    # child direction (sin 60, 0, -cos 60) off the downward primary
    parent = root(0, [(0, 0, -i) for i in range(21)], 0.5)
    child = root(
        1, [(0, 0, -10), (5 * sin(radians(60)), 0, -10 - 5 * cos(radians(60)))], 0.2, parent=0, parent_node=10, order=2
    )
    assert branching_angle(parent, child) == approx(60)


# --------------------------------------------------------------------------- per-root table


def test_per_root_table_rows():
    rows = per_root_table(second_order())
    assert [r["root_id"] for r in rows] == [0, 1, 2, 3]
    assert [r["parent_id"] for r in rows] == [-1, 0, 0, 1]
    assert [r["order"] for r in rows] == [1, 2, 2, 3]
    assert [r["parent_node"] for r in rows] == [-1, 3, 6, 1]
    assert [r["n_points"] for r in rows] == [11, 3, 2, 2]
    assert [r["length"] for r in rows] == [approx(10), approx(4), approx(3 * S2), approx(9)]
    assert np.isnan(rows[0]["branching_angle_deg"])
    assert [r["branching_angle_deg"] for r in rows[1:]] == [approx(90), approx(45), approx(90)]
    assert [r["path_length_to_tip"] for r in rows] == [approx(10), approx(7), approx(6 + 3 * S2), approx(14)]
    # base (0,0,0): tips at z = -10, -3, -9, -12
    assert [r["tip_depth"] for r in rows] == [approx(10), approx(3), approx(9), approx(12)]
    assert [r["mean_radius"] for r in rows] == [approx(0.5), approx(0.25), approx(0.25), approx(0.1)]


def test_tip_depth_is_measured_from_the_base():
    # the same tree moved to base (1, 2, 5): tips at z = -5, 2, -4, -7, still 10, 3, 9, 12 below it
    t = second_order()
    for r in t.roots:
        r.points = r.points + (1, 2, 5)
    t = RootTree(t.roots)
    np.testing.assert_array_equal(t.base, (1, 2, 5))
    assert [r["tip_depth"] for r in per_root_table(t)] == [approx(10), approx(3), approx(9), approx(12)]
    tr = compute_traits(t)
    assert (tr.max_depth, tr.depth) == (approx(12), approx(14))


# --------------------------------------------------------------------------- up = (0, 1, 0), tilted up


def y_up(tree):
    """The same tree turned so that -y is down: (x, y, z) -> (x, z, -y), a rotation."""
    for r in tree.roots:
        r.points = np.stack([r.points[:, 0], r.points[:, 2], -r.points[:, 1]], axis=1)
    return RootTree(tree.roots, up=(0, 1, 0))


def test_comb_with_up_along_y():
    t = y_up(comb())
    tr = compute_traits(t)
    assert tr.max_depth == approx(10)
    assert tr.width == approx(5)  # horizontal (x, z): (4, 0) and (0, -3)
    assert tr.depth == approx(6 + 3 * S2)
    assert tr.mean_branching_angle_deg == approx(67.5)
    m = COMB_RADIUS
    assert tr.root_density == approx(COMB_TOTAL / ((4 + 2 * m) * (10 + 2 * m) * (3 + 2 * m)))
    assert tr.convex_hull_volume == approx(20)
    assert [r["tip_depth"] for r in per_root_table(t)] == [approx(10), approx(3), approx(9)]


def tilted():
    """up = (1,0,1)/sqrt2; a primary straight down it, (0,0,0) -> (-3,0,-3) -> (-6,0,-6), and two
    horizontal laterals: (-3,0,-3) -> (0,0,-6), 3 sqrt2 along (1,0,-1)/sqrt2, and
    (-6,0,-6) -> (-6,4,-6), 4 along y. Horizontal positions: 0, (3,0,-3) and (0,4,0)."""
    return RootTree(
        [
            root(0, [(0, 0, 0), (-3, 0, -3), (-6, 0, -6)], 0.5),
            root(1, [(-3, 0, -3), (0, 0, -6)], 0.25, parent=0, parent_node=1, order=2),
            root(2, [(-6, 0, -6), (-6, 4, -6)], 0.25, parent=0, parent_node=2, order=2),
        ],
        up=(1, 0, 1),
    )


def test_tilted_up_depths():
    t = tilted()
    tr = compute_traits(t)
    assert tr.max_depth == approx(6 * S2)  # heights 0 down to (-6 - 6)/sqrt2
    assert tr.depth == approx(6 * S2 + 4)
    assert tr.mean_branching_angle_deg == approx(90)
    assert [r["tip_depth"] for r in per_root_table(t)] == [approx(6 * S2), approx(3 * S2), approx(6 * S2)]


def test_tilted_up_width_is_largest_extent_perpendicular_to_up():
    assert compute_traits(tilted()).width == approx(sqrt(3**2 + 4**2 + 3**2))


# --------------------------------------------------------------------------- Traits.row, empty trees


def test_row_column_order():
    t = RootTree(
        [
            root(0, [(0, 0, 0), (0, 0, -1)], 0.5),
            root(1, [(0, 0, -1), (1, 0, -1)], 0.2, parent=0, parent_node=1, order=2),
            root(2, [(1, 0, -1), (1, 0, -2)], 0.1, parent=1, parent_node=1, order=10),
        ],
        units="cm",
    )
    tr = compute_traits(t)
    row = tr.row()
    assert list(row) == [
        "root_count",
        "total_length",
        "longest_root_length",
        "depth",
        "max_depth",
        "mean_branching_angle_deg",
        "root_density",
        "units",
        "width",
        "mean_radius",
        "convex_hull_volume",
        "count_order_1",
        "count_order_2",
        "count_order_10",
    ]
    assert row["units"] == "cm"
    assert (row["count_order_1"], row["count_order_2"], row["count_order_10"]) == (1, 1, 1)
    assert row["total_length"] == approx(3)
    assert tr.to_dict()["count_per_order"] == {"1": 1, "2": 1, "10": 1}


def test_empty_tree():
    t = RootTree(roots=[], units="mm")
    tr = compute_traits(t)
    assert (tr.root_count, tr.total_length, tr.longest_root_length, tr.depth, tr.max_depth) == (0, 0, 0, 0, 0)
    assert np.isnan(tr.mean_branching_angle_deg)
    assert (tr.root_density, tr.width, tr.mean_radius, tr.convex_hull_volume) == (0, 0, 0, 0)
    assert tr.count_per_order == {}
    assert tr.units == "mm"
    assert list(tr.row())[-3:] == ["width", "mean_radius", "convex_hull_volume"]  # no count_order_ columns
    assert per_root_table(t) == []
    assert len(visible_tree(t)) == 0


def test_tree_of_one_point_roots_is_empty():
    tr = compute_traits(RootTree([root(0, [(0, 0, 0)], 1.0)]))
    assert (tr.root_count, tr.total_length, tr.depth, tr.count_per_order) == (0, 0, 0, {})


# --------------------------------------------------------------------------- visibility


RULE = Visibility(parent_radii=3, resolutions=2)


def test_is_visible_rule():
    assert is_visible(6.0, 2.0, rule=RULE)  # 6 >= 3 x 2
    assert not is_visible(5.9, 2.0, rule=RULE)
    assert is_visible(4.0, 0.0, resolution=2.0, rule=RULE)  # 4 >= 2 x 2
    assert not is_visible(3.9, 0.0, resolution=2.0, rule=RULE)
    assert not is_visible(4.0, 0.0, min_root_length=4.5, rule=RULE)
    assert is_visible(4.5, 0.0, min_root_length=4.5, rule=RULE)
    assert not is_visible(5.0, 1.0, resolution=3.0, rule=RULE)  # passes 3 x 1, fails 2 x 3
    assert is_visible(0.0, 0.0)  # first-order root, no resolution, no floor: nothing to fail


def visibility_tree():
    """A primary 10 long (radius 1, but 2 at node 5) with laterals
    1 at node 5, 6 long (= 3 x 2);  2 at node 5, 5.9 long (< 3 x 2, though >= 3 x 1);
    3 on root 2, 20 long;  4 at node 2, 3.5 long;  5 at node 2, 4 long;
    6 a second first-order root, 3 long."""
    radii = [1.0] * 11
    radii[5] = 2.0
    return RootTree(
        [
            root(0, [(0, 0, -i) for i in range(11)], radii),
            root(1, [(0, 0, -5), (6, 0, -5)], 0.3, parent=0, parent_node=5, order=2),
            root(2, [(0, 0, -5), (0, 5.9, -5)], 0.3, parent=0, parent_node=5, order=2),
            root(3, [(0, 5.9, -5), (0, 5.9, -25)], 0.1, parent=2, parent_node=1, order=3),
            root(4, [(0, 0, -2), (-3.5, 0, -2)], 0.3, parent=0, parent_node=2, order=2),
            root(5, [(0, 0, -2), (0, -4, -2)], 0.3, parent=0, parent_node=2, order=2),
            root(6, [(0, 0, 0), (-3, 0, 0)], 0.3),
        ]
    )


def kept(tree):
    return [r.id for r in tree.roots]


def test_visible_tree_uses_parent_radius_at_branching_node_and_drops_descendants():
    # 2 fails 3 x 2 at node 5 (it would pass 3 x 1 elsewhere); 3 goes with it though 20 long
    assert kept(visible_tree(visibility_tree(), rule=RULE)) == [0, 1, 4, 5, 6]


def test_visible_tree_resolution():
    # resolution 2: at least 4 long; drops 4 (3.5) and the first-order 6 (3)
    assert kept(visible_tree(visibility_tree(), resolution=2.0, rule=RULE)) == [0, 1, 5]


def test_visible_tree_min_root_length():
    # floor 4.5: drops 4 (3.5), 5 (4) and 6 (3)
    assert kept(visible_tree(visibility_tree(), min_root_length=4.5, rule=RULE)) == [0, 1]


def test_visible_tree_reads_parent_radii_and_resolutions_from_rule():
    # 1 x the parent radius, 1 x the resolution 3.5: 2 (5.9 >= 2) and so 3 stay; 6 (3) goes
    rule = Visibility(parent_radii=1, resolutions=1)
    assert kept(visible_tree(visibility_tree(), resolution=3.5, rule=rule)) == [0, 1, 2, 3, 4, 5]


def test_visible_tree_records_its_rule():
    v = visible_tree(visibility_tree(), resolution=2.0, min_root_length=1.0, rule=RULE)
    assert v.metadata["visibility"] == {"parent_radii": 3, "resolutions": 2, "resolution": 2.0, "min_root_length": 1.0}


def test_visibility_rule_min_root_length_applies():
    rule = Visibility(parent_radii=3, resolutions=2, min_root_length=4.5)
    assert not is_visible(4.0, 0.0, rule=rule)
    assert kept(visible_tree(visibility_tree(), rule=rule)) == [0, 1]


def test_visibility_rule_resolution_applies():
    rule = Visibility(parent_radii=3, resolutions=2, resolution=2.0)
    assert not is_visible(3.0, 0.0, rule=rule)
    assert kept(visible_tree(visibility_tree(), rule=rule)) == [0, 1, 5]
