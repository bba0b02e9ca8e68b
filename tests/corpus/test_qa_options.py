"""Each MC option's answer, as the corpus writes it had that option been right."""

import json

from rootscope.corpus.evidence import Reference, ReferenceSet, build_references
from rootscope.corpus.options import (
    OPTION_KINDS,
    OptionAnswers,
    class_profiles,
    level_profile,
    simulated_system,
)


def _items(out_dir, split):
    with open(out_dir / f"{split}.jsonl") as f:
        return [json.loads(line) for line in f]


def _truth(item):
    if item["kind"] == "judgment":
        return 0 if item["label"]["answer"] else 1
    return "ABCDE".index(item["label"]["letter"])


def test_level_profile_keeps_fields_whose_median_is_not_typical():
    assert level_profile({"a": [0, 1, 1], "b": [2, 2, 3], "c": [4, 4], "d": [3, 3, 4, 4]}) == {"a": 1, "d": 4}


def test_reference_json_records_the_builders_profiles(builder, corpus):
    d = json.loads((corpus.out_dir / "reference.json").read_text())
    assert d["profiles"] == {"species": builder.species_profiles, "system": builder.system_profiles}


def test_profiles_computed_from_reference_values_are_the_builders(builder):
    """For a corpus whose reference.json predates the profiles: the same rule, from the values."""
    train = {pid: p for pid, p in builder.plants.items()
             if p.split == "train" and p.species not in builder.parts.zero_species}
    refs = build_references({pid: p.values for pid, p in train.items()},
                            {pid: p.species for pid, p in train.items()}, {}, min_species=1)
    got = class_profiles(refs, simulated_system)
    assert got["species"] == builder.species_profiles
    assert got["system"] == builder.system_profiles


def test_the_right_options_answer_is_the_corpus_answer(corpus):
    """Written without the label, the right option's answer is exactly the reference answer."""
    options = OptionAnswers.from_reference_json(corpus.out_dir / "reference.json")
    n = 0
    for split in ("train", "test"):
        for it in _items(corpus.out_dir, split):
            if it["kind"] not in OPTION_KINDS:
                assert options(it) is None
                continue
            answers = options(it)
            n_choices = 2 if it["kind"] == "judgment" else len(it["options"])
            assert len(answers) == n_choices and len(set(answers)) == n_choices
            assert answers[_truth(it)] == it["answer"], it["id"]
            n += 1
    assert n > 100


def test_an_option_without_a_profile_is_answered_from_the_levels():
    g = Reference("all", "all reference plants (3 train plants of every species)", 3,
                  {"root_count": [10.0, 20.0, 30.0]})
    options = OptionAnswers(ReferenceSet(g, {}))
    item = {"kind": "mc_species", "options": ["Zea mays (maize)", "Unknown grass"],
            "plants": [{"fields": {"root_count": {"value": 25.0, "level": "high"}}}]}
    a = options(item)
    assert a[1].startswith("Evidence: root count [[root_count]] (high).")
    assert "of the options, Unknown grass fits these levels best" in a[1] and a[1].endswith("Answer: B")
    item["kind"] = "mc_condition"
    assert options(item) is None  # not a condition the corpus knows
    item.update(kind="mc_species", plants=[{"fields": {}}])
    assert options(item) is None  # no evidence to cite (the no_evidence ablation)


def test_a_file_that_is_not_a_reference_is_a_clear_error(tmp_path):
    import pytest

    from rootscope.errors import RootscopeError

    bad = tmp_path / "reference.json"
    bad.write_text('{"species": {}}')
    with pytest.raises(RootscopeError, match="reference.json: not a corpus reference file"):
        OptionAnswers.from_reference_json(bad)
