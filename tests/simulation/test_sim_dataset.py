"""Data set generation: determinism, truth files, manifest, splits, resume, bad input."""

import csv
import json
import math
from collections import Counter

import numpy as np
import pytest

from rootscope.dataset import MANIFEST_COLUMNS, assign_splits, bucket
from rootscope.errors import RootscopeError
from rootscope.io import read_point_cloud, read_rsml
from rootscope.simulation import dataset as ds
from rootscope.simulation import (
    dataset_table,
    generate_dataset,
    generate_plant,
    plan_dataset,
    plant_seed,
)
from rootscope.skeleton.traits import compute_traits, visible_tree


def _traits_equal(a: dict, b: dict):
    assert a.keys() <= b.keys()
    for k, v in a.items():
        if isinstance(v, float):
            if math.isnan(v):  # NaN written as null
                assert b[k] is None
            else:
                assert b[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
        else:
            assert b[k] == v, k


def test_plan_is_deterministic_and_seeds_depend_on_id_only():
    a = plan_dataset("benchmark", seed=5)
    b = plan_dataset("benchmark", seed=5)
    assert a == b and len(a) == 780  # 600 without a container, the container slice of 180
    assert len({p.plant_id for p in a}) == 780
    # a plant's seed and age do not depend on what else is in the plan
    sub = {p.plant_id: p for p in plan_dataset("benchmark", species=["zea_mays"], seed=5)}
    for p in a:
        if p.plant_id in sub:
            assert sub[p.plant_id].seed == p.seed == plant_seed(5, p.plant_id)
            assert sub[p.plant_id].age == p.age
    assert plan_dataset("benchmark", seed=6)[0].seed != a[0].seed
    assert len(plan_dataset("full")) == 1500
    assert 20 <= len(plan_dataset("small")) <= 30


def test_presets_composition():
    full = Counter(p.species for p in plan_dataset("full"))
    big = [k for k, n in full.items() if n >= 400]
    assert len(big) == 2 and len(full) == 12
    assert sorted(n for k, n in full.items() if k not in big) == [10] * 10
    bench = Counter((p.species, p.condition) for p in plan_dataset("benchmark") if p.container == "none")
    assert set(bench.values()) == {10} and len(bench) == 60
    boxed = Counter((p.species, p.container) for p in plan_dataset("benchmark") if p.container != "none")
    assert set(boxed.values()) == {5} and len(boxed) == 36


def test_ages_within_species_range():
    from rootscope.simulation import SPECIES

    for p in plan_dataset("benchmark"):
        lo, hi = SPECIES[p.species].ages
        assert lo <= p.age <= hi


def test_splits_stratified_70_20_10():
    plan = plan_dataset("benchmark", seed=1, containers=["none"])
    sp = assign_splits(plan, seed=1)
    assert sp == assign_splits(plan, seed=1)
    assert Counter(sp.values()) == {"train": 420, "val": 120, "test": 60}
    cells = Counter((p.species, p.condition, sp[p.plant_id]) for p in plan)
    for p in plan:
        assert cells[(p.species, p.condition, "train")] == 7
        assert cells[(p.species, p.condition, "val")] == 2
        assert cells[(p.species, p.condition, "test")] == 1
    assert assign_splits(plan, seed=2) != sp
    small = plan_dataset("small")
    c = Counter(assign_splits(small).values())
    assert abs(c["train"] - 0.7 * len(small)) <= 1 and c["test"] >= 1


def test_bucket_edges_follow_the_papers_columns_100_to_500_inclusive():
    assert bucket(99) == "lt100" and bucket(100) == "100to500"
    assert bucket(500) == "100to500" and bucket(501) == "ge500"


def test_small_preset_end_to_end(small_dataset):
    out, res, calls = small_dataset
    plan = plan_dataset("small")
    assert res.n_planned == len(plan) == res.n_generated and not res.failures
    assert calls and calls[-1][0] == calls[-1][1] == len(plan)
    with open(out / "manifest.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0].keys()) == MANIFEST_COLUMNS
    assert [r["plant_id"] for r in rows] == [p.plant_id for p in plan]
    for r in rows:
        for col in ("scan", "truth_rsml", "truth_json", "meta"):
            assert (out / r[col]).is_file()
        assert r["bucket"] == bucket(int(r["root_count"]))
        assert r["split"] in ("train", "val", "test")
        meta = json.loads((out / r["meta"]).read_text())
        assert meta["units"] == "cm" and meta["species"] == r["species"]
        assert meta["condition"] == r["condition"] and meta["age_days"] == float(r["age_days"])
        assert meta["root_count"] == int(r["root_count"])
        for k in ("seed", "parameter_file", "perturbations", "scanner", "n_points"):
            assert k in meta
        assert meta["scanner"]["settings"]["name"] == "realistic"
        assert 10_000 <= meta["n_points"] <= 150_000
    cfg = json.loads((out / "dataset.json").read_text())
    assert cfg["seed"] == 0 and cfg["preset"] == "small"


def test_truth_json_equals_traits_of_truth_rsml(small_dataset):
    out, _, _ = small_dataset
    for pid in ("daucus_carota-drought-0000", "triticum_aestivum-phosphorus_deficit-0001"):
        truth = json.loads((out / pid / "truth.json").read_text())
        tree = read_rsml(out / pid / "truth.rsml")
        assert tree.units == "cm" and np.allclose(tree.up, [0, 0, 1])
        res = truth["visibility"]["resolution"]
        t = compute_traits(visible_tree(tree, resolution=res)).to_dict()
        _traits_equal(t, truth)
        assert truth["root_count"] <= truth["n_roots_simulated"] == len(tree)


def test_scan_file_matches_meta(small_dataset):
    out, _, _ = small_dataset
    pid = "pisum_sativum-control-0000"
    pc = read_point_cloud(out / pid / "scan.ply")
    meta = json.loads((out / pid / "meta.json").read_text())
    assert pc.units == "cm" and len(pc) == meta["n_points"]


def test_seed_reproduces_a_plant_exactly(small_dataset, tmp_path):
    """The same plant made again, in this process, equals the one made by a worker."""
    out, _, _ = small_dataset
    spec = next(p for p in plan_dataset("small") if p.plant_id == "hordeum_vulgare-drought-0001")
    generate_plant(spec, tmp_path, "realistic")
    a = read_point_cloud(out / spec.plant_id / "scan.ply").points
    b = read_point_cloud(tmp_path / spec.plant_id / "scan.ply").points
    assert np.array_equal(a, b)
    ta = json.loads((out / spec.plant_id / "truth.json").read_text())
    tb = json.loads((tmp_path / spec.plant_id / "truth.json").read_text())
    assert ta == tb
    ra, rb = read_rsml(out / spec.plant_id / "truth.rsml"), read_rsml(tmp_path / spec.plant_id / "truth.rsml")
    assert all(np.array_equal(x.points, y.points) for x, y in zip(ra.roots, rb.roots, strict=False))


def test_describe_table(small_dataset):
    out, _, _ = small_dataset
    md = dataset_table(out)
    lines = md.splitlines()
    assert lines[0].startswith("| species | system | control | drought | phosphorus_deficit |")
    assert any("*Daucus carota*" in line for line in lines)
    assert "**total**" in md and "24" in md and "points per scan" in md


def test_resume_skips_finished_plants(tmp_path, monkeypatch):
    kw = {"preset": "small", "species": ["hordeum_vulgare"], "conditions": ["control"], "seed": 3, "workers": 1}
    first = generate_dataset(tmp_path, **kw)
    assert first.n_generated == 2
    # an interrupted plant: its folder exists but meta.json (written last) does not
    victim = tmp_path / "hordeum_vulgare-control-0001"
    (victim / "meta.json").unlink()
    keep_mtime = (tmp_path / "hordeum_vulgare-control-0000" / "scan.ply").stat().st_mtime_ns
    made = []
    real = ds.generate_plant
    monkeypatch.setattr(ds, "generate_plant", lambda spec, *a, **k: made.append(spec.plant_id) or real(spec, *a, **k))
    second = generate_dataset(tmp_path, **kw)
    assert made == ["hordeum_vulgare-control-0001"]
    assert second.n_skipped == 1 and second.n_generated == 1
    assert (tmp_path / "hordeum_vulgare-control-0000" / "scan.ply").stat().st_mtime_ns == keep_mtime
    with open(tmp_path / "manifest.csv") as f:
        assert len(list(csv.DictReader(f))) == 2
    # a different seed into the same folder would mix plants: refused
    with pytest.raises(RootscopeError, match="seed"):
        generate_dataset(tmp_path, **{**kw, "seed": 4})


def _no_simulation(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("simulation started")

    monkeypatch.setattr(ds, "_work", boom)
    monkeypatch.setattr(ds, "generate_plant", boom)


def test_unwritable_output_fails_before_simulating(tmp_path, monkeypatch):
    _no_simulation(monkeypatch)
    afile = tmp_path / "a_file"
    afile.write_text("x")
    with pytest.raises(RootscopeError):
        generate_dataset(afile, preset="small")
    with pytest.raises(RootscopeError):
        generate_dataset(afile / "sub", preset="small")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        import os

        if not os.access(ro, os.W_OK):  # (root ignores permissions)
            with pytest.raises(RootscopeError, match="writable|permission"):
                generate_dataset(ro, preset="small")
    finally:
        ro.chmod(0o700)


def test_bad_names_fail_before_touching_disk(tmp_path, monkeypatch):
    _no_simulation(monkeypatch)
    with pytest.raises(RootscopeError, match="valid species"):
        generate_dataset(tmp_path / "x", species=["mango"])
    with pytest.raises(RootscopeError, match="valid conditions"):
        generate_dataset(tmp_path / "x", conditions=["salt"])
    with pytest.raises(RootscopeError, match="valid presets"):
        generate_dataset(tmp_path / "x", preset="huge")
    with pytest.raises(RootscopeError, match="clean, realistic"):
        generate_dataset(tmp_path / "x", scanner="lidar")
    with pytest.raises(RootscopeError, match="n-per-cell"):
        generate_dataset(tmp_path / "x", n_per_cell=0)
    assert not (tmp_path / "x").exists()


def test_a_failing_plant_does_not_stop_the_batch(tmp_path, monkeypatch):
    real = ds.generate_plant

    def flaky(spec, *a, **k):
        if spec.index == 0:
            raise RuntimeError("scanner jammed")
        return real(spec, *a, **k)

    monkeypatch.setattr(ds, "generate_plant", flaky)
    res = generate_dataset(tmp_path, preset="small", species="hordeum_vulgare", conditions="control", workers=1)
    assert list(res.failures) == ["hordeum_vulgare-control-0000"]
    assert "scanner jammed" in res.failures["hordeum_vulgare-control-0000"]
    with open(tmp_path / "manifest.csv") as f:
        assert [r["plant_id"] for r in csv.DictReader(f)] == ["hordeum_vulgare-control-0001"]


def test_missing_cplantbox_says_how_to_install(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "plantbox", None)  # import plantbox -> ImportError
    with pytest.raises(RootscopeError, match=r"pip install rootscope\[sim\]"):
        generate_dataset(tmp_path / "x", preset="small")
    assert not (tmp_path / "x").exists()
