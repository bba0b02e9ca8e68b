"""Known answers on generated tube surfaces: counts exact, lengths within 3 %, angles within 5 deg."""

import numpy as np
import pytest

from rootscope import skeletonize, synthetic
from rootscope.skeleton.traits import compute_traits
from rootscope.types import PointCloud

SHAPES = {
    "single_root": lambda: synthetic.single_root(),
    "y_shape": lambda: synthetic.y_shape(),
    "comb_5_laterals": lambda: synthetic.comb(5),
    "comb_8_laterals": lambda: synthetic.comb(8, length=200.0, lateral_length=35.0),
    "second_order": lambda: synthetic.second_order(),
    "curved_root": lambda: synthetic.single_root(curved=True),
    "curved_system": lambda: synthetic.curved_system(),
}


def scan(tree, seed=0, density=3.0, noise=0.03):
    pts = synthetic.sample_tube_surface(tree, density=density, noise=noise, rng=seed)
    return PointCloud(pts, units=tree.units)


def rel(a, b):
    return abs(a - b) / b


@pytest.fixture(scope="module", params=sorted(SHAPES))
def case(request):
    tree = SHAPES[request.param]()
    return request.param, compute_traits(tree), skeletonize(scan(tree)).traits


def test_root_count_is_exact(case):
    name, truth, got = case
    assert got.root_count == truth.root_count, name


def test_total_length_within_3_percent(case):
    name, truth, got = case
    assert rel(got.total_length, truth.total_length) < 0.03, (name, got.total_length, truth.total_length)


def test_longest_root_within_3_percent(case):
    name, truth, got = case
    assert rel(got.longest_root_length, truth.longest_root_length) < 0.03, name


def test_branching_angle_within_5_degrees(case):
    name, truth, got = case
    if truth.root_count == 1:
        assert np.isnan(got.mean_branching_angle_deg)
    else:
        assert abs(got.mean_branching_angle_deg - truth.mean_branching_angle_deg) < 5.0, name


def test_depth_and_count_per_order_match(case):
    name, truth, got = case
    assert rel(got.depth, truth.depth) < 0.03, name
    assert got.count_per_order == truth.count_per_order, name


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_traits_invariant_under_rotation_and_translation():
    tree = synthetic.second_order()
    cloud = scan(tree, seed=2)
    ref = skeletonize(cloud).traits
    R, t = _rotation(7), np.array([120.0, -40.0, 15.0])
    moved = PointCloud(cloud.points @ R.T + t, units="mm")
    got = skeletonize(moved, up=tuple(R @ np.array([0.0, 0.0, 1.0]))).traits
    assert got.root_count == ref.root_count
    assert rel(got.total_length, ref.total_length) < 0.02
    assert rel(got.longest_root_length, ref.longest_root_length) < 0.02
    assert abs(got.mean_branching_angle_deg - ref.mean_branching_angle_deg) < 3.0


def test_lengths_scale_with_the_cloud():
    tree = synthetic.comb(5)
    cloud = scan(tree, seed=3)
    ref = skeletonize(cloud).traits
    big = skeletonize(PointCloud(cloud.points * 10.0, units="mm")).traits
    assert big.root_count == ref.root_count
    assert rel(big.total_length, 10 * ref.total_length) < 0.02
    assert rel(big.longest_root_length, 10 * ref.longest_root_length) < 0.02
    assert abs(big.mean_branching_angle_deg - ref.mean_branching_angle_deg) < 3.0


def test_base_is_the_highest_point_along_up():
    tree = synthetic.comb(3)
    sk = skeletonize(scan(tree, seed=4))
    assert sk.tree.base[2] == pytest.approx(0.0, abs=1.5)
    down = skeletonize(PointCloud(scan(tree, seed=4).points * [1, 1, -1], units="mm"), up=(0.0, 0.0, -1.0))
    assert down.tree.base[2] == pytest.approx(0.0, abs=1.5)
    assert down.traits.root_count == sk.traits.root_count


def test_skeleton_rsml_round_trip_keeps_every_trait(tmp_path):
    from rootscope.io import read_rsml, write_rsml

    sk = skeletonize(scan(synthetic.second_order(), seed=5))
    write_rsml(sk.tree, tmp_path / "s.rsml")
    back = compute_traits(read_rsml(tmp_path / "s.rsml"))
    assert back.root_count == sk.traits.root_count
    assert back.total_length == pytest.approx(sk.traits.total_length, rel=1e-9)
    assert back.mean_branching_angle_deg == pytest.approx(sk.traits.mean_branching_angle_deg, rel=1e-9)
