"""The corpus: splits, kinds, few-shot and zero-shot parts, truth labels, the filter at work."""

import json
from collections import Counter

import pytest

from rootscope.corpus import KINDS, verify
from rootscope.corpus.build import FEW_SHOT_KIND, ZERO_SHOT_KIND, _rng, choose_parts
from rootscope.errors import RootscopeError


def _load(res, split):
    return [json.loads(x) for x in open(res.out_dir / f"{split}.jsonl")]


def test_files_and_counts(corpus):
    for name in (
        "train.jsonl",
        "val.jsonl",
        "test.jsonl",
        "openai_train.jsonl",
        "openai_val.jsonl",
        "hf_train.jsonl",
        "hf_val.jsonl",
        "hf_test.jsonl",
        "stats.json",
        "reference.json",
        "card.md",
    ):
        assert (corpus.out_dir / name).is_file(), name
    train = _load(corpus, "train")
    assert len(train) == 400
    assert corpus.stats["counts"]["train"]["total"] == 400
    assert len(_load(corpus, "val")) == 80  # n_train / 5


def test_train_and_val_pairs_all_pass_the_filter_and_cite_before_concluding(corpus):
    for split in ("train", "val"):
        for it in _load(corpus, split):
            assert verify(it["answer"], it) == [], it["id"]
            assert it["answer"].index("Evidence:") < it["answer"].index("Reasoning:") < it["answer"].index("Answer:")
    assert corpus.stats["checks"]["train"]["rejected"] > 0  # the filter had something to do


def test_zero_shot_species_and_kind_have_no_training_pairs(corpus):
    parts = corpus.stats["parts"]
    assert len(parts["zeroshot_species"]) == 2 and parts["zeroshot_kind"] == ZERO_SHOT_KIND
    train = _load(corpus, "train") + _load(corpus, "val")
    for it in train:
        assert it["kind"] != ZERO_SHOT_KIND
        assert not {p["species"] for p in it["plants"]} & set(parts["zeroshot_species"])
        # not even as an option
        for o in it.get("options") or []:
            for s in parts["zeroshot_species"]:
                assert s.split("_")[0].capitalize() not in o


def test_few_shot_species_and_kind_have_one_to_five_training_pairs(corpus):
    parts = corpus.stats["parts"]
    train = _load(corpus, "train")
    assert len(parts["fewshot_species"]) == 3 and parts["fewshot_kind"] == FEW_SHOT_KIND
    per_species = Counter(s for it in train for s in {p["species"] for p in it["plants"]})
    for s in parts["fewshot_species"]:
        assert 1 <= per_species[s] <= 5, (s, per_species[s])
        assert per_species[s] == parts["fewshot_species_pairs"][s]
    n_kind = sum(1 for it in train if it["kind"] == FEW_SHOT_KIND)
    assert 1 <= n_kind <= 5 and n_kind == parts["fewshot_kind_pairs"]
    assert sum(1 for it in _load(corpus, "val") if it["part"] != "regular") == 0


def test_test_items_are_tagged_by_part_with_truth_labels(corpus):
    test = _load(corpus, "test")
    parts = corpus.stats["parts"]
    by_part = Counter(it["part"] for it in test)
    assert set(by_part) == {"regular", "fewshot", "zeroshot"}
    assert {it["kind"] for it in test} == set(KINDS)
    for it in test:
        sp = {p["species"] for p in it["plants"]}
        if it["kind"] == ZERO_SHOT_KIND or sp & set(parts["zeroshot_species"]):
            assert it["part"] == "zeroshot"
        elif it["kind"] == FEW_SHOT_KIND or sp & set(parts["fewshot_species"]):
            assert it["part"] == "fewshot"
        else:
            assert it["part"] == "regular"
        assert "reference_check" in it
    for it in test:
        if it["kind"] == "judgment":
            t, thr = it["label"]["true_value"], it["threshold"]
            assert it["label"]["answer"] == (t > thr["value"] if thr["op"] == ">" else t < thr["value"])
        if it["kind"] == "compare":
            tv = {int(k): v for k, v in it["label"]["true_values"].items()}
            best = max(tv, key=tv.get) if it["label"]["direction"] == "max" else min(tv, key=tv.get)
            assert it["label"]["plant"] == best


def test_value_labels_carry_the_true_trait(corpus, fake_dataset):
    from rootscope.corpus.evidence import traits_values

    for it in _load(corpus, "test"):
        if it["kind"] != "value":
            continue
        pid = it["plants"][(it["label"]["plant"] or 1) - 1]["plant_id"]
        truth = traits_values(json.loads((fake_dataset / pid / "truth.json").read_text()))
        assert it["label"]["true_value"] == pytest.approx(truth[it["label"]["field"]])


def test_multiple_choice_answer_positions_are_balanced(corpus):
    train = _load(corpus, "train")
    for kind in ("mc_species", "mc_condition"):
        for n in (4, 5):
            c = Counter(it["label"]["letter"] for it in train if it["kind"] == kind and len(it["options"]) == n)
            if sum(c.values()) < 20:
                continue
            assert set(c) == set("ABCDE"[:n]), c  # every position used, uniform within n options
            assert max(c.values()) <= 2.5 * min(c.values()), c
    for it in train:
        if it.get("options"):
            assert 4 <= len(it["options"]) <= 5


def test_extracted_evidence_contradicting_the_true_label_is_rejected(builder):
    """A compare whose true winner is not the measured winner must not teach a contradiction."""
    rng = _rng(5, "contradict")
    ps = [p for p in builder.plants.values() if p.split == "train"]
    found = 0
    for i in range(len(ps) - 1):
        a, b = ps[i], ps[i + 1]
        for f in ("root_count", "total_length", "max_depth"):
            if (a.truth[f] - b.truth[f]) * (a.values[f] - b.values[f]) < 0:
                it = None
                for _ in range(40):
                    it = builder.compare([a, b], rng)
                    if it and it["label"]["field"] == f:
                        break
                if it and it["label"]["field"] == f:
                    assert "comparison_false" in verify(it["answer"], it)
                    found += 1
    assert found > 0


def test_choose_parts_is_deterministic_and_falls_back():
    a = choose_parts(["a", "b", "c", "d"], seed=3)
    assert a == choose_parts(["d", "c", "b", "a"], seed=3)
    assert len(a.zero_species) == 1 and len(a.few_species) == 1
    assert not set(a.zero_species) & set(a.few_species)
    assert choose_parts(["a", "b"]).zero_species == ()


def test_unknown_dataset_is_a_one_line_error(tmp_path):
    from rootscope.corpus import build_corpus

    with pytest.raises(RootscopeError, match="no such data set folder") as e:
        build_corpus(tmp_path / "nope", tmp_path / "qa")
    assert "nope" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(RootscopeError, match="manifest"):
        build_corpus(tmp_path, tmp_path / "qa")


@pytest.mark.slow  # builds the corpus twice (~4 s); make test-slow
def test_build_is_deterministic(fake_dataset, tmp_path):
    from rootscope.corpus import build_corpus

    a = build_corpus(fake_dataset, tmp_path / "a", n_train=60, seed=7)
    b = build_corpus(fake_dataset, tmp_path / "b", n_train=60, seed=7)
    for name in ("train.jsonl", "val.jsonl", "test.jsonl", "openai_train.jsonl"):
        assert (a.out_dir / name).read_bytes() == (b.out_dir / name).read_bytes(), name


def test_vision_observer_gets_a_png_outside_the_dataset(fake_dataset, tmp_path):
    """An image observer is called with the skeleton PNG, drawn into QA_DIR/png."""
    from rootscope import synthetic
    from rootscope.corpus.build import CorpusBuilder, choose_parts, load_plants
    from rootscope.corpus.extract import EXTRACTED_TREE, write_tree

    plants, _ = load_plants(fake_dataset)
    some = dict(list(plants.items())[:4])
    for pid in some:  # the fake data set has no extracted trees: give them one
        p = fake_dataset / pid / EXTRACTED_TREE
        if not p.exists():
            write_tree(synthetic.y_shape(units="cm"), p)
    seen = []

    class Fake:
        name = "fake-vision"

        def observe(self, record, png):
            seen.append(png)
            return "Seen from the picture."

    b = CorpusBuilder(
        some,
        choose_parts([p.species for p in some.values()]),
        observer=Fake(),
        dataset=fake_dataset,
        png_dir=tmp_path / "png",
    )
    assert len(seen) == len(some) and all(p.parent == tmp_path / "png" and p.is_file() for p in seen)
    assert all(p.observation == "Seen from the picture." for p in b.plants.values())
