"""The consistency filter passes clean pairs and catches each kind of corruption."""

import re

import pytest

from rootscope.corpus import KINDS, render, verify
from rootscope.corpus.build import _Positions, _rng
from rootscope.corpus.verify import tally


def _all_kinds(builder, p):
    """One item of every kind for plant p (compare with two more plants of the same split)."""
    rng = _rng(1, "t")
    pos = _Positions(_rng(1, "p"))
    others = [q for q in builder.plants.values() if q.split == p.split and q is not p][:2]
    pool = sorted({q.species for q in builder.plants.values()})
    items = [builder.value(p, rng, True), builder.value(p, rng, False, other=others[0])]
    items += [builder.judgment(p, rng, True) for _ in range(3)]
    items += [
        builder.mc_species(p, rng, pos, pool),
        builder.mc_system(p, rng, pos),
        builder.mc_condition(p, rng, pos),
        builder.inference(p, rng),
        builder.compare([p] + others, rng),
    ]
    return [it for it in items if it]


@pytest.fixture(scope="module")
def clean_items(builder):
    """Items of every kind over several plants whose reference answers pass the filter."""
    items = []
    for p in list(builder.plants.values())[::7]:
        items += [it for it in _all_kinds(builder, p) if not verify(it["answer"], it)]
    assert {it["kind"] for it in items} == set(KINDS)
    return items


def test_every_kind_is_generated_for_a_simulated_plant(builder):
    p = next(iter(builder.plants.values()))
    items = _all_kinds(builder, p)
    assert {it["kind"] for it in items} == set(KINDS)
    for it in items:
        assert it["answer"].startswith("Evidence: ") and "\nReasoning: " in it["answer"]
        assert re.search(r"\nAnswer: \S", it["answer"])
        assert "[[" not in it["rendered_answer"]  # every reference rendered
        assert "[Evidence]" in it["prompt"] and "[Observation]" in it["prompt"] and it["question"] in it["prompt"]
        # no number in an answer except through references (and plant names)
        bare = re.sub(r"\[\[[^\]]*\]\]|plant \d+", "", it["answer"])
        assert not re.search(r"\d", bare), it["answer"]
        if it.get("options"):
            assert 4 <= len(it["options"]) <= 5


def test_clean_pairs_pass(clean_items):
    assert all(verify(it["answer"], it) == [] for it in clean_items)


def _corrupt_each(items, fn):
    out = []
    for it in items:
        bad = fn(it)
        if bad is not None and bad != it["answer"]:
            out.append((it, bad))
    assert out, "no item could be corrupted this way"
    return out


def test_wrong_reference_is_caught(clean_items):
    def typo(it):
        return re.sub(r"\[\[((?:plant_\d+\.)?)([a-z_0-9]+)\]\]", r"[[\1\2_x]]", it["answer"], count=1)

    for it, bad in _corrupt_each(clean_items, typo):
        assert "unknown_reference" in verify(bad, it)
    # a plant that is not in the prompt
    for it, bad in _corrupt_each(
        [i for i in clean_items if i["kind"] == "compare"],
        lambda it: it["answer"].replace("[[plant_1.", "[[plant_9.", 1),
    ):
        assert "unknown_reference" in verify(bad, it)


def test_flipped_comparison_is_caught(clean_items):
    def flip(it):
        a = it["answer"]
        if " > [[" in a:
            return a.replace(" > [[", " < [[", 1)
        if " < [[" in a:
            return a.replace(" < [[", " > [[", 1)
        return None

    pairs = _corrupt_each(clean_items, flip)
    assert {it["kind"] for it, _ in pairs} >= {"compare", "judgment"}
    for it, bad in pairs:
        assert "comparison_false" in verify(bad, it)


def test_contradicting_level_word_is_caught(clean_items):
    swap = {"very low": "high", "low": "very high", "typical": "very low", "high": "low", "very high": "typical"}

    def contradict(it):
        m = re.search(r"\]\] \((very low|low|typical|high|very high)\)", it["answer"])
        if not m:
            return None
        a = it["answer"]
        return a[: m.start(1)] + swap[m.group(1)] + a[m.end(1) :]

    pairs = _corrupt_each(clean_items, contradict)
    assert {it["kind"] for it, _ in pairs} == set(KINDS)
    for it, bad in pairs:
        assert "level_contradiction" in verify(bad, it)


def test_wrong_conclusion_is_caught(clean_items):
    def wrong(it):
        a, k = it["answer"], it["kind"]
        head, concl = a.rsplit("Answer: ", 1)
        if k == "value":
            new = "[[root_count]]" if "total_length" in concl else "[[total_length]]"
            if len(it["plants"]) > 1:
                new = new.replace("[[", f"[[plant_{3 - (it['label']['plant'] or 1)}.")
        elif k == "judgment":
            new = "False" if concl.startswith("True") else "True"
        elif k.startswith("mc_"):
            new = "A" if concl != "A" else "B"
        elif k == "compare":
            new = f"plant {1 if it['label']['plant'] != 1 else 2}"
        else:
            new = "soil compaction" if it["label"]["condition"] != "compaction" else "nitrogen deficiency"
        return head + "Answer: " + new

    pairs = _corrupt_each(clean_items, wrong)
    assert {it["kind"] for it, _ in pairs} == set(KINDS)
    for it, bad in pairs:
        assert "conclusion_not_label" in verify(bad, it), (it["kind"], bad)


def test_numbers_outside_references_and_missing_parts_are_caught(clean_items):
    it = clean_items[0]
    assert "number_outside_reference" in verify(it["answer"].replace("Reasoning: ", "Reasoning: about 42 cm; "), it)
    assert "missing_conclusion" in verify(it["answer"].split("\nAnswer:")[0], it)
    two = next(i for i in clean_items if len(i["plants"]) == 2)
    assert "number_outside_reference" not in verify(two["answer"].replace("Reasoning: ", "Reasoning: plant 2; "), two)
    for bad in ("plant 3", "plants 20"):  # a plant the item does not have is a number
        assert "number_outside_reference" in verify(two["answer"].replace("Reasoning: ", f"Reasoning: {bad}; "), two)
    assert "bad_format" in verify("Reasoning: nothing.\nAnswer: A", it)


def test_rendered_numbers_are_the_measured_values(clean_items):
    it = next(i for i in clean_items if i["kind"] == "value")
    f, plant = it["label"]["field"], it["label"]["plant"] or 1
    from rootscope.corpus.render import format_value

    v = it["plants"][plant - 1]["fields"][f]["value"]
    assert render(it["answer"], it).endswith("Answer: " + format_value(f, v, it["units"]))


def test_tally_counts_first_and_all_reasons():
    t = tally([[], ["unknown_reference", "comparison_false"], ["comparison_false"], []])
    assert t["checked"] == 4 and t["passed"] == 2 and t["rejected"] == 2
    assert t["by_reason"] == {"unknown_reference": 1, "comparison_false": 1}
    assert t["all_reasons"] == {"unknown_reference": 1, "comparison_false": 2}


def test_consistent_is_the_verifier_without_the_labels_checks(clean_items):
    from rootscope.lm.evaluate import consistent

    assert all(consistent(it["answer"], it) for it in clean_items)
    # an answer that follows its read where the read was wrong (the label is another
    # option): the whole verifier rejects it (not the label), the consistency check does not
    only_label = []
    for it in clean_items:
        if it["kind"].startswith("mc_"):
            other = "A" if it["label"]["letter"] != "A" else "B"
            wrong = {**it, "label": {**it["label"], "letter": other}}
            if verify(it["answer"], wrong) == ["conclusion_not_label"]:
                only_label.append(wrong)
    assert only_label
    assert all(consistent(it["answer"], it) for it in only_label)
    # a level word the evidence does not give fails both
    it = next(it for it in clean_items if re.search(r"\]\] \(typical\)", it["answer"]))
    bad = it["answer"].replace("]] (typical)", "]] (very high)", 1)
    assert "level_contradiction" in verify(bad, it) and not consistent(bad, it)


def test_a_citation_after_another_fields_label_is_caught(clean_items):
    from rootscope.corpus.labels import LABELS

    def relabel(it):
        # the Evidence line's last field cited under another field's label
        ev = it["answer"].split("\n")[0]
        m = list(re.finditer(r"(?:, |: )([a-z][a-z -]*?) (\[\[(?:plant_\d+\.)?([a-z_0-9]+)\]\])", ev))
        m = [x for x in m if x.group(3) in LABELS and not x.group(3).endswith("_read")]
        if not m:
            return None
        x = m[-1]
        other = "tortuosity" if x.group(3) != "tortuosity" else "asymmetry index"
        return it["answer"].replace(x.group(1) + " " + x.group(2), other + " " + x.group(2), 1)

    pairs = _corrupt_each(clean_items, relabel)
    assert len({it["kind"] for it, _ in pairs}) >= 5
    for it, bad in pairs:
        assert "label_mismatch" in verify(bad, it), bad


def test_prose_in_the_evidence_line_and_a_wrong_label_in_the_reasoning_are_caught(clean_items):
    it = next(i for i in clean_items if i["kind"] == "mc_condition")
    ev, rest = it["answer"].split("\n", 1)
    prose = ev.replace("Evidence: ", "Evidence: the plant looks stressed, ")
    assert "label_mismatch" in verify(prose + "\n" + rest, it)
    ref = re.search(r"\[\[(?:plant_\d+\.)?([a-z_0-9]+)\]\]", rest.split("\nAnswer")[0])
    wrong = "tortuosity" if ref.group(1) != "tortuosity" else "asymmetry index"
    assert "label_mismatch" in verify(ev + "\n" + rest.replace(ref.group(0), f"the {wrong} {ref.group(0)}", 1), it)
    # a synonym names its field too: "root radii" before another field's citation
    synonym = "the root radii" if ref.group(1) != "mean_radius" else "the rooting depth"
    assert "label_mismatch" in verify(ev + "\n" + rest.replace(ref.group(0), f"{synonym} {ref.group(0)}", 1), it)
    # "plant k" alone names a plant's value only right after the same field of another plant
    two = next(i for i in clean_items if i["kind"] == "compare")
    ev2, rest2 = two["answer"].split("\n", 1)
    first = re.search(r", [a-z][a-z -]*? of (plant \d+) \[\[", ev2)  # "hierarchical depth of plant 1 [[..."
    assert verify(two["answer"], two) == []
    assert "label_mismatch" in verify(ev2.replace(first.group(0), f", {first.group(1)} [[", 1) + "\n" + rest2, two)
    # a citation after words that are no field's label is the reasoning's own business
    assert verify(ev + "\n" + rest.replace(ref.group(0), f"so {ref.group(0)}", 1), it) == verify(it["answer"], it)
