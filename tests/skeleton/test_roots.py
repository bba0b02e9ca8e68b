"""Known answers for rootscope.skeleton.roots (decompose, refine_junctions) on hand-built graphs.

All edges of the decomposition graphs are 1 long and all radii 0.1, so the direction arc at a
branching node is max(arc_radii 6 x 0.1, arc_edges 6 x spacing 1) = 6: the incoming direction
is read from 12 to 6 upstream, a child's from 6 to 12 downstream (from the node to its end
when the child is shorter). Trunks are 13 edges, so the incoming direction is the trunk's.
"""

from dataclasses import replace
from math import cos, radians, sin

import numpy as np
import pytest

from rootscope.skeleton.config import RootsConfig
from rootscope.skeleton.roots import decompose, refine_junctions
from rootscope.types import Root, RootTree, SkeletonGraph


def approx(x):
    return pytest.approx(x, rel=1e-9, abs=1e-12)


class Builder:
    """Nodes and edges written out chain by chain; ``chain`` hangs points from node ``at``."""

    def __init__(self, first):
        self.nodes = [tuple(float(c) for c in first)]
        self.edges = []

    def chain(self, at, points):
        idx = []
        for p in points:
            self.nodes.append(tuple(float(c) for c in p))
            k = len(self.nodes) - 1
            self.edges.append((at, k))
            idx.append(k)
            at = k
        return idx

    def graph(self, base=0, radius=0.1):
        nodes = np.array(self.nodes)
        return SkeletonGraph(
            nodes=nodes,
            edges=np.array(self.edges, dtype=np.int64).reshape(-1, 2),
            radii=np.full(len(nodes), radius),
            base=base,
        )


def ray(start, direction_deg, n, step=1.0):
    """n points step apart from ``start`` (excluded), direction_deg off straight down in x-z."""
    t = radians(direction_deg)
    d = np.array([sin(t), 0.0, -cos(t)])
    return [tuple(np.asarray(start, float) + step * j * d) for j in range(1, n + 1)]


TRUNK = [(0, 0, -i) for i in range(1, 14)]  # below the base (0,0,0); node 13 is (0,0,-13)
J = (0.0, 0.0, -13.0)


def trunk():
    b = Builder((0, 0, 0))
    b.chain(0, TRUNK)
    return b


# --------------------------------------------------------------------------- decompose


def test_straight_chain_is_one_first_order_root():
    b = Builder((0, 0, 0))
    b.chain(0, [(0, 0, -i) for i in range(1, 6)])
    t = decompose(b.graph())
    assert len(t) == 1
    r = t.roots[0]
    assert (r.id, r.parent, r.parent_node, r.order) == (0, -1, -1, 1)
    np.testing.assert_array_equal(r.points, [(0, 0, -i) for i in range(6)])
    assert r.length == approx(5)
    np.testing.assert_array_equal(t.base, (0, 0, 0))


def test_chain_root_runs_from_the_base_whatever_its_index():
    # nodes listed tip first, the base is the last one: the root is (0,0,0) -> (0,0,-4)
    nodes = np.array([(0, 0, -4), (0, 0, -3), (0, 0, -2), (0, 0, -1), (0, 0, 0)], float)
    g = SkeletonGraph(nodes=nodes, edges=np.array([(0, 1), (1, 2), (2, 3), (3, 4)]), radii=np.full(5, 0.1), base=4)
    (r,) = decompose(g).roots
    np.testing.assert_array_equal(r.points, nodes[::-1])


def test_root_start_takes_the_radius_of_its_second_node():
    # radii 9, 1, 2, 3 along the chain -> 1, 1, 2, 3: the base's radius is not this root's
    b = Builder((0, 0, 0))
    b.chain(0, [(0, 0, -1), (0, 0, -2), (0, 0, -3)])
    g = b.graph()
    g.radii = np.array([9.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(decompose(g).roots[0].radii, [1.0, 1.0, 2.0, 3.0])


def test_y_straight_child_continues_60_degree_child_is_order_2_lateral_at_junction():
    b = trunk()
    b.chain(13, ray(J, 0, 8))  # straight on, 8 long
    b.chain(13, ray(J, 60, 5))  # turns 60 deg, 5 long
    t = decompose(b.graph())
    assert len(t) == 2
    main, lat = t.roots
    assert (main.order, main.parent, main.parent_node) == (1, -1, -1)
    np.testing.assert_allclose(main.points, [(0, 0, -i) for i in range(22)], atol=1e-12)
    assert (lat.id, lat.order, lat.parent, lat.parent_node) == (1, 2, 0, 13)
    np.testing.assert_allclose(lat.points, [J] + ray(J, 60, 5), atol=1e-12)


def test_y_turn_beyond_slack_beats_length_straight_child_still_continues():
    # the 60 deg child is 20 long, the straight one 5: 60 > 0 + 30 deg slack, so length is not asked
    b = trunk()
    b.chain(13, ray(J, 0, 5))
    b.chain(13, ray(J, 60, 20))
    main, lat = decompose(b.graph()).roots
    assert main.length == approx(13 + 5)
    np.testing.assert_allclose(main.points[-1], (0, 0, -18), atol=1e-12)
    assert (lat.order, lat.parent, lat.parent_node) == (2, 0, 13)
    assert lat.length == approx(20)


@pytest.mark.parametrize("a_len, b_len, winner", [(5, 8, "b"), (8, 5, "a")])
def test_children_within_slack_compete_on_length_the_longer_continues(a_len, b_len, winner):
    # A turns 10 deg, B 35 deg the other way: 35 <= 10 + 30, so both compete
    b = trunk()
    a_pts = ray(J, 10, a_len)
    b_pts = ray(J, -35, b_len)
    b.chain(13, a_pts)
    b.chain(13, b_pts)
    main, lat = decompose(b.graph()).roots
    cont, other = (a_pts, b_pts) if winner == "a" else (b_pts, a_pts)
    np.testing.assert_allclose(main.points, [(0, 0, 0)] + TRUNK + cont, atol=1e-12)
    np.testing.assert_allclose(lat.points, [J] + other, atol=1e-12)
    assert (lat.order, lat.parent_node) == (2, 13)


def test_children_leaving_the_base_are_all_first_order_roots():
    # straight down 6, 45 deg 4, horizontal 3: no root continues through the base
    b = Builder((0, 0, 0))
    b.chain(0, [(0, 0, -i) for i in range(1, 7)])
    b.chain(0, ray((0, 0, 0), 45, 4))
    b.chain(0, [(0, i, 0) for i in range(1, 4)])
    t = decompose(b.graph())
    assert len(t) == 3
    for r in t.roots:
        assert (r.order, r.parent, r.parent_node) == (1, -1, -1)
        np.testing.assert_array_equal(r.points[0], (0, 0, 0))
    assert sorted(r.length for r in t.roots) == [approx(3), approx(4), approx(6)]


def test_lateral_starts_at_its_branching_node_and_its_length_includes_that_segment():
    # a perpendicular lateral of 3 edges 2 long from (0,0,-13): length 3 x 2 = 6, not 4
    b = trunk()
    b.chain(13, ray(J, 0, 5))
    b.chain(13, [(2, 0, -13), (4, 0, -13), (6, 0, -13)])
    g = b.graph()
    g.radii[-3:] = [0.3, 0.2, 0.1]  # the lateral's own nodes
    main, lat = decompose(g).roots
    np.testing.assert_array_equal(lat.points, [J, (2, 0, -13), (4, 0, -13), (6, 0, -13)])
    assert lat.length == approx(6)
    assert lat.parent_node == 13
    np.testing.assert_array_equal(lat.points[0], main.points[lat.parent_node])
    # the branching node carries the lateral's first own radius, not the parent's 0.1
    np.testing.assert_array_equal(lat.radii, [0.3, 0.3, 0.2, 0.1])


def test_lateral_of_a_lateral_is_order_3_on_the_lateral():
    # a 60 deg lateral 13 edges to a branching node T13, then on along it 4 and off it along +y 3
    b = trunk()
    b.chain(13, ray(J, 0, 5))
    lat_pts = ray(J, 60, 13)
    b.chain(13, lat_pts)
    t13 = np.asarray(lat_pts[-1])
    b.chain(len(b.nodes) - 1, ray(t13, 60, 4, step=1.0))
    b.chain(len(b.nodes) - 5, [tuple(t13 + (0, j, 0)) for j in range(1, 4)])
    t = decompose(b.graph())
    assert [(r.id, r.order, r.parent, r.parent_node) for r in t.roots] == [(0, 1, -1, -1), (1, 2, 0, 13), (2, 3, 1, 13)]
    assert t.roots[1].length == approx(13 + 4)
    np.testing.assert_allclose(t.roots[2].points, [t13] + [t13 + (0, j, 0) for j in range(1, 4)], atol=1e-12)


def test_near_the_base_the_incoming_direction_is_minus_up():
    # up = (0,1,0); the base is 2 edges from the junction (2,0,0), closer than the arc, so the
    # incoming direction is -up = (0,-1,0): the child down -y turns 0 deg, the one on along +x
    # 90 deg, and the -y child continues although the +x one is longer
    b = Builder((0, 0, 0))
    b.chain(0, [(1, 0, 0), (2, 0, 0)])
    b.chain(2, [(2 + i, 0, 0) for i in range(1, 6)])
    b.chain(2, [(2, -i, 0) for i in range(1, 5)])
    t = decompose(b.graph(), up=(0, 1, 0))
    np.testing.assert_array_equal(t.up, (0, 1, 0))
    main, lat = t.roots
    np.testing.assert_array_equal(main.points, [(0, 0, 0), (1, 0, 0), (2, 0, 0)] + [(2, -i, 0) for i in range(1, 5)])
    assert (lat.order, lat.parent_node) == (2, 2)
    np.testing.assert_array_equal(lat.points[-1], (7, 0, 0))


def test_straightness_slack_comes_from_roots_config():
    # with a 70 deg slack the 60 deg child, 20 long, competes with the straight 5 and wins
    b = trunk()
    b.chain(13, ray(J, 0, 5))
    b.chain(13, ray(J, 60, 20))
    main, lat = decompose(b.graph(), cfg=RootsConfig(straightness_slack_deg=70)).roots
    assert main.length == approx(13 + 20)
    assert lat.length == approx(5)


# --------------------------------------------------------------------------- radius at a junction
# Continuation by radius (issue 16): a child clearly thinner (< thin_ratio 0.6 x the reference)
# than the root it leaves is a lateral, however long and straight; children of the root's own
# radius compete on direction, then length, as before. The settings are spelled out (RADIUS):
# the default leaves the test off (thin_ratio 0; docs/benchmarks.md says why).
RADIUS = RootsConfig(thin_ratio=0.6, radius_reference="own", bend_max_deg=90.0, radius_window=2.0)


def with_radii(b, radius, chains):
    """The builder's graph with ``radius`` everywhere and each (node indices, r) of ``chains``."""
    g = b.graph(radius=radius)
    for idx, r in chains:
        g.radii[idx] = r
    return g


def test_a_primary_that_bends_70_degrees_at_a_floor_keeps_going():
    # radius 0.1: at the floor the primary turns 70 deg and runs 20 along it; a thin lateral
    # (radius 0.03) leaves there 15 deg off the incoming direction. By direction alone the
    # lateral continues (70 > 15 + 30 deg slack): the primary would end at the floor.
    b = trunk()
    along = b.chain(13, ray(J, 70, 20))
    lat = b.chain(13, ray(J, 15, 8))
    g = with_radii(b, 0.1, [(lat, 0.03)])
    main, lateral = decompose(g, cfg=RADIUS).roots
    np.testing.assert_allclose(main.points, [(0, 0, 0)] + TRUNK + ray(J, 70, 20), atol=1e-12)
    assert main.length == approx(13 + 20)
    assert (lateral.order, lateral.parent, lateral.parent_node) == (2, 0, 13)
    assert lateral.length == approx(8)
    # the same graph without the radius test: the old rule hands the primary to the lateral
    old, _ = decompose(g, cfg=RootsConfig(thin_ratio=0.0)).roots
    assert old.length == approx(13 + 8)
    assert len(along) == 20


def test_a_long_thin_lateral_just_above_the_primary_tip_does_not_take_over():
    # in cm: nodes 0.1 apart, primary radius 0.05 down to its tip 0.3 below the junction;
    # a lateral of radius 0.02 leaves there 20 deg off, 3 cm long. Both are within the
    # direction slack and the lateral is 10x longer: by length it would take over.
    b = Builder((0, 0, 0))
    b.chain(0, [(0, 0, -0.1 * i) for i in range(1, 31)])  # 3 cm, node 30 at (0,0,-3)
    jn = (0.0, 0.0, -3.0)
    b.chain(30, ray(jn, 0, 3, step=0.1))
    lat = b.chain(30, ray(jn, 20, 30, step=0.1))
    g = with_radii(b, 0.05, [(lat, 0.02)])
    main, lateral = decompose(g, cfg=RADIUS).roots
    assert main.length == approx(3.3)
    np.testing.assert_allclose(main.points[-1], (0, 0, -3.3), atol=1e-12)
    assert (lateral.order, lateral.parent_node, round(lateral.length, 9)) == (2, 30, 3.0)
    assert decompose(g, cfg=RootsConfig(thin_ratio=0.0)).roots[0].length == approx(6.0)


def test_a_thin_lateral_is_judged_past_its_junction_blob():
    # the lateral's first 3 nodes sit in the junction blob (radius 0.1, the parent's); past
    # the blob it is 0.03: still a lateral
    b = trunk()
    b.chain(13, ray(J, 70, 20))
    lat = b.chain(13, ray(J, 15, 20))
    g = with_radii(b, 0.1, [(lat, 0.03), (lat[:3], 0.1)])
    assert decompose(g, cfg=RADIUS).roots[0].length == approx(13 + 20)
    np.testing.assert_allclose(decompose(g, cfg=RADIUS).roots[0].points[-1], ray(J, 70, 20)[-1], atol=1e-12)


def test_a_fibrous_crown_of_equal_radius_still_splits_by_direction():
    # equal radii: the straight child continues although the 60 deg one is 4x longer,
    # and within the slack the longer continues
    b = trunk()
    b.chain(13, ray(J, 0, 5))
    b.chain(13, ray(J, 60, 20))
    main, lat = decompose(b.graph(radius=0.1), cfg=RADIUS).roots
    assert (main.length, lat.length) == (approx(18), approx(20))
    b = trunk()
    b.chain(13, ray(J, 10, 5))
    b.chain(13, ray(J, -35, 8))
    main, lat = decompose(b.graph(radius=0.1), cfg=RADIUS).roots
    assert (main.length, lat.length) == (approx(21), approx(5))


def test_when_every_child_is_thinner_than_the_parent_direction_decides_or_the_thickest_with_min():
    # a parent radius of 0.3 (the blob inflates it, or the root tapers) and children of
    # 0.1 (50 deg off) and 0.04 (straight, longer): against the root's own radius both are
    # thin, so direction then length decide as before; with the "min" reference (the
    # thickest child's) the 0.1 child matches and takes over from the thin straight one
    b = trunk()
    thick = b.chain(13, ray(J, 50, 6))
    thin = b.chain(13, ray(J, 0, 15))
    g = with_radii(b, 0.3, [(thick, 0.1), (thin, 0.04)])
    assert decompose(g, cfg=RADIUS).roots[0].length == approx(13 + 15)
    assert decompose(g, cfg=replace(RADIUS, radius_reference="min")).roots[0].length == approx(13 + 6)
    # children of 0.1 and 0.08 both match the thickest: direction then length as before
    g = with_radii(b, 0.3, [(thick, 0.1), (thin, 0.08)])
    assert decompose(g, cfg=replace(RADIUS, radius_reference="min")).roots[0].length == approx(13 + 15)


def test_a_bend_beyond_bend_max_deg_is_not_taken_over_by_radius():
    # the thick child turns 100 deg: more than bend_max_deg (90), so the thin straight one continues
    b = trunk()
    b.chain(13, ray(J, 100, 20))
    lat = b.chain(13, ray(J, 15, 8))
    g = with_radii(b, 0.1, [(lat, 0.03)])
    assert decompose(g, cfg=RADIUS).roots[0].length == approx(13 + 8)
    assert decompose(g, cfg=replace(RADIUS, bend_max_deg=120)).roots[0].length == approx(13 + 20)


SPLIT = RootsConfig(split_ratio=0.6, split_gap=2.0, split_window=6.0)


def test_a_root_that_runs_on_into_a_thin_lateral_is_split_where_it_thins():
    # the primary's tip stub was pruned, so its lateral is the only child and the walk runs
    # on: 30 nodes of radius 0.1, then 30 of 0.03 turning 20 deg off. With the split the
    # primary ends at node 30 and the thin rest is its order-2 lateral there
    b = Builder((0, 0, 0))
    b.chain(0, [(0, 0, -i) for i in range(1, 31)])
    thin = b.chain(30, ray((0, 0, -30), 20, 30))
    g = with_radii(b, 0.1, [(thin, 0.03)])
    (whole,) = decompose(g).roots
    assert whole.length == approx(60)
    main, lat = decompose(g, cfg=SPLIT).roots
    assert main.length == approx(30) and lat.length == approx(30)
    assert (main.id, lat.id, lat.parent, lat.parent_node, lat.order) == (0, 1, 0, 30, 2)
    np.testing.assert_allclose(lat.points[0], (0, 0, -30), atol=1e-12)
    assert lat.radii[0] == approx(0.03)


def test_radius_noise_and_a_short_thin_tip_do_not_split_a_root():
    rng = np.random.default_rng(0)
    b = Builder((0, 0, 0))
    b.chain(0, [(0, 0, -i) for i in range(1, 61)])
    g = b.graph()
    g.radii = 0.1 * rng.uniform(0.75, 1.25, len(g.radii))  # +-25 % along the root
    assert len(decompose(g, cfg=SPLIT)) == 1
    g.radii = np.full(len(g.radii), 0.1)
    g.radii[-12:] = 0.03  # a thinning tip of 12 nodes: shorter than 2 x (gap + window) = 16
    assert len(decompose(g, cfg=SPLIT)) == 1


def test_laterals_on_the_thin_part_move_to_the_new_root():
    b = Builder((0, 0, 0))
    b.chain(0, [(0, 0, -i) for i in range(1, 31)])
    thin = b.chain(30, [(0, 0, -30 - i) for i in range(1, 31)])
    sub = b.chain(thin[14], ray((0, 0, -45), 80, 6))  # on the thin part, 15 below the drop
    upper = b.chain(10, ray((0, 0, -10), 80, 6))  # on the thick part
    g = with_radii(b, 0.1, [(thin, 0.03), (sub, 0.01), (upper, 0.03)])
    roots = decompose(g, cfg=SPLIT).roots
    assert [r.parent for r in roots] == [-1, 0, 0, 2]  # parents first (by branching node), ids = positions
    main, up_lat, thin_lat, sub_lat = roots
    assert (up_lat.parent_node, thin_lat.parent_node, sub_lat.parent_node) == (10, 30, 15)
    assert [r.order for r in roots] == [1, 2, 2, 3]
    np.testing.assert_allclose(sub_lat.points[0], thin_lat.points[15], atol=1e-12)


# --------------------------------------------------------------------------- refine_junctions


def kinked_tree(lateral):
    """A primary (0,0,0) -> (0,0,-40), node i at (0,0,-i), radius 1, and one lateral (radius 0.5)
    hung from node 21 (as the MST does at a blob), given by its points after (0,0,-21)."""
    return RootTree(
        [
            Root(0, [(0, 0, -i) for i in range(41)], np.full(41, 1.0)),
            Root(1, [(0, 0, -21)] + lateral, np.full(len(lateral) + 1, 0.5), parent=0, parent_node=21, order=2),
        ]
    )


# the lateral's axis is z = -20 along +x; the MST joined it one node down, through a kink
KINKED = [(1, 0, -20)] + [(x, 0, -20) for x in range(2, 13)]


def test_refine_moves_branching_node_to_where_the_lateral_axis_meets_the_parent():
    # parent radius 1, lateral 0.5, perpendicular: the axis is read past max(2 x 1, 2 x (1 + 0.5)) = 3
    # along the lateral (arcs 0, sqrt2, sqrt2 + 1, ...: from (2.59,0,-20), x = 3 - sqrt2 + 1);
    # that line meets the parent at (0,0,-20), node 20; the nodes before arc 3 ((1,0,-20),
    # (2,0,-20)) are the blob and go: the lateral is (0,0,-20), (3,0,-20), ..., (12,0,-20)
    t = refine_junctions(kinked_tree(KINKED))
    lat = t.roots[1]
    assert lat.parent_node == 20
    np.testing.assert_allclose(lat.points, [(0, 0, -20)] + [(x, 0, -20) for x in range(3, 13)], atol=1e-9)
    assert lat.length == approx(12)
    assert len(lat.radii) == len(lat.points)
    # the straight parent stays where it was
    np.testing.assert_allclose(t.roots[0].points, [(0, 0, -i) for i in range(41)], atol=1e-9)


def test_refine_leaves_a_lateral_shorter_than_4_parent_radii_alone():
    # (blob_radii 2 + fit_radii 2) x parent radius 1 = 4 > sqrt2 + 1: no axis to read
    t = refine_junctions(kinked_tree([(1, 0, -20), (2, 0, -20)]))
    lat = t.roots[1]
    assert lat.parent_node == 21
    np.testing.assert_array_equal(lat.points, [(0, 0, -21), (1, 0, -20), (2, 0, -20)])


def test_refine_remaps_a_sub_lateral_onto_the_refined_lateral():
    # a short sub-lateral at the lateral's old node 8, (8,0,-20); the refined lateral drops
    # old nodes 1 and 2 and starts at (0,0,-20), so old node 8 becomes node 8 - 3 + 1 = 6
    t = kinked_tree(KINKED)
    t.roots.append(Root(2, [(8, 0, -20), (8, 0, -21.5)], [0.2, 0.2], parent=1, parent_node=8, order=3))
    t = refine_junctions(t)
    sub = t.roots[2]
    assert sub.parent_node == 6
    np.testing.assert_allclose(t.roots[1].points[6], (8, 0, -20), atol=1e-9)
    np.testing.assert_allclose(sub.points, [(8, 0, -20), (8, 0, -21.5)], atol=1e-9)
