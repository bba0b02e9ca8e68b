"""Loops where roots touch (loops.cut_loops_at_fronts) and crossings (crossings.continue_crossings)."""

import numpy as np

from rootscope.skeleton.crossings import continue_crossings
from rootscope.skeleton.edges import minimum_spanning_forest
from rootscope.skeleton.loops import cut_loops_at_fronts, grow_from_base
from rootscope.skeleton.roots import decompose
from rootscope.types import SkeletonGraph

UP = np.array([0.0, 0.0, 1.0])


def _line(a, b, step=0.1):
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(int(np.rint(np.linalg.norm(b - a) / step)), 1)
    return a + np.outer(np.linspace(0, 1, n + 1), b - a)


def _chain(offset, n):
    return [(offset + i, offset + i + 1) for i in range(n - 1)]


def _touching_laterals():
    """A primary (z 0 to -10) with its edge below z -3 stretched to 0.12, a steep lateral
    L1 leaving it at z -2 and a shallower L2 leaving at z -4 towards (2, 0, -6); L1's tip
    touches L2 at (1, 0, -5): one loop, whose longest edge is on the primary."""
    z = np.concatenate([np.arange(0, 31) * -0.1, -3.12 - np.arange(0, 69) * 0.1])
    primary = np.stack([np.zeros_like(z), np.zeros_like(z), z], 1)
    i2, i4 = 20, int(np.argmin(np.abs(z + 4.0)))
    l1 = _line(primary[i2], (0.96, 0.0, -4.92))[1:]
    l2 = _line(primary[i4], (2.0, 0.0, -6.0))[1:]
    touch = len(primary) + len(l1) + int(np.argmin(np.linalg.norm(l2 - (1.0, 0.0, -5.0), axis=1)))
    nodes = np.vstack([primary, l1, l2])
    n0, n1 = len(primary), len(l1)
    a, b = n0, n0 + n1
    edges = _chain(0, n0) + [(i2, a)] + _chain(a, n1) + [(i4, b)] + _chain(b, len(l2)) + [(a + n1 - 1, touch)]
    return nodes, np.array(edges), n0


def test_kruskal_cuts_the_primary_and_the_loop_cut_mends_it():
    nodes, edges, n0 = _touching_laterals()
    lengths = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1)
    mst = minimum_spanning_forest(len(nodes), edges, lengths)
    have = {tuple(sorted(e)) for e in mst.tolist()}
    assert (30, 31) not in have  # the 0.12 cm axis edge is the loop's longest: Kruskal drops it

    spacing = 0.1
    out = cut_loops_at_fronts(nodes, mst, edges, 0, UP, spacing)
    got = {tuple(sorted(e)) for e in out.tolist()}
    assert len(out) == len(nodes) - 1
    assert all((i, i + 1) in got for i in range(n0 - 1))  # the whole primary is one chain
    (cut,) = {tuple(sorted(e)) for e in edges.tolist()} - got
    assert np.linalg.norm(nodes[list(cut)].mean(0) - (1.0, 0.0, -5.0)) < 0.5  # cut at the contact
    tree = decompose(SkeletonGraph(nodes=nodes, edges=out, radii=np.full(len(nodes), 0.02), base=0))
    longest = max(float(np.linalg.norm(np.diff(r.points, axis=0), axis=1).sum()) for r in tree.roots)
    assert abs(longest - 9.92) < 0.05


def test_small_loops_keep_kruskals_cut():
    # a triangle beside a straight root: fewer than LoopCut.min_steps nodes each side
    z = np.arange(0, 30) * -0.1
    nodes = np.vstack([np.stack([np.zeros(30), np.zeros(30), z], 1), [[0.06, 0.0, -1.05]]])
    edges = np.array(_chain(0, 30) + [(10, 30), (30, 11)])
    lengths = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1)
    mst = minimum_spanning_forest(len(nodes), edges, lengths)
    out = cut_loops_at_fronts(nodes, mst, edges, 0, UP, 0.1)
    assert {tuple(sorted(e)) for e in out.tolist()} == {tuple(sorted(e)) for e in mst.tolist()}


def test_growth_goes_straight_through_a_contact():
    nodes, edges, n0 = _touching_laterals()
    cost, direction, grown = grow_from_base(nodes, edges, 0, -UP, turn=10.0)
    assert np.isfinite(cost).all() and len(grown) == len(nodes) - 1
    # the primary below the loop is reached down the primary, not round the laterals
    assert (30, 31) in {tuple(e) for e in grown.tolist()}
    assert np.allclose(direction[n0 - 1], -UP, atol=1e-6)


def _crossing():
    """Primary A (z 0 to -10); B leaves A at z -1, goes out to (2, 0, -2) and back across A
    at z -4 to (-2, 0, -6). As a tree: B's upper part ends at a tip just before A, its lower
    part hangs from A's node at z -4. D leaves A's node at z -4 sideways (+y)."""
    a = _line((0, 0, 0), (0, 0, -10))
    j1, j4 = 10, 40
    b1 = _line(a[j1], (2.0, 0.0, -2.0))[1:]
    b2 = _line((2.0, 0.0, -2.0), (0.07, 0.0, -3.93))[1:]
    b3 = _line(a[j4], (-2.0, 0.0, -6.0))[1:]
    d = _line(a[j4], (0.0, 1.5, -4.3))[1:]
    nodes = np.vstack([a, b1, b2, b3, d])
    o1 = len(a)
    o2 = o1 + len(b1)
    o3 = o2 + len(b2)
    o4 = o3 + len(b3)
    edges = (
        _chain(0, len(a))
        + [(j1, o1)]
        + _chain(o1, len(b1) + len(b2))
        + [(j4, o3)]
        + _chain(o3, len(b3))
        + [(j4, o4)]
        + _chain(o4, len(d))
    )
    g = SkeletonGraph(nodes=nodes, edges=np.array(edges), radii=np.full(len(nodes), 0.02), base=0)
    return g, j4, o3 - 1, o3, o4


def test_a_root_crossing_another_goes_on_through_it():
    g, j4, tip, lower, side = _crossing()
    assert len(decompose(g).roots) == 4  # A, B's upper part, B's lower part, D
    out = continue_crossings(g)
    got = {tuple(sorted(e)) for e in out.edges.tolist()}
    assert tuple(sorted((tip, lower))) in got and tuple(sorted((j4, lower))) not in got
    assert tuple(sorted((j4, side))) in got  # D leaves A sideways: it stays A's lateral
    roots = decompose(out).roots
    assert len(roots) == 3
    lengths = sorted(float(np.linalg.norm(np.diff(r.points, axis=0), axis=1).sum()) for r in roots)
    true_b = np.sqrt(5.0) + np.linalg.norm([1.93, 1.93]) + 0.1 + np.linalg.norm([2.0, 2.0])
    assert abs(lengths[1] - true_b) < 0.2  # B is one root, through the crossing


def test_crossings_leave_a_plain_tree_alone():
    a = _line((0, 0, 0), (0, 0, -5))
    lat = _line(a[20], (1.0, 0.0, -2.5))[1:]
    nodes = np.vstack([a, lat])
    edges = np.array(_chain(0, len(a)) + [(20, len(a))] + _chain(len(a), len(lat)))
    g = SkeletonGraph(nodes=nodes, edges=edges, radii=np.full(len(nodes), 0.02), base=0)
    out = continue_crossings(g)
    assert {tuple(sorted(e)) for e in out.edges.tolist()} == {tuple(sorted(e)) for e in edges.tolist()}
