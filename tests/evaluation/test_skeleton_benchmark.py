"""The skeleton benchmark: the paper's accuracy form, precision/recall, the report layout."""

import csv
import json

import numpy as np
import pytest

from rootscope import synthetic
from rootscope.dataset import MANIFEST_COLUMNS, bucket
from rootscope.evaluation.skeleton import (
    BUCKETS,
    METRICS,
    TRAIT_TOLERANCES,
    accuracy,
    evaluate_skeleton,
    markdown_report,
    precision_recall,
    within_shares,
    within_tolerance,
)
from rootscope.io import write_point_cloud_ply, write_rsml
from rootscope.skeleton.traits import compute_traits, visible_tree
from rootscope.types import Root, RootTree


def test_accuracy_is_one_minus_relative_error_floored_at_zero():
    assert accuracy(90, 100) == pytest.approx(0.9)
    assert accuracy(110, 100) == pytest.approx(0.9)
    assert accuracy(250, 100) == 0.0
    assert accuracy(float("nan"), 100) == 0.0


def test_buckets_follow_the_true_root_count():
    assert [bucket(n) for n in (99, 100, 500, 501)] == ["lt100", "100to500", "100to500", "ge500"]


def test_precision_and_recall_of_a_tree_against_itself_are_one():
    tree = synthetic.comb(3)
    assert precision_recall(tree, tree) == pytest.approx((1.0, 1.0))


def test_a_missing_lateral_costs_recall_and_an_extra_one_costs_precision():
    tree = synthetic.comb(3)
    partial = RootTree(tree.roots[:3], units=tree.units)
    p, r = precision_recall(partial, tree)
    assert p == pytest.approx(1.0) and r < 0.95
    stray = Root(99, np.array([[50.0, 50, 0], [50, 50, -40]]), np.full(2, 1.0))
    p2, r2 = precision_recall(RootTree(tree.roots + [stray], units=tree.units), tree)
    assert p2 < 0.95 and r2 == pytest.approx(1.0)


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    rows = []
    for k, tree in enumerate([synthetic.comb(4), synthetic.second_order(3, 2)]):
        pid = f"plant-{k}"
        (d / pid).mkdir()
        write_point_cloud_ply(
            synthetic.sample_tube_surface(tree, density=3.0, noise=0.03, rng=k), d / pid / "scan.ply", units="mm"
        )
        write_rsml(tree, d / pid / "truth.rsml")
        vis = visible_tree(tree)
        truth = compute_traits(vis).to_dict()
        truth["visibility"] = vis.metadata["visibility"]
        (d / pid / "truth.json").write_text(json.dumps(truth))
        (d / pid / "meta.json").write_text("{}")
        rows.append(
            {
                "plant_id": pid,
                "scan": f"{pid}/scan.ply",
                "truth_rsml": f"{pid}/truth.rsml",
                "truth_json": f"{pid}/truth.json",
                "meta": f"{pid}/meta.json",
                "species": "generated",
                "system": "tap",
                "condition": "control",
                "age_days": 1,
                "root_count": truth["root_count"],
                "bucket": bucket(truth["root_count"]),
                "n_points": 1,
                "split": "test",
            }
        )
    with open(d / "manifest.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=MANIFEST_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    return d


def test_report_has_every_metric_per_bucket_for_every_method(tiny_dataset):
    rep = evaluate_skeleton(tiny_dataset, split="test", methods=("wlbc", "lbc"))
    for name in ("wlbc", "lbc"):
        m = rep["methods"][name]
        for metric in METRICS:
            assert set(m[metric]) == set(BUCKETS)
        assert m["n"] == {"lt100": 2, "100to500": 0, "all": 2}
    w = rep["methods"]["wlbc"]
    assert w["rca"]["all"] >= 0.9 and w["lra"]["all"] >= 0.95 and w["recall"]["all"] >= 0.9
    md = markdown_report(rep)
    assert "| Model | RCA (<100) | LRA (<100) | RCA (100-500) | LRA (100-500) |" in md
    assert "RCA = mean_i max(0, 1 - |n_pred_i - n_true_i| / n_true_i)" in md


def test_within_tolerance_is_ten_percent_relative_and_five_degrees_for_angles():
    assert within_tolerance("total_length", 109.9, 100.0) == 1.0
    assert within_tolerance("total_length", 110.0, 100.0) == 1.0  # the edge counts
    assert within_tolerance("total_length", 110.5, 100.0) == 0.0
    assert within_tolerance("root_count", 89, 100) == 0.0
    assert within_tolerance("mean_branching_angle_deg", 64.9, 60.0) == 1.0
    assert within_tolerance("mean_branching_angle_deg", 65.5, 60.0) == 0.0
    assert within_tolerance("depth", None, 10.0) == 0.0  # a missing measurement is a miss
    assert within_tolerance("depth", float("nan"), 10.0) == 0.0
    assert np.isnan(within_tolerance("mean_branching_angle_deg", 50.0, float("nan")))  # no true lateral
    assert np.isnan(within_tolerance("width", 1.0, 0.0))


def test_within_shares_per_bucket_count_failures_as_misses():
    def row(b, pred, true, error=None):
        return {"bucket": b, "pred": {"depth": pred}, "true": {"depth": true}, "error": error}

    rows = [
        row("lt100", 10.5, 10.0),
        row("lt100", 12.0, 10.0),
        row("100to500", 9.5, 10.0),
        row("100to500", 10.0, 10.0, "boom"),
    ]
    w = within_shares(rows)
    assert w["depth"] == {"lt100": 0.5, "100to500": 0.5, "all": 0.5}
    assert w["n"]["depth"] == {"lt100": 2, "100to500": 2, "all": 4}
    assert w["root_count"] == {"lt100": None, "100to500": None, "all": None}


def test_report_has_the_per_trait_shares(tiny_dataset):
    rep = evaluate_skeleton(tiny_dataset, split="test", methods=("wlbc",))
    w = rep["methods"]["wlbc"]["within"]
    assert set(TRAIT_TOLERANCES) <= set(w)
    for trait in TRAIT_TOLERANCES:
        assert set(w[trait]) == set(BUCKETS)
    # recomputed from the per-scan rows, which carry both trait dicts
    ps = rep["per_scan"]
    expect = np.mean(
        [abs(r["pred"]["total_length"] - r["true"]["total_length"]) <= 0.1 * r["true"]["total_length"] for r in ps]
    )
    assert w["total_length"]["all"] == pytest.approx(expect)
    md = markdown_report(rep)
    assert "Share of plants within 10 % of the truth" in md
    assert "| wlbc | all (n = 2) |" in md and "| wlbc | 100-500" not in md  # empty bucket left out


def test_unknown_method_names_the_valid_ones(tiny_dataset):
    from rootscope.errors import RootscopeError

    with pytest.raises(RootscopeError, match="valid: wlbc, lbc"):
        evaluate_skeleton(tiny_dataset, methods=("nope",))


def test_parallel_report_is_in_job_order_and_equals_the_serial_one(tiny_dataset):
    # workers finish in any order; the report lists scans (and sums their means) in job order
    serial = evaluate_skeleton(tiny_dataset, split="test", methods=("wlbc", "lbc"))
    parallel = evaluate_skeleton(tiny_dataset, split="test", methods=("wlbc", "lbc"), workers=2)
    drop = {"seconds"}
    rows = [[{k: v for k, v in r.items() if k not in drop} for r in rep["per_scan"]] for rep in (serial, parallel)]
    assert rows[0] == rows[1]
    assert [(r["method"], r["plant_id"]) for r in rows[1]] == [
        (m, r["plant_id"]) for m in ("wlbc", "lbc") for r in rows[0][:2]
    ]
    for m in ("wlbc", "lbc"):
        for metric in ("rca", "lra", "tla"):
            assert serial["methods"][m][metric] == parallel["methods"][m][metric]


def _with_a_pot(tiny_dataset, d):
    """A copy of the tiny data set at ``d`` whose second plant grew in a pot: its manifest rows."""
    import shutil

    shutil.copytree(tiny_dataset, d)
    with open(d / "manifest.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    rows[1]["container"] = "pot"
    with open(d / "manifest.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=MANIFEST_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    return rows


def test_the_container_slice_has_its_own_rows(tiny_dataset, tmp_path):
    d = tmp_path / "boxed"
    rows = _with_a_pot(tiny_dataset, d)
    rep = evaluate_skeleton(d, split="test", methods=("wlbc",))
    by = rep["methods"]["wlbc"]["by_container"]
    assert sorted(by) == ["none", "pot"] and by["pot"]["n"]["all"] == 1 and by["none"]["n"]["all"] == 1
    pot_scan = next(s for s in rep["per_scan"] if s["plant_id"] == rows[1]["plant_id"])
    assert pot_scan["container"] == "pot" and by["pot"]["rca"]["all"] == pytest.approx(pot_scan["rca"])
    assert "within" in by["pot"]
    md = markdown_report(rep)
    assert "By container" in md and "| wlbc | pot | 1 |" in md
    # a data set without containers has no such rows
    assert "by_container" not in evaluate_skeleton(tiny_dataset, split="test", methods=("wlbc",))["methods"]["wlbc"]


def test_containers_filter_keeps_only_those_plants(tiny_dataset, tmp_path):
    from rootscope.errors import RootscopeError

    d = tmp_path / "boxed2"
    rows = _with_a_pot(tiny_dataset, d)
    rep = evaluate_skeleton(d, split="test", methods=("wlbc",), containers=["none"])
    assert [s["plant_id"] for s in rep["per_scan"]] == [rows[0]["plant_id"]] and rep["containers"] == ["none"]
    with pytest.raises(RootscopeError, match="no plants grown in column in split 'test'"):
        evaluate_skeleton(d, split="test", methods=("wlbc",), containers=["column"])
