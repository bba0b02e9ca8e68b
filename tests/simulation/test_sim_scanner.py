"""The virtual scanner: sampling, occlusion, noise, outliers, fine roots, determinism."""

import numpy as np
import pytest

from rootscope.errors import RootscopeError
from rootscope.simulation import (
    SCANNERS,
    get_scanner,
    scan,
    scanner_settings,
    visible_mask,
)
from rootscope.synthetic import comb, single_root
from rootscope.types import Root, RootTree


def _tube(radius=0.1, length=10.0):
    t = single_root(length=length, radius=radius, step=0.5, units="cm")
    return t


def test_presets_and_unknown_preset():
    assert set(SCANNERS) == {"clean", "realistic"}
    c, r = get_scanner("clean"), get_scanner("realistic")
    assert c.n_views == 0 and c.outlier_fraction == 0 and not c.fine_roots
    assert r.n_views > 0 and r.outlier_fraction > 0 and r.fine_roots and r.noise > c.noise
    with pytest.raises(RootscopeError, match="clean, realistic"):
        get_scanner("lidar")


def test_clean_scan_lies_on_the_tube_surface():
    tree = _tube(radius=0.1)
    pts, info = scan(tree, scanner_settings("clean", noise=0.0), rng=0)
    d = np.hypot(pts[:, 0], pts[:, 1])  # the tube is the z axis
    side = (pts[:, 2] < -1e-9) & (pts[:, 2] > -10 + 1e-9)  # not on the end discs
    assert side.mean() > 0.95
    assert np.allclose(d[side], 0.1, atol=1e-9)
    assert (d <= 0.1 + 1e-9).all()
    assert info["n_points"] == len(pts)
    # density from the preset: target points over the area, clipped to the bounds
    s = get_scanner("clean")
    area = 2 * np.pi * 0.1 * 10.0
    assert info["density"] == pytest.approx(np.clip(s.target_points / area, s.density_min, s.density_max), rel=1e-6)
    assert info["n_points"] == pytest.approx(info["density"] * area, rel=0.05)


def test_one_view_sees_about_the_front_half_of_a_tube():
    tree = _tube(radius=0.2, length=10.0)
    pts = np.asarray(scan(tree, scanner_settings("clean", noise=0.0), rng=1)[0])
    d = np.array([[1.0, 0.0, 0.0]])
    seen, _ = visible_mask(pts, pts, d, pixel=0.05, tolerance=0.05)
    frac = seen.mean()
    assert 0.3 < frac < 0.6
    assert (pts[seen, 0] > -0.05).all()  # the seen points face the viewer (+x)
    # two opposite views miss the grazing sides (as real scanners do); four see it all
    from rootscope.simulation.scanner import view_directions

    both, _ = visible_mask(pts, pts, view_directions(2, (0.0,)), 0.05, 0.05)
    four, _ = visible_mask(pts, pts, view_directions(4, (0.0,)), 0.05, 0.05)
    assert frac < both.mean() < four.mean()
    assert four.mean() > 0.95


def test_occlusion_hides_a_root_behind_another():
    # two parallel tubes along z, one behind the other as seen from +x
    a = Root(0, np.array([[0, 0, 0], [0, 0, -10.0]]), np.full(2, 0.3))
    b = Root(1, np.array([[-2.0, 0, 0], [-2.0, 0, -10.0]]), np.full(2, 0.1))
    tree = RootTree([a, b], units="cm")
    pts, _, ridx = scan(tree, scanner_settings("clean", noise=0.0), rng=2, return_root_index=True)
    seen, _ = visible_mask(pts, pts, np.array([[1.0, 0, 0]]), 0.05, 0.05)
    assert seen[ridx == 1].mean() < 0.05  # the thin one behind is hidden
    assert seen[ridx == 0].mean() > 0.3


def test_realistic_scan_outliers_noise_fine_roots_and_count():
    tree = comb(6, length=20.0, lateral_length=6.0, radius=0.1, lateral_radius=0.01, step=0.5, units="cm")
    s = get_scanner("realistic")
    _, info, ridx = scan(tree, s, rng=3, return_root_index=True)
    assert info["n_outliers"] == (ridx == -1).sum() > 0
    assert info["n_outliers"] == pytest.approx(s.outlier_fraction * info["n_points"], rel=0.05, abs=2)
    assert info["n_after_occlusion"] <= info["n_after_fine_roots_and_density"] <= info["n_sampled"]
    # fine laterals (r = 0.01 cm < resolution 0.05) are sampled sparsely
    per_area = {}
    for k, r in enumerate(tree.roots):
        area = 2 * np.pi * r.radii[0] * r.length
        per_area[k] = (ridx == k).sum() / area
    lateral = np.mean([per_area[k] for k in range(1, len(tree.roots))])
    assert lateral < 0.5 * per_area[0]
    for k in ("settings", "density", "n_points", "pixel", "view_directions"):
        assert k in info


def test_very_thin_roots_are_lost():
    tree = comb(3, length=10.0, lateral_length=4.0, radius=0.1, lateral_radius=0.002, step=0.5, units="cm")
    _, _, ridx = scan(tree, "realistic", rng=4, return_root_index=True)
    assert set(np.unique(ridx)) <= {-1, 0}


def test_points_per_scan_in_range_for_a_plant():
    from rootscope.simulation import simulate_tree

    pytest.importorskip("plantbox")
    tree, _ = simulate_tree("pisum_sativum", "control", age=18, seed=5)
    for name in ("clean", "realistic"):
        pts, _ = scan(tree, name, rng=0)
        assert 30_000 <= len(pts) <= 150_000, name


def test_scan_is_deterministic():
    tree = comb(4, length=15.0, lateral_length=5.0, radius=0.1, lateral_radius=0.05, step=0.5, units="cm")
    a, ia = scan(tree, "realistic", rng=7)
    b, ib = scan(tree, "realistic", rng=7)
    c, _ = scan(tree, "realistic", rng=8)
    assert np.array_equal(a, b) and ia == ib
    assert len(a) != len(c) or not np.array_equal(a, c)


def test_empty_tree_is_an_error():
    with pytest.raises(RootscopeError):
        scan(RootTree([Root(0, np.zeros((1, 3)), np.ones(1))]), "clean")
