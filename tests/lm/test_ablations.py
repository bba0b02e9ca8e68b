"""Tests of the VQA ablations: truth-evidence items and the classical MC baseline.

The truth tests run the corpus builder's own code on a tiny fake data set (13 synthetic
plants with truth.rsml, truth.json, meta.json and an "extracted" record that is the
visible tree squashed vertically, so extracted and true values differ in traits and
shape alike). The classifier tests use hand-made items with a planted rule.
"""

import csv
import json

import numpy as np
import pytest

from rootscope import synthetic
from rootscope.corpus import extract as X
from rootscope.corpus.build import CorpusBuilder, _Positions, choose_parts, load_plants
from rootscope.corpus.evidence import (
    Reference,
    ReferenceSet,
    shape_values,
    traits_values,
)
from rootscope.corpus.fields import FIELD_NAMES, FIELDS
from rootscope.corpus.observation import describe
from rootscope.corpus.render import format_value
from rootscope.corpus.verify import verify
from rootscope.dataset import MANIFEST_COLUMNS, load_truth
from rootscope.errors import RootscopeError
from rootscope.io import write_rsml, write_traits_json
from rootscope.lm import ablations as A
from rootscope.simulation.species import SPECIES
from rootscope.skeleton.traits import compute_traits, visible_tree
from rootscope.types import Root, RootTree

RESOLUTION = 0.05
#: (species, split, condition) of the fake plants: 8 daucus train plants give it a
#: species reference (MIN_SPECIES_REFERENCE), zea_mays has only the global one
PLANTS = (
    [("daucus_carota", "train", ("control", "drought")[i % 2]) for i in range(8)]
    + [("zea_mays", "train", ("control", "drought")[i % 2]) for i in range(3)]
    + [("daucus_carota", "test", "drought"), ("zea_mays", "test", "control")]
)
NO_TRUE_ANGLE = "daucus_carota-drought-0011"  # its truth.json has no branching angle


def _squash(tree: RootTree) -> RootTree:
    """The "extracted" tree: 80 % of the true depth (an imperfect skeleton)."""
    base = tree.base if tree.base is not None else tree.roots[0].points[0]
    roots = [
        Root(r.id, base + (r.points - base) * [1.0, 1.0, 0.8], r.radii, r.parent, r.parent_node, r.order)
        for r in tree.roots
    ]
    return RootTree(roots, units=tree.units, up=tree.up, base=base)


def _write_plant(root, k: int, species: str, split: str, condition: str) -> dict:
    pid = f"{species}-{condition}-{k:04d}"
    d = root / pid
    d.mkdir()
    sp = SPECIES[species]
    fibrous = sp.system == "fibrous"
    tree = synthetic.random_root_system(
        n_primary=3 if fibrous else 1, n_laterals=5, n_sub=1, depth=15.0 + k, radius=0.05, rng=k, step=0.5, units="cm"
    )
    vis = visible_tree(tree, resolution=RESOLUTION)
    write_rsml(tree, d / "truth.rsml", plant_label=pid)
    traits = compute_traits(vis)
    write_traits_json(traits, d / "truth.json", extra={"visibility": {"resolution": RESOLUTION}})
    if pid == NO_TRUE_ANGLE:
        truth = json.loads((d / "truth.json").read_text())
        (d / "truth.json").write_text(json.dumps({**truth, "mean_branching_angle_deg": None}))
    meta = {
        "plant_id": pid,
        "species": species,
        "species_name": sp.name,
        "common_name": sp.common_name,
        "system": sp.system,
        "condition": condition,
    }
    (d / "meta.json").write_text(json.dumps(meta))
    rec = {
        "plant_id": pid,
        "extract_version": X.EXTRACT_VERSION,
        "skeleton_fingerprint": X.skeleton_fingerprint(),
        "method": "fake",
        "resolution": RESOLUTION,
        "units": "cm",
        **X.traits_record(_squash(vis)),
    }
    (d / X.EXTRACTED_JSON).write_text(json.dumps(rec))
    return {
        "plant_id": pid,
        "scan": f"{pid}/scan.ply",
        "truth_rsml": f"{pid}/truth.rsml",
        "truth_json": f"{pid}/truth.json",
        "meta": f"{pid}/meta.json",
        "species": species,
        "system": sp.system,
        "condition": condition,
        "age_days": 10.0,
        "root_count": int(traits.root_count),
        "bucket": "lt100",
        "n_points": 0,
        "split": split,
    }


@pytest.fixture(scope="module")
def fake(tmp_path_factory):
    """(data set folder, reference.json, builder, {plant_id: Plant}) of the fake data set."""
    root = tmp_path_factory.mktemp("dataset")
    rows = [_write_plant(root, k, *spec) for k, spec in enumerate(PLANTS)]
    with open(root / "manifest.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=MANIFEST_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    plants, failed = load_plants(root)
    assert not failed
    b = CorpusBuilder(plants, choose_parts([p.species for p in plants.values()]), seed=0)
    ref_path = root.parent / "reference.json"
    ref_path.write_text(json.dumps(b.refs.to_dict()))
    return root, ref_path, b, plants


@pytest.fixture(scope="module")
def items(fake):
    """Items of every kind about the two test plants, made by the builder."""
    _, _, b, plants = fake
    dc, zm = plants[NO_TRUE_ANGLE], plants["zea_mays-control-0012"]
    rng, pos = np.random.default_rng(0), _Positions(np.random.default_rng(1))
    # a judgment draw can fail (a threshold equal to the true value): take the first that works
    judgment = next(j for seed in range(20) if (j := b.judgment(dc, np.random.default_rng(seed), True)))
    out = [
        b.value(dc, rng, True),
        b.value(zm, rng, False, other=dc),
        judgment,
        b.mc_species(dc, rng, pos, ["daucus_carota", "zea_mays", "pisum_sativum", "lupinus_albus", "brassica_napus"]),
        b.mc_system(zm, rng, pos),
        b.mc_condition(dc, rng, pos),
        b.inference(zm, rng),
        b.compare([dc, zm], rng),
    ]
    assert all(out)
    for i, it in enumerate(out):
        it.update(id=f"test-{i:05d}", split="test", part="regular", reference_check=[])
    return out


def _true_values(dataset, pid):
    truth, tree, _ = load_truth(dataset / pid)
    features = X.tree_features(tree)
    return {**traits_values(truth), **shape_values(features)}, describe(features, truth["count_per_order"])


def test_truth_items_carry_true_values_and_observation(fake, items):
    dataset, ref_path, _, _ = fake
    before = json.dumps(items)
    new = A.truth_evidence_items(items, dataset, ref_path)
    assert json.dumps(items) == before  # copies: the corpus items are untouched
    assert [it["id"] for it in new] == [it["id"] for it in items]
    for old_it, it in zip(items, new, strict=True):
        for old, entry in zip(old_it["plants"], it["plants"], strict=True):
            true, observation = _true_values(dataset, entry["plant_id"])
            assert entry["observation"] == observation
            for f in FIELD_NAMES:
                if true[f] is None:
                    assert entry["fields"][f] == old["fields"][f]
                else:
                    assert entry["fields"][f]["value"] == true[f]
            # the squashed skeleton differs from the truth in traits and shape alike
            assert old["fields"]["depth"]["value"] != entry["fields"]["depth"]["value"]
            assert old["fields"]["spread_ratio"]["value"] != entry["fields"]["spread_ratio"]["value"]
    assert new[0]["plants"][0]["plant_id"] == NO_TRUE_ANGLE  # no true angle: the field is kept
    angle = "mean_branching_angle_deg"
    assert new[0]["plants"][0]["fields"][angle] == items[0]["plants"][0]["fields"][angle]


def test_truth_items_relevel_against_the_entry_reference(fake, items, tmp_path):
    """A crafted reference: every value is above the daucus population and below the global one."""
    dataset, _, _, _ = fake
    big = {f: np.full(10, 1e12) for f in FIELD_NAMES}
    small = {f: np.full(10, -1e12) for f in FIELD_NAMES}
    refs = ReferenceSet(
        Reference("all", "all", 10, big), {"daucus_carota": Reference("daucus_carota", "daucus", 10, small)}
    )
    path = tmp_path / "reference.json"
    path.write_text(json.dumps(refs.to_dict()))
    new = A.truth_evidence_items(items, dataset, path)
    seen = set()
    for old_it, it in zip(items, new, strict=True):
        for old, entry in zip(old_it["plants"], it["plants"], strict=True):
            assert entry["reference"] == old["reference"]
            seen.add(entry["reference"])
            want = "very high" if entry["reference"] == "daucus_carota" else "very low"
            true, _ = _true_values(dataset, entry["plant_id"])
            for f in FIELD_NAMES:
                assert entry["fields"][f]["level"] == (old["fields"][f]["level"] if true[f] is None else want)
    assert seen == {"all", "daucus_carota"}


def test_truth_items_prompt_answer_and_label_follow_the_evidence(fake, items):
    dataset, ref_path, _, _ = fake
    new = A.truth_evidence_items(items, dataset, ref_path)
    stale = 0
    for old_it, it in zip(items, new, strict=True):
        # the answer is written again: right levels, true comparisons (a class profile the
        # true levels do not support is possible: test items are not filtered)
        assert it["reference_check"] == verify(it["answer"], it)
        assert set(it["reference_check"]) <= {"conclusion_unsupported"}
        stale += "level_contradiction" in verify(old_it["answer"], it)
        for entry in it["plants"]:
            assert entry["observation"] in it["prompt"]
            prefix = f"plant_{entry['index']}." if len(it["plants"]) > 1 else ""
            for f in FIELDS:
                e = entry["fields"][f.name]
                line = f"- {prefix}{f.name} = {format_value(f.name, e['value'], 'cm')} ({e['level']})"
                assert line in it["prompt"]
    assert stale  # the old answers cite the old levels
    value = new[0]
    name = value["label"]["field"]
    shown = value["plants"][0]["fields"][name]["value"]
    assert value["label"]["measured_value"] == shown == value["label"]["true_value"]
    assert format_value(name, shown, "cm") in value["rendered_answer"]
    old_depth = format_value("depth", items[0]["plants"][0]["fields"]["depth"]["value"], "cm")
    assert f"- depth = {old_depth} " not in value["prompt"]
    assert new[2]["threshold"] == items[2]["threshold"]  # a judgment: threshold and label stay
    assert new[2]["label"]["answer"] == items[2]["label"]["answer"]


def test_truth_items_read_each_plant_once(fake, items, monkeypatch):
    dataset, ref_path, _, _ = fake
    calls = []

    def counting(plant_dir):
        calls.append(plant_dir.name)
        return load_truth(plant_dir)

    monkeypatch.setattr(A, "load_truth", counting)
    A.truth_evidence_items(items, dataset, ref_path)
    assert sorted(calls) == sorted({p["plant_id"] for it in items for p in it["plants"]})


def test_truth_items_missing_plant_or_reference_is_a_clear_error(fake, items):
    dataset, ref_path, _, _ = fake
    it = json.loads(json.dumps(items[0]))
    it["plants"][0]["plant_id"] = "daucus_carota-control-0099"
    with pytest.raises(RootscopeError, match="daucus_carota-control-0099"):
        A.truth_evidence_items([it], dataset, ref_path)
    it = json.loads(json.dumps(items[0]))
    it["plants"][0]["reference"] = "no_such_species"
    with pytest.raises(RootscopeError, match="no_such_species"):
        A.truth_evidence_items([it], dataset, ref_path)


# --------------------------------------------------------------------------- classical baseline

SPECIES_COUNT = {"a": 10.0, "b": 100.0, "c": 1000.0}  # root_count decides the species
CONDITION_LENGTH = {"control": 50.0, "drought": 500.0}  # total_length decides the condition


def _entry(pid: str, species: str, condition: str, rng) -> dict:
    values = {f: float(rng.normal(5.0, 1.0)) for f in FIELD_NAMES}
    values["root_count"] = SPECIES_COUNT[species] * rng.uniform(0.8, 1.2)
    values["total_length"] = CONDITION_LENGTH[condition] * rng.uniform(0.8, 1.2)
    values["tortuosity"] = None if rng.random() < 0.3 else values["tortuosity"]  # NaN features
    return {
        "index": 1,
        "plant_id": pid,
        "species": species,
        "fields": {f: {"value": v, "level": "typical"} for f, v in values.items()},
    }


def _mc(kind: str, entry: dict, keys: list, correct: str, part: str = "regular", id_: str = "") -> dict:
    return {
        "kind": kind,
        "id": id_,
        "part": part,
        "plants": [entry],
        "label": {"letter": "ABCDE"[keys.index(correct)], "class": correct, "option_keys": keys},
    }


def _train_items(rng) -> list:
    """90 plants (neutral ids: the condition is known from labels only) and some pairs."""
    items = []
    for k in range(90):
        sp, cond = "abc"[k % 3], ("control", "drought")[(k // 3) % 2]
        e = _entry(f"p{k:03d}", sp, cond, rng)
        items.append(_mc("mc_species", e, ["a", "b", "c"], sp))
        if k % 2:
            items.append(_mc("mc_condition", e, ["control", "drought"], cond))
        else:
            items.append({"kind": "inference", "plants": [e], "label": {"condition": cond}})
    # a plant in a value pair only: a species row, no condition row
    items.append({"kind": "value", "plants": [_entry("q000", "b", "drought", rng)], "label": {}})
    return items


def test_classical_mc_learns_the_planted_rule():
    pytest.importorskip("sklearn")
    rng = np.random.default_rng(0)
    test = []
    for k, sp in enumerate("abcabc"):
        cond = ("control", "drought")[k % 2]
        e = _entry(f"t{k}", sp, cond, rng)
        keys = [["c", "a", "b"], ["b", "c", "a"]][k % 2]
        test.append(_mc("mc_species", e, keys, sp, "regular", f"s{k}"))
        ckeys = [["drought", "control"], ["control", "drought"]][k % 2]
        test.append(_mc("mc_condition", e, ckeys, cond, "fewshot", f"c{k}"))
    test.append(_mc("mc_system_type", e, ["tap", "fibrous"], "tap", "zeroshot", "sys"))
    test.append({"kind": "judgment", "id": "j", "part": "fewshot", "plants": [e], "label": {"answer": True}})
    res = A.classical_mc(_train_items(rng), test, seed=0)
    assert res["mc"] == 1.0 and res["n"] == 12
    assert res["by_kind"] == {"mc_species": {"mc": 1.0, "n": 6}, "mc_condition": {"mc": 1.0, "n": 6}}
    assert res["by_part"] == {"regular": {"mc": 1.0, "n": 6}, "fewshot": {"mc": 1.0, "n": 6}}
    assert res["kinds"] == ["mc_species", "mc_condition"]
    assert res["predictions"] == {it["id"]: it["label"]["letter"] for it in test[:12]}


def test_classical_mc_gives_an_unseen_class_no_chance():
    pytest.importorskip("sklearn")
    rng = np.random.default_rng(1)
    like_a = _entry("u0", "a", "control", rng)  # an unseen species "z" that looks like "a"
    test = [
        _mc("mc_species", like_a, ["z", "c"], "z", "zeroshot", "unseen"),
        _mc("mc_species", like_a, ["y", "z"], "z", "zeroshot", "all_unseen"),
    ]
    res = A.classical_mc(_train_items(rng), test)
    assert res["predictions"] == {"unseen": "B", "all_unseen": "A"}  # c beats z; a tie goes to A
    assert res["by_part"]["zeroshot"] == {"mc": 0.0, "n": 2}
    assert res["by_kind"]["mc_condition"] == {"mc": None, "n": 0}
