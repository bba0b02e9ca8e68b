"""Calibrated reads (corpus.reads): classifiers, novelty, the error model, reads of an item,
and how answers cite them (render, verify)."""

import json

import numpy as np
import pytest

from rootscope.corpus.fields import FIELD_NAMES
from rootscope.corpus.reads import ErrorModel, ReadModel, item_reads, read_text, reads_block
from rootscope.corpus.render import render
from rootscope.corpus.templates import cite_read
from rootscope.corpus.verify import verify
from rootscope.errors import RootscopeError
from rootscope.lm.evaluate import strip_reads

SYSTEMS = {"a": "tap", "b": "tap", "c": "fibrous", "d": "fibrous", "z": "fibrous"}
CENTRES = {"a": (0.0, 0.0), "b": (4.0, 0.0), "c": (0.0, 4.0), "d": (4.0, 4.0), "z": (12.0, 12.0)}


def _plant(rng, species, condition):
    cx, cy = CENTRES[species]
    shift = {"control": 0.0, "drought": 1.5}[condition]
    f = {n: float("nan") for n in FIELD_NAMES}  # unmeasured: the reads stand at the median there
    f["root_count"] = cx + rng.normal(scale=0.3)
    f["total_length"] = cy + rng.normal(scale=0.3)
    f["max_depth"] = shift + rng.normal(scale=0.3)
    return f


def _rows(seed=0, n=12):
    rng = np.random.default_rng(seed)
    rows = []
    for s in "abcd":
        for c in ("control", "drought"):
            for _ in range(n):
                m, t = float(rng.uniform(10, 20)), None
                t = m * float(np.exp(rng.normal(0.1, 0.05)))  # the skeleton under-measures by ~10 %
                rows.append(
                    {
                        "features": _plant(rng, s, c),
                        "species": s,
                        "system": SYSTEMS[s],
                        "condition": c,
                        "pairs": {"root_count": (m, t)},
                    }
                )
    return rows


@pytest.fixture(scope="module")
def model():
    labels = {k: f"Species {k.upper()}" for k in SYSTEMS}
    return ReadModel.fit(_rows(), SYSTEMS, labels)


def test_species_read_separates_the_training_species(model):
    rng = np.random.default_rng(5)
    hits = 0
    for s in "abcd":
        for _ in range(5):
            p = model.class_probabilities(model.standardise(_plant(rng, s, "control")), "species")
            hits += max((k for k in p if k is not None), key=p.get) == s
    assert hits >= 18  # of 20 held-out plants
    assert model.info["species_cv_accuracy"] >= 0.9


def test_a_plant_far_from_every_training_species_reads_as_novel(model):
    rng = np.random.default_rng(6)
    near = model.class_probabilities(model.standardise(_plant(rng, "a", "control")), "species")[None]
    far = model.class_probabilities(model.standardise(_plant(rng, "z", "control")), "species")[None]
    assert far > 0.5 > near


def test_an_unseen_option_gets_the_novelty_share_by_its_system_type(model):
    rng = np.random.default_rng(7)
    z = model.standardise(_plant(rng, "z", "control"))
    p = model.option_probabilities(z, "species", ["a", "z", "b"])
    assert abs(sum(p) - 1) < 1e-9 and np.argmax(p) == 1


def test_system_read_follows_the_species_read_for_training_species(model):
    rng = np.random.default_rng(8)
    p = model.class_probabilities(model.standardise(_plant(rng, "c", "control")), "system")
    assert p["fibrous"] > 0.9


def test_condition_read_reads_the_plant_against_its_species(model):
    rng = np.random.default_rng(9)
    dry = model.class_probabilities(model.standardise(_plant(rng, "b", "drought")), "condition", "b")
    wet = model.class_probabilities(model.standardise(_plant(rng, "b", "control")), "condition", "b")
    assert dry["drought"] > 0.5 > wet["drought"]


def test_error_model_threshold_estimate_and_extreme_by_hand():
    # errors log(true / measured) of 0, 0.1 and 0.2 for every plant of the field
    em = ErrorModel.fit({"f": [(10.0, 10.0), (10.0, 10.0 * np.exp(0.1)), (10.0, 10.0 * np.exp(0.2))] * 4})
    # true = 10 x e^r > 10.5 <=> r > log(1.05) = 0.0488: 8 of 12 errors, (8 + 0.5) / 13
    assert em.p_above("f", 10.0, 10.5) == pytest.approx(8.5 / 13)
    assert em.estimate("f", 10.0) == pytest.approx(10.0 * np.exp(0.1))
    pe = em.p_extreme("f", [10.0, 5.0])
    assert pe[0] == 1.0 and pe[1] == 0.0
    assert em.p_above("g", 10.0, 1.0) is None  # no errors measured for that field


def test_read_model_round_trips_through_json(model):
    again = ReadModel.from_dict(json.loads(json.dumps(model.to_dict())))
    z = model.standardise(_plant(np.random.default_rng(10), "a", "control"))
    for what in ("species", "system", "condition"):
        a, b = model.class_probabilities(z, what), again.class_probabilities(z, what)
        assert a.keys() == b.keys() and all(abs(a[k] - b[k]) < 1e-12 for k in a)


def _item(model, **kw):
    rng = np.random.default_rng(11)
    feats = _plant(rng, "b", "control")
    fields = {n: {"value": 12.0, "level": "typical"} for n in FIELD_NAMES}
    item = {
        "kind": "mc_species",
        "units": "cm",
        "question": "Which species?",
        "label": None,
        "profile": None,
        "plants": [{"index": 1, "fields": fields, "read_features": feats, "species": None, "species_label": None}],
        **kw,
    }
    item["reads"] = item_reads(item, model)
    return item


def test_item_reads_rank_the_options_with_their_letters(model):
    it = _item(model, options=["Species A", "Species B", "Species C"], option_classes=("species", ["a", "b", "c"]))
    r = it["reads"]["species_read"]
    assert [e["letter"] for e in r["ranked"]][0] == "B"
    assert read_text(r).startswith("(B) Species B ")
    assert set(it["reads"]) >= {"species_read", "system_read", "condition_read"}
    assert "species_read: (B)" in reads_block(it["reads"])


def test_threshold_and_value_reads_use_the_error_model(model):
    it = _item(
        model,
        threshold={"value": 12.5, "kind": "count", "field": "root_count", "op": ">"},
        value_of=("root_count", None),
    )
    assert it["reads"]["threshold_read"]["ranked"][0]["key"] is True  # 12 x ~1.1 > 12.5
    assert it["reads"]["value_read"]["value"] == pytest.approx(12.0 * np.exp(0.1), rel=0.05)
    assert "measured 12" in read_text(it["reads"]["value_read"])


def test_an_answer_that_contradicts_its_read_fails_the_verifier_unless_it_says_why(model):
    it = _item(model, options=["Species A", "Species B"], option_classes=("species", ["a", "b"]))
    it["kind"], it["label"] = "mc_species", None
    good = cite_read(
        "Evidence: root count [[root_count]] (typical).\nReasoning: fits.\nAnswer: B",
        "species_read",
        it["reads"]["species_read"],
    )
    assert good.startswith("Evidence: species read [[species_read]], ") and verify(good, it) == []
    bad = good.replace("Answer: B", "Answer: A")
    assert "read_contradiction" in verify(bad, it)
    excused = bad.replace("Reasoning: ", "Reasoning: although the read ranks B first, ")
    assert "read_contradiction" not in verify(excused, it)
    assert "(B) Species B (p = " in render(good, it)


def test_a_class_asked_of_one_of_several_plants_is_a_compare_read(model):
    rng = np.random.default_rng(12)
    fields = {n: {"value": 12.0, "level": "typical"} for n in FIELD_NAMES}

    def plant(k, condition):
        feats = _plant(rng, "a", condition)
        return {"index": k, "fields": fields, "read_features": feats, "species": "a", "species_label": "Species A"}

    item = {
        "kind": "compare",
        "units": "cm",
        "question": "Which plant was drought-stressed?",
        "label": None,
        "profile": None,
        "plants": [plant(1, "control"), plant(2, "drought")],
        "compare_class": ("condition", "drought"),
    }
    item["reads"] = item_reads(item, model)
    r = item["reads"]["compare_read"]
    assert [e["key"] for e in r["ranked"]] == [2, 1] and r["ranked"][0]["p"] > 0.5 > r["ranked"][1]["p"]
    assert read_text(r).startswith("plant 2 ")
    for k in (1, 2):  # each plant's entry is its own condition read's drought probability
        alone = {**item, "plants": [item["plants"][k - 1]], "compare_class": None}
        own = {e["key"]: e["p"] for e in item_reads(alone, model)["condition_read"]["ranked"]}.get("drought")
        assert own is None or next(e["p"] for e in r["ranked"] if e["key"] == k) == pytest.approx(own)
    answer = "Evidence: comparison read [[compare_read]].\nReasoning: the comparison read ranks plant 2 first.\n"
    assert verify(answer + "Answer: plant 2", item) == []
    assert "read_contradiction" in verify(answer + "Answer: plant 1", item)


def test_a_yes_no_class_question_about_several_plants_is_a_class_read(model):
    rng = np.random.default_rng(13)
    fields = {n: {"value": 12.0, "level": "typical"} for n in FIELD_NAMES}

    def plant(k, species):
        feats = _plant(rng, species, "control")
        return {"index": k, "fields": fields, "read_features": feats, "species": None, "species_label": None}

    def item(plants, test):
        it = {"kind": "judgment", "units": "cm", "question": "Are both plants tap-rooted?", "label": None}
        it.update(profile=None, threshold=None, plants=plants, class_test=test)
        it["reads"] = item_reads(it, model)
        return it

    tap = [plant(1, "a"), plant(2, "b")]  # species a and b are tap-rooted, c fibrous
    both = item(tap, ("system", "tap", "all", [1, 2]))
    r = both["reads"]["class_read"]
    assert (
        r["ranked"][0]["key"] is True
        and r["ranked"][0]["p"] > 0.5
        and "class_read: True " in reads_block(both["reads"])
    )
    mixed = item([tap[0], plant(2, "c")], ("system", "tap", "all", [1, 2]))
    assert mixed["reads"]["class_read"]["ranked"][0]["key"] is False
    either = item([tap[0], plant(2, "c")], ("system", "tap", "any", [1, 2]))
    assert either["reads"]["class_read"]["ranked"][0]["key"] is True
    answer = "Evidence: class read [[class_read]].\nReasoning: the class read ranks False first.\nAnswer: {}"
    assert verify(answer.format("False"), mixed) == []
    assert "read_contradiction" in verify(answer.format("True"), mixed)
    assert "class read False (p = " in render(answer.format("False"), mixed)


def test_no_reads_strips_the_reads_block():
    p = "[Evidence]\nPlant.\n\n[Reads]\nspecies_read: (A) x 0.90\n\n[Observation]\nobs\n\n[Question]\nq"
    assert strip_reads(p) == "[Evidence]\nPlant.\n\n[Observation]\nobs\n\n[Question]\nq"


# --------------------------------------------------------------------------- a model's reads from a rebuilt corpus


def _lm_run(argv):
    import argparse

    from rootscope.lm.cli import register as register_lm

    p = argparse.ArgumentParser(prog="rootscope")
    register_lm(p.add_subparsers(dest="command"))
    args = p.parse_args([str(a) for a in argv])
    return args.func(args)


def _model(tmp_path):
    d = tmp_path / "analyst"
    d.mkdir()
    info = {"name": "rootscope-analyst", "adapter": True, "recipe": {"rank": 8}, "metrics": {}, "data": "old"}
    (d / "rootscope.json").write_text(json.dumps(info))
    (d / "reads.json").write_text('{"old": 1}')
    (d / "reference.json").write_text('{"old": 2}')
    return d


def test_update_reads_copies_the_corpus_reads_and_records_their_skeleton(corpus, tmp_path, capsys):
    qa = corpus.out_dir
    d = _model(tmp_path)
    assert _lm_run(["lm", "update-reads", "--data", qa, "--model", d]) == 0
    assert "reads and reference from" in capsys.readouterr().out
    for name in ("reads.json", "reference.json"):
        assert (d / name).read_bytes() == (qa / name).read_bytes()
    info = json.loads((d / "rootscope.json").read_text())
    stats = json.loads((qa / "stats.json").read_text())
    assert info["reads"]["skeleton_fingerprint"] == stats["skeleton_fingerprint"]
    assert info["reads"]["fit"] == stats["reads"] and info["data"] == "old"  # the adapter's own corpus stays
    assert stats["skeleton_fingerprint"] in (d / "README.md").read_text()


def test_update_reads_refuses_a_broken_reads_file_and_keeps_the_model_s(corpus, tmp_path):
    import shutil

    qa = tmp_path / "qa"
    shutil.copytree(corpus.out_dir, qa)
    (qa / "reads.json").write_text('{"version": 1}')
    d = _model(tmp_path)
    with pytest.raises(RootscopeError, match="not a reads.json") as e:
        _lm_run(["lm", "update-reads", "--data", qa, "--model", d])
    assert str(qa / "reads.json") in str(e.value)
    assert (d / "reads.json").read_text() == '{"old": 1}' and (d / "reference.json").read_text() == '{"old": 2}'
    assert "reads" not in (d / "rootscope.json").read_text()


def test_update_reads_names_a_folder_that_is_no_model_and_a_broken_model_record(corpus, tmp_path):
    with pytest.raises(RootscopeError, match="not a rootscope model folder"):
        _lm_run(["lm", "update-reads", "--data", corpus.out_dir, "--model", tmp_path])
    d = _model(tmp_path)
    (d / "rootscope.json").write_text("{not json")
    with pytest.raises(RootscopeError, match="cannot read it as JSON") as e:
        _lm_run(["lm", "update-reads", "--data", corpus.out_dir, "--model", d])
    assert "rootscope.json" in str(e.value) and (d / "reads.json").read_text() == '{"old": 1}'
