"""Shape features have known answers; extraction is cached per plant and resumable."""

import json
import os

import numpy as np
import pytest

from rootscope import synthetic
from rootscope.corpus import extract as X
from rootscope.io import write_point_cloud_ply
from rootscope.types import Root, RootTree


def test_single_vertical_root_features():
    f = X.tree_features(synthetic.single_root(length=90.0, step=1.0, units="mm"))
    assert f["length_fraction_by_third"] == pytest.approx([1 / 3] * 3, abs=0.02)
    assert f["tortuosity"] == pytest.approx(1.0)
    assert f["axial_angle_from_vertical_deg"] == pytest.approx(0.0, abs=1e-6)
    assert f["spread_ratio"] == pytest.approx(0.0, abs=1e-6)
    assert f["lateral_length_fraction"] == 0.0 and f["n_laterals"] == 0


def test_one_sided_laterals_are_asymmetric_and_counted_per_third():
    prim = Root(0, np.c_[np.zeros(31), np.zeros(31), -np.arange(31.0)], np.ones(31) * 0.1)
    lats = [
        Root(k + 1, np.array([[0, 0, -z], [10.0, 0, -z]]), np.ones(2) * 0.05, parent=0, parent_node=int(z), order=2)
        for k, z in enumerate([2.0, 4.0, 6.0])
    ]
    f = X.tree_features(RootTree([prim] + lats, units="cm"))
    assert f["asymmetry"] > 0.5
    assert f["branching_density_by_third"][0] > 0 and f["branching_density_by_third"][2] == 0
    assert f["quadrant_fractions"][0] + f["quadrant_fractions"][3] == pytest.approx(1.0)
    assert f["length_fraction_by_third"][0] > 0.5


def test_extract_plant_caches_and_reuses(tmp_path):
    pid = "p1"
    d = tmp_path / pid
    d.mkdir()
    pts = synthetic.sample_tube_surface(synthetic.comb(3, units="mm"), density=2.0, noise=0.02, rng=0)
    write_point_cloud_ply(pts, d / "scan.ply", units="mm")
    (d / "truth.json").write_text(json.dumps({"visibility": {"resolution": 0.5}}))
    rec = X.extract_plant(tmp_path, pid)
    assert "error" not in rec and rec["resolution"] == 0.5 and rec["traits"]["root_count"] >= 3
    assert (d / X.EXTRACTED_TREE).is_file()
    mtime = os.path.getmtime(d / X.EXTRACTED_JSON)
    assert X.extract_plant(tmp_path, pid) == rec
    assert os.path.getmtime(d / X.EXTRACTED_JSON) == mtime
    # a changed feature definition is recomputed from the cached tree, not re-skeletonized
    cached = json.loads((d / X.EXTRACTED_JSON).read_text())
    cached["features_version"] = -1
    (d / X.EXTRACTED_JSON).write_text(json.dumps(cached))
    again = X.extract_plant(tmp_path, pid)
    assert again["features_version"] == X.FEATURES_VERSION and again["seconds"] == rec["seconds"]
    assert again["traits"] == rec["traits"]  # the cached tree is the exact tree


def test_cached_tree_round_trips_exactly(tmp_path):
    t = synthetic.random_root_system(n_laterals=6, rng=2, units="cm")
    t.roots[3].points[0] += 0.01  # a lateral off its parent's node, as after junction refinement
    X.write_tree(t, tmp_path / "t.npz")
    r = X.read_tree(tmp_path / "t.npz")
    assert r.units == "cm" and np.array_equal(r.base, t.base) and np.array_equal(r.up, t.up)
    for a, b in zip(t.roots, r.roots, strict=False):
        assert (a.id, a.parent, a.parent_node, a.order) == (b.id, b.parent, b.parent_node, b.order)
        assert np.array_equal(a.points, b.points) and np.array_equal(a.radii, b.radii)


def test_a_bad_scan_gets_an_error_record(tmp_path):
    d = tmp_path / "bad"
    d.mkdir()
    (d / "scan.ply").write_text("not a ply")
    rec = X.extract_plant(tmp_path, "bad")
    assert "scan.ply" in rec["error"]
    assert json.loads((d / X.EXTRACTED_JSON).read_text())["error"] == rec["error"]


def test_code_key_ignores_comments_and_docstrings_not_code():
    a = 'def f(x):\n    """Doc."""\n    return x + 1  # one\n'
    b = 'def f(x):\n    """Other words."""\n    # a new comment\n    return x + 1\n'
    c = 'def f(x):\n    """Doc."""\n    return x + 2\n'
    assert X.code_key(a) == X.code_key(b) != X.code_key(c)


def test_stale_extraction_is_redone_unless_reused(tmp_path, monkeypatch):
    pid = "p1"
    d = tmp_path / pid
    d.mkdir()
    pts = synthetic.sample_tube_surface(synthetic.y_shape(units="mm"), density=2.0, noise=0.02, rng=1)
    write_point_cloud_ply(pts, d / "scan.ply", units="mm")
    rec = X.extract_plant(tmp_path, pid)
    stale = {**rec, "skeleton_fingerprint": "0" * 16, "seconds": -1.0}
    (d / X.EXTRACTED_JSON).write_text(json.dumps(stale))
    assert X.extract_plant(tmp_path, pid, reuse_stale=True)["seconds"] == -1.0
    again = X.extract_plant(tmp_path, pid)
    assert again["seconds"] >= 0 and again["skeleton_fingerprint"] == X.skeleton_fingerprint()
