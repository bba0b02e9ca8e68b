"""The rootscope command: outputs, bad input (one line, exit 2, no traceback), batches."""

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from rootscope import synthetic
from rootscope.cli import main
from rootscope.io import read_rsml, read_skeleton_ply, write_point_cloud_ply


@pytest.fixture(scope="module")
def comb_scan(tmp_path_factory):
    d = tmp_path_factory.mktemp("scans")
    pts = synthetic.sample_tube_surface(synthetic.comb(4), density=3.0, noise=0.03, rng=0)
    path = d / "comb.ply"
    write_point_cloud_ply(pts, path, units="mm")
    return path


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_skeleton_writes_the_five_outputs(comb_scan, tmp_path, capsys):
    rc, out, err = run(["skeleton", comb_scan, "--out", tmp_path], capsys)
    assert rc == 0, err
    names = sorted(os.listdir(tmp_path))
    assert names == ["comb.png", "comb.roots.csv", "comb.rsml", "comb.skeleton.ply", "comb.traits.json"]
    traits = json.loads((tmp_path / "comb.traits.json").read_text())
    assert traits["root_count"] == 5 and traits["units"] == "mm"
    tree = read_rsml(tmp_path / "comb.rsml")
    assert len(tree.roots) == 5 and tree.units == "mm"
    graph = read_skeleton_ply(tmp_path / "comb.skeleton.ply")
    assert len(graph.edges) == len(graph.nodes) - 1  # a tree
    rows = list(csv.DictReader(open(tmp_path / "comb.roots.csv")))
    assert len(rows) == 5 and {r["order"] for r in rows} == {"1", "2"}
    assert (tmp_path / "comb.png").read_bytes()[:4] == b"\x89PNG"
    assert "5 roots" in out


def test_units_option_overrides_the_file(comb_scan, tmp_path, capsys):
    rc, _, err = run(["traits", comb_scan, "--units", "cm", "--out", tmp_path / "t.csv"], capsys)
    assert rc == 0, err
    row = next(csv.DictReader(open(tmp_path / "t.csv")))
    assert row["units"] == "cm"


def test_traits_csv_has_the_documented_columns_first(comb_scan, tmp_path, capsys):
    rc, _, err = run(["traits", comb_scan, comb_scan, "--out", tmp_path / "t.csv", "--workers", "2"], capsys)
    assert rc == 0, err
    with open(tmp_path / "t.csv") as f:
        header = f.readline().strip().split(",")
    assert header[:9] == [
        "file",
        "root_count",
        "total_length",
        "longest_root_length",
        "depth",
        "max_depth",
        "mean_branching_angle_deg",
        "root_density",
        "units",
    ]


def _bad_files(d):
    files = {}
    files["zero_bytes"] = d / "zero.ply"
    files["zero_bytes"].write_bytes(b"")
    good = d / "good.ply"
    write_point_cloud_ply(np.random.default_rng(0).normal(size=(500, 3)), good)
    files["truncated"] = d / "truncated.ply"
    files["truncated"].write_bytes(good.read_bytes()[: len(good.read_bytes()) // 2])
    files["nan"] = d / "nan.xyz"
    files["nan"].write_text("\n".join(["1 2 3"] * 20 + ["nan 1 2"]))
    files["inf"] = d / "inf.xyz"
    files["inf"].write_text("\n".join(["1 2 3", "4 5 6"] * 10 + ["inf 1 2"]))
    files["few"] = d / "few.xyz"
    files["few"].write_text("\n".join(f"{i} {i * 2} {i % 3}" for i in range(5)))
    files["coincident"] = d / "same.xyz"
    files["coincident"].write_text("\n".join(["1 1 1"] * 50))
    files["collinear"] = d / "line.xyz"
    files["collinear"].write_text("\n".join(f"{i} {2 * i} {3 * i}" for i in range(50)))
    files["unknown_ext"] = d / "scan.obj"
    files["unknown_ext"].write_text("v 1 2 3\n")
    files["missing"] = d / "does_not_exist.ply"
    return files


@pytest.mark.parametrize(
    "kind", ["zero_bytes", "truncated", "nan", "inf", "few", "coincident", "collinear", "unknown_ext", "missing"]
)
def test_bad_input_gives_one_line_error_and_exit_2(kind, tmp_path, capsys):
    path = _bad_files(tmp_path)[kind]
    out_dir = tmp_path / "out"
    rc, out, err = run(["skeleton", path, "--out", out_dir], capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rootscope: error: ")
    assert path.name in lines[0]
    assert "Traceback" not in err
    assert not out_dir.exists()  # nothing half-written, not even an empty folder


def test_batch_goes_on_past_bad_files_and_lists_them(comb_scan, tmp_path, capsys):
    bad = _bad_files(tmp_path)
    args = ["traits", comb_scan, bad["truncated"], bad["nan"], comb_scan, "--out", tmp_path / "t.csv"]
    rc, out, err = run(args, capsys)
    assert rc == 2
    rows = list(csv.DictReader(open(tmp_path / "t.csv")))
    assert [r["file"] for r in rows] == [str(comb_scan), str(comb_scan)]
    assert "2 of 4 files failed" in err
    assert "truncated.ply" in err and "nan.xyz" in err
    assert "Traceback" not in err
    assert not [n for n in os.listdir(tmp_path) if n.endswith(".tmp")]


def test_skeleton_batch_writes_outputs_for_the_good_files(comb_scan, tmp_path, capsys):
    (tmp_path / "bad").mkdir()
    bad = _bad_files(tmp_path / "bad")
    out = tmp_path / "out"
    rc, _, err = run(["skeleton", bad["few"], comb_scan, "--out", out], capsys)
    assert rc == 2 and "few.xyz" in err
    assert sorted(os.listdir(out))[0] == "comb.png"


def test_traits_reads_rsml(comb_scan, tmp_path, capsys):
    run(["skeleton", comb_scan, "--out", tmp_path], capsys)
    rc, _, err = run(["traits", tmp_path / "comb.rsml", "--out", tmp_path / "r.csv"], capsys)
    assert rc == 0, err
    row = next(csv.DictReader(open(tmp_path / "r.csv")))
    assert row["root_count"] == "5"


def test_console_script_help_lists_the_commands():
    out = subprocess.run([sys.executable, "-m", "rootscope", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    for cmd in ("skeleton", "traits", "simulate"):
        assert cmd in out.stdout
    sk = subprocess.run([sys.executable, "-m", "rootscope", "skeleton", "--help"], capture_output=True, text=True)
    for opt in ("--units", "--out", "--up", "--base-point", "--min-root-length", "--method"):
        assert opt in sk.stdout
