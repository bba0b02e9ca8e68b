"""Tests for rootscope.render: tree and debug PNGs, atomic writes."""

import os
import time

import numpy as np
import pytest

from rootscope.errors import RootscopeError
from rootscope.render import render_debug_png, render_tree_png, view_frame
from rootscope.types import Contraction, PointCloud, Root, RootTree, SkeletonGraph

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def small_tree(up=(0.0, 0.0, 1.0)):
    up = np.asarray(up, dtype=float)
    z = np.linspace(0, -20, 21)
    primary = Root(0, np.c_[0.2 * np.sin(z), np.zeros_like(z), z], np.full(21, 0.5), order=1)
    lat1 = Root(1, [primary.points[5], [2, 0, -6], [5, 0, -8]], [0.3, 0.3, 0.2], parent=0, parent_node=5, order=2)
    lat2 = Root(2, [primary.points[12], [0, -3, -13], [0, -6, -15]], [0.3, 0.3, 0.2], parent=0, parent_node=12, order=2)
    third = Root(3, [lat1.points[1], [2.5, 2, -7], [3, 3, -7.5]], [0.1, 0.1, 0.1], parent=1, parent_node=1, order=3)
    fourth = Root(4, [third.points[1], [3, 3, -6]], [0.1, 0.1], parent=3, parent_node=1, order=4)
    roots = [primary, lat1, lat2, third, fourth]
    if not np.allclose(up, [0, 0, 1]):
        R = np.array([[1.0, 0, 0], [0, 0, 1], [0, 1, 0]]) if np.allclose(up, [0, 1, 0]) else np.eye(3)
        for r in roots:
            r.points = r.points @ R.T
    return RootTree(roots, units="mm", up=up, source="small.ply")


def read_png(path):
    import matplotlib.image as mpimg

    with open(path, "rb") as f:
        assert f.read(8) == PNG_SIGNATURE
    return mpimg.imread(path)


def test_render_tree_png_writes_valid_png(tmp_path):
    tree = small_tree()
    pts = tree.all_points() + np.random.default_rng(0).normal(scale=0.3, size=(len(tree.all_points()), 3))
    path = tmp_path / "tree.png"
    out = render_tree_png(tree, path, points=pts, title="small", dpi=50)
    assert out == str(path)
    assert path.stat().st_size > 1000
    img = read_png(path)
    assert img.shape[:2] == (310, 750)  # 15 x 6.2 inches at 50 dpi
    # something other than white was drawn
    assert (img[..., :3] < 0.9).any()
    assert sorted(os.listdir(tmp_path)) == ["tree.png"]


def test_render_tree_png_overwrites_and_accepts_pointcloud(tmp_path):
    tree = small_tree()
    path = tmp_path / "tree.png"
    path.write_bytes(b"old")
    render_tree_png(tree, str(path), points=PointCloud(tree.all_points(), "mm"), dpi=40)
    assert path.read_bytes()[:8] == PNG_SIGNATURE


@pytest.mark.parametrize("up", [(0.0, 1.0, 0.0), (0.0, 0.0, -1.0), (1.0, 1.0, 1.0)])
def test_render_tree_png_other_up_axes(tmp_path, up):
    path = tmp_path / "tree.png"
    render_tree_png(small_tree(up), path, dpi=40)
    read_png(path)


def test_render_tree_png_empty_tree(tmp_path):
    path = tmp_path / "empty.png"
    render_tree_png(RootTree([]), path, dpi=40)
    read_png(path)


def test_failing_render_leaves_no_file(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    def broken_savefig(self, f, *args, **kwargs):
        f.write(PNG_SIGNATURE + b"partial")
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(Figure, "savefig", broken_savefig)
    path = tmp_path / "tree.png"
    with pytest.raises(RuntimeError):
        render_tree_png(small_tree(), path)
    assert os.listdir(tmp_path) == []

    # an existing picture is left as it was
    path.write_bytes(b"previous")
    with pytest.raises(RuntimeError):
        render_debug_png(path, original=small_tree().all_points())
    assert path.read_bytes() == b"previous"
    assert os.listdir(tmp_path) == ["tree.png"]


def test_render_into_missing_directory_raises(tmp_path):
    with pytest.raises(RootscopeError):
        render_tree_png(small_tree(), tmp_path / "nope" / "tree.png")


def test_render_debug_png_all_panels(tmp_path):
    tree = small_tree()
    rng = np.random.default_rng(1)
    orig = np.repeat(tree.all_points(), 20, axis=0) + rng.normal(scale=0.4, size=(20 * len(tree.all_points()), 3))
    contracted = Contraction(
        points=orig * 0.98, original=orig, tangents=np.zeros_like(orig), density=np.ones(len(orig)), iterations=3
    )
    nodes = tree.all_points()
    edges = np.c_[np.arange(len(nodes) - 1), np.arange(1, len(nodes))]
    graph = SkeletonGraph(nodes, edges, np.ones(len(nodes)), base=0)
    pruned = SkeletonGraph(nodes[:21], edges[:20], np.ones(21), base=0)
    path = tmp_path / "debug.png"
    render_debug_png(
        path, original=PointCloud(orig, "mm"), contracted=contracted, graph=graph, pruned_graph=pruned, dpi=40
    )
    img = read_png(path)
    assert img.shape[1] > 2 * img.shape[0]  # four panels side by side

    only = tmp_path / "only.png"
    render_debug_png(only, original=orig, dpi=40)
    read_png(only)


def test_view_frame():
    R, names = view_frame([0, 0, 1])
    np.testing.assert_array_equal(R, np.eye(3))
    assert names == ("x", "y", "z")
    R, names = view_frame([0, 2, 0])
    assert names[2] == "y" and np.linalg.det(R) == pytest.approx(1.0)
    R, names = view_frame([0, 0, -1])
    np.testing.assert_allclose(R @ [0, 0, -1], [0, 0, 1])
    u = np.array([1.0, 1.0, 1.0]) / np.sqrt(3)
    R, _ = view_frame(u)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R @ u, [0, 0, 1], atol=1e-12)


def big_tree(n_roots=500, seed=2):
    rng = np.random.default_rng(seed)
    z = np.linspace(0, -100, 200)
    roots = [Root(0, np.c_[np.sin(z / 10), np.cos(z / 13), z], np.ones(200))]
    for i in range(1, n_roots):
        par = 0 if i < 100 else int(rng.integers(0, i))
        pr = roots[par]
        j = int(rng.integers(0, len(pr.points) - 1))
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        pts = pr.points[j] + np.outer(np.linspace(0, rng.uniform(3, 20), 30), d)
        roots.append(Root(i, pts, np.full(30, 0.3), parent=par, parent_node=j, order=pr.order + 1))
    return RootTree(roots, units="mm")


@pytest.mark.slow
def test_render_is_fast(tmp_path):
    tree = big_tree()
    pts = np.random.default_rng(3).normal(size=(50_000, 3)) * [10, 10, 30] + [0, 0, -50]
    render_tree_png(tree, tmp_path / "warm.png", points=pts)  # imports matplotlib
    t0 = time.perf_counter()
    render_tree_png(tree, tmp_path / "tree.png", points=pts)
    dt = time.perf_counter() - t0
    assert dt < 1.5, f"render_tree_png took {dt:.2f} s"
