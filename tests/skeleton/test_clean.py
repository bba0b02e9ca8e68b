"""Tests for rootscope.skeleton.clean: outlier removal, voxel downsampling, components, clean()."""

import time

import numpy as np
import pytest
from scipy.spatial import cKDTree

from rootscope.errors import RootscopeError
from rootscope.skeleton.clean import (
    CleanResult,
    clean,
    downsample_to_count,
    largest_component,
    statistical_outlier_removal,
    voxel_downsample,
)
from rootscope.skeleton.config import CleanConfig
from rootscope.types import PointCloud


def tube_surface(n, *, radius=1.0, length=100.0, noise=0.02, seed=0):
    """Points on the surface of a curved tube (a root-like shape) with radial noise."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, 1, n)
    th = rng.uniform(0, 2 * np.pi, n)
    axis = np.stack([10 * np.sin(3 * t), 5 * np.cos(2 * t), -length * t], axis=1)
    r = radius * (1 + noise * rng.standard_normal(n))
    return axis + np.stack([np.cos(th), np.sin(th), np.zeros(n)], axis=1) * r[:, None]


def far_outliers(surface, n, *, min_dist, seed=1):
    """``n`` uniform points in the padded bounding box, at least ``min_dist`` from the surface."""
    rng = np.random.default_rng(seed)
    lo, hi = surface.min(0) - 5, surface.max(0) + 5
    tree = cKDTree(surface[:: max(1, len(surface) // 50_000)])
    out = np.zeros((0, 3))
    while len(out) < n:
        cand = rng.uniform(lo, hi, (4 * n, 3))
        d, _ = tree.query(cand, distance_upper_bound=min_dist, workers=-1)
        out = np.vstack([out, cand[np.isinf(d)]])
    return out[:n]


def test_sor_removes_far_outliers_and_keeps_inliers():
    surf = tube_surface(50_000)
    out = far_outliers(surf, 750, min_dist=3.0)  # 1.5 % outliers
    pts = np.vstack([surf, out])
    perm = np.random.default_rng(2).permutation(len(pts))
    pts = pts[perm]
    is_out = perm >= len(surf)

    keep = statistical_outlier_removal(pts, k=16, std_ratio=3.0)
    assert keep.dtype == bool and keep.shape == (len(pts),)
    assert keep[~is_out].mean() > 0.98
    assert not keep[is_out].any()


def test_sor_small_inputs():
    assert statistical_outlier_removal(np.zeros((1, 3))).tolist() == [True]
    assert statistical_outlier_removal(np.zeros((0, 3))).shape == (0,)
    # k larger than the cloud is clamped
    assert statistical_outlier_removal(np.random.default_rng(0).random((5, 3)), k=50).shape == (5,)


def test_voxel_centroids_are_member_means():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-1, 1, (5000, 3))
    vs = 0.25
    cent, labels = voxel_downsample(pts, vs)
    assert labels.shape == (5000,) and labels.min() == 0 and labels.max() == len(cent) - 1
    sums = np.zeros_like(cent)
    np.add.at(sums, labels, pts)
    counts = np.bincount(labels)
    np.testing.assert_allclose(cent, sums / counts[:, None], rtol=0, atol=1e-12)
    # every member lies in the same voxel
    cell = np.floor((pts - pts.min(0)) / vs).astype(int)
    for j in rng.choice(len(cent), 20, replace=False):
        assert len(np.unique(cell[labels == j], axis=0)) == 1
    # distinct labels are distinct voxels
    assert len(np.unique(cell, axis=0)) == len(cent)


def test_voxel_downsample_rejects_bad_size():
    with pytest.raises(RootscopeError):
        voxel_downsample(np.zeros((3, 3)), 0.0)


@pytest.mark.parametrize("target", [5_000, 20_000])
def test_downsample_to_count_hits_target(target):
    pts = tube_surface(200_000, seed=4)
    cent, labels, vs = downsample_to_count(pts, target, tol=0.1)
    assert abs(len(cent) - target) <= 0.1 * target
    assert vs > 0
    assert labels.shape == (len(pts),) and labels.max() == len(cent) - 1
    # the same voxel size reproduces the same grid
    cent2, _ = voxel_downsample(pts, vs)
    assert len(cent2) == len(cent)


def test_downsample_to_count_small_cloud_unchanged():
    pts = np.random.default_rng(5).random((100, 3))
    cent, labels, vs = downsample_to_count(pts, 1000)
    np.testing.assert_array_equal(cent, pts)
    np.testing.assert_array_equal(labels, np.arange(100))
    assert vs == 0.0


def test_downsample_to_count_volume_and_line():
    rng = np.random.default_rng(6)
    for pts in (rng.uniform(0, 10, (100_000, 3)), np.c_[rng.uniform(0, 100, 100_000), np.zeros((100_000, 2))]):
        cent, _, _ = downsample_to_count(pts, 2_000, tol=0.1)
        assert abs(len(cent) - 2_000) <= 200


def test_largest_component_drops_distant_blob():
    surf = tube_surface(100_000, seed=7)
    cent, _, vs = downsample_to_count(surf, 10_000)
    blob = np.random.default_rng(8).normal(scale=0.5, size=(300, 3)) + np.array([60.0, 0, 0])
    pts = np.vstack([cent, blob])
    mask = largest_component(pts, 3 * vs)
    assert mask[: len(cent)].all()
    assert not mask[len(cent) :].any()


def test_largest_component_trivial():
    assert largest_component(np.zeros((1, 3)), 1.0).tolist() == [True]
    m = largest_component(np.array([[0.0, 0, 0], [10, 0, 0]]), 1.0)
    assert m.sum() == 1
    with pytest.raises(RootscopeError):
        largest_component(np.zeros((3, 3)), -1.0)


def test_clean_defaults_on_noisy_tube():
    surf = tube_surface(120_000, seed=9)
    out = far_outliers(surf, 1200, min_dist=3.0)  # 1 %
    blob = np.random.default_rng(10).normal(scale=0.3, size=(400, 3)) + np.array([80.0, 0, -50])
    cloud = PointCloud(np.vstack([surf, out, blob]), units="mm")

    r = clean(cloud)
    assert isinstance(r, CleanResult)
    assert r.n_input == len(cloud)
    assert r.n_output == len(r.points)
    assert abs(r.n_output - 20_000) <= 2_000
    assert r.voxel_size > 0
    assert r.n_outliers >= 1200
    assert len(r.inliers) == r.n_input - r.n_outliers
    assert r.labels.shape == (len(r.inliers),)

    r2 = clean(cloud, CleanConfig(keep_largest=True))
    # the blob (a dense, separate piece) survives SOR but not the component filter
    assert (np.linalg.norm(r.points - [80.0, 0, -50], axis=1) < 3).any()
    assert not (np.linalg.norm(r2.points - [80.0, 0, -50], axis=1) < 3).any()
    assert not (np.linalg.norm(r2.inliers - [80.0, 0, -50], axis=1) < 3).any()
    assert len(r2.inliers) == len(r2.labels) and r2.labels.max() == r2.n_output - 1


def test_clean_small_cloud_keeps_points_and_gives_spacing():
    pts = tube_surface(2_000, seed=11)
    r = clean(PointCloud(pts))
    assert r.n_output <= 2_000 and r.voxel_size > 0


def test_clean_drops_non_finite():
    pts = tube_surface(5_000, seed=12)
    pts[:10] = np.nan
    r = clean(PointCloud(pts), CleanConfig(target_points=1000))
    assert np.isfinite(r.points).all() and r.n_outliers >= 10


def test_clean_raises_on_too_few_points():
    with pytest.raises(RootscopeError):
        clean(PointCloud(np.random.default_rng(0).random((5, 3))))
    with pytest.raises(RootscopeError):
        clean(PointCloud(np.full((100, 3), np.nan)))
    with pytest.raises(RootscopeError):
        clean(PointCloud(np.zeros((0, 3))))


@pytest.mark.slow
def test_clean_one_million_points_is_fast():
    surf = tube_surface(985_000, seed=13)
    out = far_outliers(surf, 15_000, min_dist=3.0)
    cloud = PointCloud(np.vstack([surf, out]))
    t0 = time.perf_counter()
    r = clean(cloud)
    dt = time.perf_counter() - t0
    assert abs(r.n_output - 20_000) <= 2_000
    assert dt < 6.0, f"clean() took {dt:.2f} s on 1M points"
