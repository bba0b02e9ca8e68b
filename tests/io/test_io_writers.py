"""Writers: atomic replacement, skeleton/point-cloud PLY, traits JSON and CSV tables."""

import csv
import json
import math

import numpy as np
import pytest

from rootscope.errors import RootscopeError
from rootscope.io import (
    atomic_open,
    atomic_write,
    read_point_cloud,
    read_skeleton_ply,
    write_point_cloud_ply,
    write_roots_csv,
    write_skeleton_ply,
    write_traits_csv,
    write_traits_json,
)
from rootscope.skeleton.traits import compute_traits, per_root_table
from rootscope.types import RootTree, SkeletonGraph


def _boom(f):
    f.write("half a file")
    raise RuntimeError("disk on fire")


# --------------------------------------------------------------------------- atomic writes


def test_atomic_write_that_raises_leaves_no_file(tmp_path):
    target = tmp_path / "out.json"
    with pytest.raises(RuntimeError, match="disk on fire"):
        atomic_write(target, _boom)
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_that_raises_keeps_the_old_file(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        atomic_write(target, _boom)
    assert target.read_text() == "old"
    assert list(tmp_path.iterdir()) == [target]


def test_atomic_write_replaces_the_file_with_the_new_content(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    atomic_write(target, lambda f: f.write("new"))
    assert target.read_text() == "new"
    assert list(tmp_path.iterdir()) == [target]


def test_atomic_open_in_binary_mode_writes_bytes(tmp_path):
    with atomic_open(tmp_path / "b.bin", "wb") as f:
        f.write(b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"


def test_atomic_write_into_missing_directory_says_directory_does_not_exist(tmp_path):
    with pytest.raises(RootscopeError, match="out.json: cannot write: directory does not exist"):
        atomic_write(tmp_path / "nodir" / "out.json", lambda f: f.write("x"))


# --------------------------------------------------------------------------- PLY


def _graph():
    nodes = np.array([[0, 0, 0], [0, 0, -1], [0, 0, -2], [1, 0, -1.5]], dtype=float)
    return SkeletonGraph(
        nodes=nodes, edges=np.array([[0, 1], [1, 2], [1, 3]]), radii=np.array([0.5, 0.4, 0.3, 0.1]), base=0
    )


def test_skeleton_ply_roundtrip_is_exact(tmp_path):
    g = _graph()
    g.base, g.resolution = 2, 0.1 + 0.2  # the resolution the roots stage joins at, to the last digit
    back = read_skeleton_ply(write_skeleton_ply(g, tmp_path / "skel.ply", "mm"))
    np.testing.assert_array_equal(back.nodes, g.nodes)
    np.testing.assert_array_equal(back.edges, g.edges)
    np.testing.assert_array_equal(back.radii, g.radii)
    assert back.base == 2
    assert back.resolution == g.resolution


def test_skeleton_ply_is_binary_little_endian_with_vertex_and_edge_elements(tmp_path):
    head = write_skeleton_ply(_graph(), tmp_path / "skel.ply", "cm").read_bytes()[:400]
    assert b"format binary_little_endian 1.0" in head
    assert b"element vertex 4" in head and b"property double radius" in head
    assert b"element edge 3" in head and b"property int vertex1" in head
    assert b"comment units cm" in head


def test_skeleton_with_an_edge_to_a_missing_vertex_is_rejected_on_read(tmp_path):
    g = _graph()
    g.edges = np.array([[0, 9]])
    with pytest.raises(RootscopeError, match="vertex that does not exist"):
        read_skeleton_ply(write_skeleton_ply(g, tmp_path / "bad.ply", "mm"))


def test_skeleton_ply_with_a_resolution_that_is_no_number_is_rejected_naming_the_file(tmp_path):
    path = write_skeleton_ply(_graph(), tmp_path / "skel.ply", "mm")
    data = path.read_bytes()
    i = data.index(b"comment resolution ")
    j = data.index(b"\n", i)
    path.write_bytes(data[:i] + b"comment resolution fine" + data[j:])
    with pytest.raises(RootscopeError, match=r"skel\.ply.*resolution comment is not a number: 'fine'"):
        read_skeleton_ply(path)


def test_point_cloud_ply_roundtrip_keeps_points_and_units(tmp_path, cloud):
    pc = read_point_cloud(write_point_cloud_ply(cloud, tmp_path / "scan.ply", "mm"))
    np.testing.assert_array_equal(pc.points, cloud)
    assert pc.units == "mm"


def test_ascii_point_cloud_ply_roundtrip_keeps_points(tmp_path, cloud):
    p = write_point_cloud_ply(cloud, tmp_path / "scan.ply", "cm", binary=False)
    assert p.read_bytes().startswith(b"ply\nformat ascii 1.0")
    np.testing.assert_array_equal(read_point_cloud(p).points, cloud)


# --------------------------------------------------------------------------- JSON


def test_traits_json_writes_nan_as_null(tmp_path, make_tree):
    traits = compute_traits(RootTree(roots=make_tree().roots[:1], units="mm"))
    assert math.isnan(traits.mean_branching_angle_deg)  # one root: no branching angle
    data = json.loads((write_traits_json(traits, tmp_path / "t.json")).read_text())
    assert data["mean_branching_angle_deg"] is None
    assert data["root_count"] == 1 and data["units"] == "mm"


def test_traits_json_adds_the_extra_keys(tmp_path, make_tree):
    traits = compute_traits(make_tree())
    p = write_traits_json(traits, tmp_path / "t.json", extra={"file": "scan.ply", "params": {"k": 8}})
    data = json.loads(p.read_text())
    assert data["file"] == "scan.ply" and data["params"] == {"k": 8}
    assert data["count_per_order"] == {"1": 1, "2": 2, "3": 1}


def test_traits_json_is_indented(tmp_path, make_tree):
    text = write_traits_json(compute_traits(make_tree()), tmp_path / "t.json").read_text()
    assert text.startswith('{\n  "root_count": 4,')


# --------------------------------------------------------------------------- CSV


def test_roots_csv_has_one_row_per_root_from_per_root_table(tmp_path, make_tree):
    tree = make_tree()
    with open(write_roots_csv(tree, tmp_path / "roots.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    expected = per_root_table(tree)
    assert [r["root_id"] for r in rows] == ["0", "1", "2", "3"]
    assert list(rows[0]) == list(expected[0])
    assert float(rows[1]["length"]) == expected[1]["length"]


def test_roots_csv_writes_nan_as_an_empty_cell(tmp_path, make_tree):
    with open(write_roots_csv(make_tree(), tmp_path / "roots.csv"), newline="") as f:
        primary = next(csv.DictReader(f))
    assert primary["branching_angle_deg"] == ""


def test_roots_csv_of_an_empty_tree_has_only_the_header(tmp_path, make_tree):
    text = write_roots_csv(RootTree(roots=[]), tmp_path / "roots.csv").read_text()
    assert text.splitlines() == [",".join(per_root_table(make_tree())[0])]


def test_traits_csv_header_is_the_union_of_keys_with_file_first(tmp_path):
    rows = [{"root_count": 3, "file": "a.ply"}, {"file": "b.ply", "depth": 2.5, "root_count": 4}]
    with open(write_traits_csv(rows, tmp_path / "traits.csv"), newline="") as f:
        table = list(csv.reader(f))
    assert table == [["file", "root_count", "depth"], ["a.ply", "3", ""], ["b.ply", "4", "2.5"]]
