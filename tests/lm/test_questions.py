"""Reading questions: the corpus' own phrasings (all must route) and free phrasings.

The corpus templates (``corpus.templates``) are formatted with every field label they
use and every option list the corpus shows; each must give its kind, field, threshold,
direction and option classes (100 %). The free phrasings (``FREE``) are what a plant
scientist would type; ``test_free_phrasings_route_right`` asserts that at least 90 %
route right (kind and every expected detail) and the misses accepted are ``MISSES``
(each checked to still miss, so a fix shows up). ``FREE`` ends with ``FREE_BLIND``, two
batches written before their routes were looked at.
"""

import itertools

import pytest

from rootscope.corpus import templates as T
from rootscope.corpus.build import _species_label
from rootscope.corpus.fields import FIELD_BY_NAME, FIELDS
from rootscope.corpus.render import format_value
from rootscope.lm.questions import (
    asked_class,
    class_test,
    comparison_of,
    corpus_kind,
    field_mention,
    guess_kind,
    option_classes,
    parse_threshold,
    question_topic,
    read_question,
    split_options,
    superlative_of,
)
from rootscope.simulation.species import SPECIES

LABELS = [(f.name, f.label) for f in FIELDS]
#: a threshold value per field kind, written as the corpus writes it (``format_value``)
SAMPLE = {
    "count": 42,
    "length": 23.4,
    "angle": 54.2,
    "density": 0.0555,
    "volume": 18263,
    "ratio": 0.44,
    "percent": 48,
    "per_length": 2.5,
    "index": 0.31,
}


@pytest.mark.parametrize(
    "q, asked",
    [
        ("Which plant was drought-stressed?", ("condition", "drought")),
        ("Which plant got less nitrogen?", ("condition", "nitrogen_deficit")),
        ("Which one is tap-rooted?", ("system", "tap")),
        ("Which of the two plants is a lupin?", ("species", "lupinus_albus")),
        ("Which of the two plants would cope better with drought?", None),  # about the roots
        ("Which plant is more drought-tolerant?", None),
        ("Are both plants tap-rooted?", None),
        ("Which plant has the most roots?", None),
    ],
)
def test_asked_class_is_a_class_asked_of_one_plant(q, asked):
    assert asked_class(q, question_topic(q)) == asked


@pytest.mark.parametrize(
    "q, n, test",
    [
        ("Are both plants tap-rooted?", 2, ("system", "tap", "all", [1, 2])),
        ("Are all three plants fibrous?", 3, ("system", "fibrous", "all", [1, 2, 3])),
        ("Was plant 2 drought-stressed?", 2, ("condition", "drought", "all", [2])),
        ("Is either of them a lupin?", 2, ("species", "lupinus_albus", "any", [1, 2])),
        ("Are both plants tap-rooted?", 1, None),  # one plant: its own class read answers
        ("Which plant was drought-stressed?", 2, None),  # not yes/no: a comparison
        ("Are both plants deep?", 2, None),  # no class
    ],
)
def test_class_test_is_a_yes_no_class_question_about_several_plants(q, n, test):
    assert class_test(q, question_topic(q), n) == test


def kind(q, n=1, options=None, units="cm"):
    q, opts = split_options(q) if options is None else (q, options)
    thr = parse_threshold(q, units) if not opts else None
    return guess_kind(q, n, opts, thr)


# =========================================================================== corpus templates


def value_cases():
    for (name, label), tpl in itertools.product(LABELS, T.VALUE_Q):
        yield tpl.format(label=label, of=T._of(None)), 1, name
        yield tpl.format(label=label, of=T._of(2)), 2, name


@pytest.mark.parametrize("q, n, name", list(value_cases()))
def test_corpus_value_questions(q, n, name):
    assert field_mention(q)[0] == name
    assert kind(q, n) == "value"
    assert parse_threshold(q, "cm") is None


def judgment_cases():
    for (name, label), op in itertools.product(LABELS, (">", "<")):
        value = SAMPLE[FIELD_BY_NAME[name].kind]
        thr = format_value(name, value, "cm")
        for tpl in T.JUDGMENT_Q[op]:
            yield tpl.format(label=label, of=T._of(None), thr=thr), name, op, value


@pytest.mark.parametrize("q, name, op, value", list(judgment_cases()))
def test_corpus_judgment_questions(q, name, op, value):
    t = parse_threshold(q, "cm")
    assert t == {"value": pytest.approx(value), "kind": FIELD_BY_NAME[name].kind, "field": name, "op": op}
    assert comparison_of(q) == op
    assert kind(q) == "judgment"
    # the same question about plants in mm: lengths, volumes, densities convert
    power = {"length": 1, "volume": 3, "density": -2, "per_length": -1}.get(FIELD_BY_NAME[name].kind, 0)
    assert parse_threshold(q, "mm")["value"] == pytest.approx(value * 10**power)


def compare_cases():
    for (name, (hi, lo)), tpl, n in itertools.product(T.SUPERLATIVES.items(), T.COMPARE_Q, (2, 3, 4)):
        for sup, d in ((hi, "max"), (lo, "min")):
            yield tpl.format(sup=sup, n=n, label=FIELD_BY_NAME[name].label), n, name, d


@pytest.mark.parametrize("q, n, name, d", list(compare_cases()))
def test_corpus_compare_questions(q, n, name, d):
    assert field_mention(q)[0] == name
    assert superlative_of(q) == d
    assert kind(q, n) == "compare"
    assert parse_threshold(q, "cm") is None


SPECIES_OPTIONS = [_species_label(k) for k in SPECIES]


@pytest.mark.parametrize("q", T.SPECIES_Q)
@pytest.mark.parametrize("start", range(0, 12, 3))
def test_corpus_species_questions(q, start):
    keys = (list(SPECIES) * 2)[start : start + 5]
    opts = [_species_label(k) for k in keys]
    assert option_classes(opts) == ("species", tuple(keys))
    assert kind(q, options=opts) == "mc_species"
    assert question_topic(q) == "species" and kind(q) == "mc_species"  # without options too


@pytest.mark.parametrize("q", T.SYSTEM_Q)
def test_corpus_system_questions(q):
    keys = ["fibrous", "heart", "tap", "adventitious", "plate"]
    opts = [T.SYSTEM_OPTIONS[k] for k in keys]
    assert option_classes(opts) == ("system", tuple(keys))
    assert option_classes(opts[:4]) == ("system", tuple(keys[:4]))
    assert kind(q, options=opts) == "mc_system_type"
    assert question_topic(q) == "system_type" and kind(q) == "mc_system_type"


@pytest.mark.parametrize("q", T.CONDITION_Q)
def test_corpus_condition_questions(q):
    keys = ["compaction", "control", "phosphorus_deficit", "drought", "nitrogen_deficit"]
    opts = [T.CONDITION_OPTIONS[k] for k in keys]
    assert option_classes(opts) == ("condition", tuple(keys))
    assert option_classes([T.CONCLUSIONS[k] for k in keys]) == ("condition", tuple(keys))
    assert kind(q, options=opts) == "mc_condition"
    assert question_topic(q) == "condition" and kind(q) == "mc_condition"


@pytest.mark.parametrize("q", T.INFERENCE_Q)
def test_corpus_inference_questions(q):
    assert question_topic(q) == "condition"
    assert kind(q) == "inference"


def test_corpus_questions_with_options_in_the_line():
    line = "Which species is this root system most likely from? A) Zea mays (maize) B) Pisum sativum (pea)"
    r = read_question(line)
    assert r["kind"] == "mc_species" and r["option_classes"] == ("species", ("zea_mays", "pisum_sativum"))
    line = "Which root system type is this? Options: (A) tap, (B) fibrous"
    assert read_question(line)["option_classes"] == ("system", ("tap", "fibrous"))


# =========================================================================== option classes


@pytest.mark.parametrize(
    "options, what, keys",
    [
        (["Zea mays", "maize", "Z. mays", "corn"], "species", ["zea_mays"] * 4),
        (["white lupin", "Lupinus", "L. albus", "lupine"], "species", ["lupinus_albus"] * 4),
        (
            ["Triticum aestivum (wheat)", "spring barley", "Hordeum", "prickle grass", "Crypsis aculeata"],
            "species",
            ["triticum_aestivum", "hordeum_vulgare", "hordeum_vulgare", "crypsis_aculeata", "crypsis_aculeata"],
        ),
        (
            ["soybean", "faba bean", "pea", "carrot", "sunflower"],
            "species",
            ["glycine_max", "vicia_faba", "pisum_sativum", "daucus_carota", "helianthus_annuus"],
        ),
        (["oilseed rape", "barrel medic", "rice"], "species", ["brassica_napus", "medicago_truncatula", None]),
        (["maize", "wheat", "rice"], "species", ["zea_mays", "triticum_aestivum", None]),
        (["fibrous root system", "tap root"], "system", ["fibrous", "tap"]),
        (["taproot", "fibrous", "heart root system", "plate"], "system", ["tap", "fibrous", "heart", "plate"]),
        (["monocot", "dicot"], "system", ["fibrous", "tap"]),
        (["A tap-rooted dicot", "adventitious roots"], "system", ["tap", "adventitious"]),
        (["drought", "water deficit", "water stress"], "condition", ["drought"] * 3),
        (["nitrogen", "N deficiency", "low N", "nitrogen deficiency"], "condition", ["nitrogen_deficit"] * 4),
        (["phosphorus", "P deficit", "phosphate starvation"], "condition", ["phosphorus_deficit"] * 3),
        (["compaction", "compacted soil", "mechanical impedance"], "condition", ["compaction"] * 3),
        (["control", "well watered", "no stress"], "condition", ["control"] * 3),
        (["drought", "control", "something else"], "condition", ["drought", "control", None]),
        (["True", "False"], "boolean", [True, False]),
        (["Yes", "No"], "boolean", [True, False]),
        (["yes, it is", "no"], "boolean", [True, False]),
        (["maize", "a tree"], None, [None, None]),
        (["red", "blue", "green"], None, [None, None, None]),
        (["drought"], None, [None]),
    ],
)
def test_option_classes(options, what, keys):
    assert option_classes(options) == (what, tuple(keys))


def test_option_classes_tie_goes_to_the_topic():
    opts = ["maize (fibrous)", "pea (tap)"]
    assert option_classes(opts)[0] == "species"
    assert option_classes(opts, "system_type") == ("system", ("fibrous", "tap"))
    assert kind("What type of root system is this?", options=opts) == "mc_system_type"


def test_unknown_options_are_mc_choice():
    assert kind("Which one? A) red B) blue") == "mc_choice"
    assert kind("Is the root count above 50? A) True B) False") == "mc_choice"


# =========================================================================== details


@pytest.mark.parametrize(
    "text, name",
    [
        ("How many roots does this plant have?", "root_count"),
        ("the number of roots", "root_count"),
        ("its root number", "root_count"),
        ("How deep is it?", "max_depth"),
        ("Is this root system deep?", "max_depth"),
        ("the depth", "max_depth"),
        ("the rooting depth", "max_depth"),
        ("how far down do they go", "max_depth"),
        ("the hierarchical depth", "depth"),
        ("the longest base-to-tip path", "depth"),
        ("the longest root", "longest_root_length"),
        ("the total length", "total_length"),
        ("how much root is there", "total_length"),
        ("the root length", "total_length"),
        ("how wide", "width"),
        ("the width", "width"),
        ("the lateral spread", "width"),
        ("the width-to-depth ratio", "spread_ratio"),
        ("the branching angle", "mean_branching_angle_deg"),
        ("the angle", "mean_branching_angle_deg"),
        ("the density", "root_density"),
        ("thick roots", "mean_radius"),
        ("the radius", "mean_radius"),
        ("the root diameter", "mean_radius"),
        ("the hull", "convex_hull_volume"),
        ("the volume", "convex_hull_volume"),
        ("the laterals", "count_order_2"),
        ("second-order roots", "count_order_2"),
        ("first-order roots", "count_order_1"),
        ("primary roots", "count_order_1"),
        ("seminal roots", "count_order_1"),
        ("crown roots", "count_order_1"),
        ("tortuous roots", "tortuosity"),
        ("curvy roots", "tortuosity"),
        ("an asymmetric system", "asymmetry"),
        ("in the topsoil", "length_share_upper"),
        ("the upper third", "length_share_upper"),
        ("branching in the topsoil", "branching_density_upper"),
        ("laterals in the lower third", "branching_density_lower"),
        ("the length share in laterals", "lateral_length_share"),
        ("the angle of first-order roots from vertical", "axial_angle_deg"),
        ("the fourth-order roots and higher", "count_order_4"),
        ("the diameter of the seminal roots", "mean_radius"),
        ("[[plant_2.max_depth]]", "max_depth"),
        ("[[depth]]", "depth"),
        ("count_order_3", "count_order_3"),
        ("What is the weather?", None),
    ],
)
def test_field_mention(text, name):
    assert field_mention(text)[0] == name


def test_field_mention_span_is_the_phrase():
    q = "Does this plant have more than 50 roots?"
    name, (a, b) = field_mention(q)
    assert name == "root_count" and q[a:b] == "roots"
    q = "Which plant has the fewest second-order roots?"
    name, (a, b) = field_mention(q)
    assert q[a:b] == "fewest second-order roots"


@pytest.mark.parametrize(
    "text, op",
    [
        ("more than 50", ">"),
        ("greater than", ">"),
        ("exceeds 3", ">"),
        ("above 2", ">"),
        ("at least 5", ">"),
        ("over 100 roots", ">"),
        ("deeper than 20 cm", ">"),
        ("> 3", ">"),
        ("no less than 4", ">"),
        ("less than 5", "<"),
        ("fewer than 5", "<"),
        ("below 3", "<"),
        ("under 5 cm", "<"),
        ("at most 7", "<"),
        ("shallower than 10 cm", "<"),
        ("< 3", "<"),
        ("no more than 50", "<"),
        ("does not exceed 4", "<"),
        ("falls short of 6", "<"),
        ("Is the branching density in the lower third higher than 2?", ">"),
        ("Is the fourth-order roots and higher below 3?", "<"),
        ("grown under drought", None),
        ("What is the root count?", None),
    ],
)
def test_comparison_of(text, op):
    assert comparison_of(text) == op


@pytest.mark.parametrize(
    "text, d",
    [
        ("the most roots", "max"),
        ("the largest", "max"),
        ("the deepest", "max"),
        ("longest", "max"),
        ("the widest", "max"),
        ("the thickest", "max"),
        ("highest", "max"),
        ("greatest", "max"),
        ("fewest", "min"),
        ("the least", "min"),
        ("the smallest", "min"),
        ("shallowest", "min"),
        ("shortest", "min"),
        ("narrowest", "min"),
        ("thinnest", "min"),
        ("lowest", "min"),
        ("Which plant has the smallest longest-root length?", "min"),
        ("Which plant has the shortest longest root?", "min"),
        ("Which plant has the longest roots?", "max"),
        ("Which plant is deeper?", "max"),
        ("Which one has fewer laterals?", "min"),
        ("Which plant has the largest maximum depth?", "max"),
        ("What is the longest root length of plant 1?", None),
        ("Is the root count at most 40?", None),
        ("Which species is it most likely?", None),
        ("Does it have more than 50 roots?", None),
    ],
)
def test_superlative_of(text, d):
    assert superlative_of(text) == d


@pytest.mark.parametrize(
    "q, units, value, name, op",
    [
        ("Is the root count above 50?", "cm", 50, "root_count", ">"),
        ("Does this plant have more than 50 roots?", "cm", 50, "root_count", ">"),
        ("Is it deeper than 20 cm?", "cm", 20, "max_depth", ">"),
        ("Is it deeper than 20 cm?", "mm", 200, "max_depth", ">"),
        ("Is the total root length below 1.2 m?", "cm", 120, "total_length", "<"),
        ("Is the total root length below 1.2 m?", "mm", 1200, "total_length", "<"),
        ("Is the maximum depth greater than 30?", "cm", 30, "max_depth", ">"),
        ("Is the maximum depth of plant 2 greater than 30 millimetres?", "cm", 3, "max_depth", ">"),
        ("Is the convex hull volume above 2 m^3?", "cm", 2e6, "convex_hull_volume", ">"),
        ("Is the root count of plant 1 below 1,200?", "cm", 1200, "root_count", "<"),
        ("Are there fewer than 10 laterals?", "cm", 10, "count_order_2", "<"),
        ("Is the branching density in the upper third above 2 per cm?", "mm", 0.2, "branching_density_upper", ">"),
    ],
)
def test_parse_threshold(q, units, value, name, op):
    t = parse_threshold(q, units)
    assert t["value"] == pytest.approx(value) and t["field"] == name and t["op"] == op
    assert t["kind"] == FIELD_BY_NAME[name].kind


@pytest.mark.parametrize(
    "q",
    [
        "What is the root count?",
        "Is the root count high?",
        "Which of the 3 plants shows the most roots?",
        "Is the width above average?",
    ],
)
def test_no_threshold(q):
    assert parse_threshold(q, "cm") is None


def test_corpus_kind_of_level_questions():
    assert corpus_kind("level", "Is this root system deep?") == "judgment"
    assert corpus_kind("level", "How does the root density compare with the reference?") == "value"
    assert corpus_kind("value", "What is the depth?") == "value"


# =========================================================================== free phrasings

#: (question, number of plants, expected): expected has the kind and what else must hold
#: (field, op, value in cm, superlative, topic, option classes)
FREE = [
    # ---- value
    ("How many roots does this plant have?", 1, dict(kind="value", field="root_count")),
    ("What is the rooting depth?", 1, dict(kind="value", field="max_depth")),
    ("How deep do the roots go?", 1, dict(kind="value", field="max_depth")),
    ("How far down do the roots reach?", 1, dict(kind="value", field="max_depth")),
    ("How wide is the root system?", 1, dict(kind="value", field="width")),
    ("What's the mean root diameter?", 1, dict(kind="value", field="mean_radius")),
    ("Tell me the total root length.", 1, dict(kind="value", field="total_length")),
    ("How much root did this plant grow?", 1, dict(kind="value", field="total_length")),
    ("How long is the longest root?", 1, dict(kind="value", field="longest_root_length")),
    ("What's the branching angle?", 1, dict(kind="value", field="mean_branching_angle_deg")),
    ("How thick are the roots?", 1, dict(kind="value", field="mean_radius")),
    ("How many lateral roots are there?", 1, dict(kind="value", field="count_order_2")),
    ("How many seminal roots does it have?", 1, dict(kind="value", field="count_order_1")),
    ("How tortuous are the roots?", 1, dict(kind="value", field="tortuosity")),
    ("How much of the root length is in the topsoil?", 1, dict(kind="value", field="length_share_upper")),
    ("What's the width-to-depth ratio?", 1, dict(kind="value", field="spread_ratio")),
    ("Give me the root density", 1, dict(kind="value", field="root_density")),
    ("What is the convex hull volume of plant 2?", 2, dict(kind="value", field="convex_hull_volume")),
    ("What is the root angle from the vertical?", 1, dict(kind="value", field="axial_angle_deg")),
    ("Number of first-order roots?", 1, dict(kind="value", field="count_order_1")),
    ("What is the hierarchical depth of plant 1?", 2, dict(kind="value", field="depth")),
    ("How many root tips were counted?", 1, dict(kind="value", field="root_count")),
    ("What's the tap root length?", 1, dict(kind="value", field="longest_root_length")),
    ("How many roots does plant 2 have?", 2, dict(kind="value", field="root_count")),
    # ---- judgment
    ("Is the root count above 50?", 1, dict(kind="judgment", field="root_count", op=">", value=50)),
    ("Does this plant have more than 50 roots?", 1, dict(kind="judgment", field="root_count", op=">", value=50)),
    ("Is it deeper than 20 cm?", 1, dict(kind="judgment", field="max_depth", op=">", value=20)),
    ("Is the total root length below 1.2 m?", 1, dict(kind="judgment", field="total_length", op="<", value=120)),
    ("Is the maximum depth greater than 30?", 1, dict(kind="judgment", field="max_depth", op=">", value=30)),
    ("Are there fewer than 10 laterals?", 1, dict(kind="judgment", field="count_order_2", op="<", value=10)),
    (
        "Is the mean root diameter larger than 0.5 mm?",
        1,
        dict(kind="judgment", field="mean_radius", op=">", value=0.05),
    ),
    ("Is the width under 15 cm?", 1, dict(kind="judgment", field="width", op="<", value=15)),
    (
        "Is the branching angle at least 45 degrees?",
        1,
        dict(kind="judgment", field="mean_branching_angle_deg", op=">", value=45),
    ),
    (
        "Is more than 30 % of the root length in the topsoil?",
        1,
        dict(kind="judgment", field="length_share_upper", op=">", value=30),
    ),
    ("Is the tortuosity above 1.2?", 1, dict(kind="judgment", field="tortuosity", op=">", value=1.2)),
    ("Does the hull volume exceed 500 cm^3?", 1, dict(kind="judgment", field="convex_hull_volume", op=">", value=500)),
    (
        "Is the longest root shorter than 25 cm?",
        1,
        dict(kind="judgment", field="longest_root_length", op="<", value=25),
    ),
    ("Is the root count at most 100?", 1, dict(kind="judgment", field="root_count", op="<", value=100)),
    ("Does it have at least 5 seminal roots?", 1, dict(kind="judgment", field="count_order_1", op=">", value=5)),
    ("Is the root system shallower than 15 cm?", 1, dict(kind="judgment", field="max_depth", op="<", value=15)),
    ("Does the root system reach deeper than 1 m?", 1, dict(kind="judgment", field="max_depth", op=">", value=100)),
    ("Is the asymmetry index over 0.3?", 1, dict(kind="judgment", field="asymmetry", op=">", value=0.3)),
    (
        "True or false: plant 2 has more than 100 roots.",
        2,
        dict(kind="judgment", field="root_count", op=">", value=100),
    ),
    ("Does plant 1 have no more than 40 laterals?", 2, dict(kind="judgment", field="count_order_2", op="<", value=40)),
    # ---- level (a field and an adjective, no number)
    ("Is this root system deep?", 1, dict(kind="level", field="max_depth")),
    ("Are the roots thick?", 1, dict(kind="level", field="mean_radius")),
    ("Does this plant have many roots?", 1, dict(kind="level", field="root_count")),
    ("Does it have many laterals?", 1, dict(kind="level", field="count_order_2")),
    ("Is the root count high?", 1, dict(kind="level", field="root_count")),
    ("Would you say the root count is large?", 1, dict(kind="level", field="root_count")),
    ("Is the rooting depth typical?", 1, dict(kind="level", field="max_depth")),
    ("Is this plant shallow-rooted?", 1, dict(kind="level", field="max_depth")),
    ("Is the root system wide?", 1, dict(kind="level", field="width")),
    ("Are the roots tortuous?", 1, dict(kind="level", field="tortuosity")),
    ("Is the root system asymmetric?", 1, dict(kind="level", field="asymmetry")),
    ("Is the total root length high or low?", 1, dict(kind="level", field="total_length")),
    ("How does the root density compare with the reference?", 2, dict(kind="level", field="root_density")),
    ("Is branching dense in the topsoil?", 1, dict(kind="level", field="branching_density_upper")),
    ("Is the width above average?", 1, dict(kind="level", field="width")),
    ("Are the branching angles wide?", 1, dict(kind="level", field="mean_branching_angle_deg")),
    ("Is plant 2 deep?", 2, dict(kind="level", field="max_depth")),
    ("True or false: the roots are thin.", 1, dict(kind="level", field="mean_radius")),
    # ---- compare (several plants)
    ("Which plant has the most roots?", 2, dict(kind="compare", field="root_count", sup="max")),
    ("Which plant is deeper?", 2, dict(kind="compare", field="max_depth", sup="max")),
    ("Compare these two plants' branching", 2, dict(kind="compare", field="branching_density_middle")),
    ("Which one has thicker roots?", 2, dict(kind="compare", field="mean_radius", sup="max")),
    ("Which root system is the shallowest?", 3, dict(kind="compare", field="max_depth", sup="min")),
    ("Does plant 1 have more roots than plant 2?", 2, dict(kind="compare", field="root_count", sup="max")),
    ("Is plant 2 deeper than plant 1?", 2, dict(kind="compare", field="max_depth", sup="max")),
    ("Which of the plants has the fewest laterals?", 3, dict(kind="compare", field="count_order_2", sup="min")),
    ("Rank the plants by total root length.", 3, dict(kind="compare", field="total_length")),
    ("Which plant has the longest roots?", 2, dict(kind="compare", field="longest_root_length", sup="max")),
    ("Which one has the smallest hull volume?", 2, dict(kind="compare", field="convex_hull_volume", sup="min")),
    ("Which plant's roots are the most tortuous?", 2, dict(kind="compare", field="tortuosity", sup="max")),
    ("Which plant has the least total root length?", 2, dict(kind="compare", field="total_length", sup="min")),
    ("What's the difference in rooting depth between the two plants?", 2, dict(kind="compare", field="max_depth")),
    ("Who has the highest root density?", 3, dict(kind="compare", field="root_density", sup="max")),
    ("Which plant has more than 50 roots?", 2, dict(kind="compare", field="root_count")),
    ("Which plant spreads wider?", 2, dict(kind="compare", field="width", sup="max")),
    (
        "Are the roots of both plants equally thick, or is one thicker?",
        2,
        dict(kind="compare", field="mean_radius", sup="max"),
    ),
    # a class topic, but the question asks which plant
    ("Which of the two plants would cope better with drought, and why?", 2, dict(kind="compare")),
    ("Which plant was drought-stressed?", 2, dict(kind="compare")),
    ("Which plant is tap-rooted?", 2, dict(kind="compare")),
    ("Was plant 1 drought-stressed?", 2, dict(kind="inference")),
    # ---- species
    ("What species could this be?", 1, dict(kind="mc_species", topic="species")),
    ("Which species is this?", 1, dict(kind="mc_species", topic="species")),
    ("What plant is this?", 1, dict(kind="mc_species", topic="species")),
    ("Identify the species.", 1, dict(kind="mc_species", topic="species")),
    ("Is this maize or wheat?", 1, dict(kind="mc_species", topic="species")),
    ("Could this be a lupin?", 1, dict(kind="mc_species", topic="species")),
    ("Which crop does this root system belong to?", 1, dict(kind="mc_species", topic="species")),
    ("Is it Zea mays?", 1, dict(kind="mc_species", topic="species")),
    ("Guess the species from the roots", 1, dict(kind="mc_species", topic="species")),
    ("Which genus is it?", 1, dict(kind="mc_species", topic="species")),
    ("Is this soybean?", 1, dict(kind="mc_species", topic="species")),
    ("Tell me which plant species this is", 1, dict(kind="mc_species", topic="species")),
    ("which species is this, and was it drought-stressed?", 1, dict(kind="mc_species", topic="species")),
    ("Is it a sunflower or a pea?", 1, dict(kind="mc_species", topic="species")),
    ("Could it be Z. mays?", 1, dict(kind="mc_species", topic="species")),
    (
        "Which species? A) maize B) wheat C) rice",
        1,
        dict(kind="mc_species", classes=("species", ("zea_mays", "triticum_aestivum", None))),
    ),
    (
        "What is it? A) Zea mays B) Vicia faba C) Glycine max",
        1,
        dict(kind="mc_species", classes=("species", ("zea_mays", "vicia_faba", "glycine_max"))),
    ),
    # ---- system type
    ("Is it a monocot or a dicot?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Is this a tap root or a fibrous root system?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("What kind of root system is this?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Does it have a taproot?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Is the root system fibrous?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Tap or fibrous?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("What type of root system does this plant have?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Classify the root system type.", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Is this plant tap-rooted?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Is it a dicot?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("What's the root architecture type?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Monocot?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Does this look like a tap root system?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Which root system type is this?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Is it fibrous-rooted like a grass?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Which system? A) fibrous B) tap root", 1, dict(kind="mc_system_type", classes=("system", ("fibrous", "tap")))),
    ("Is it A) a monocot or B) a dicot?", 1, dict(kind="mc_system_type", classes=("system", ("fibrous", "tap")))),
    # ---- condition (a choice of growth condition)
    ("Which growth condition was this plant grown under?", 1, dict(kind="mc_condition", topic="condition")),
    ("What treatment did it get?", 1, dict(kind="mc_condition", topic="condition")),
    ("Which stress did this plant experience?", 1, dict(kind="mc_condition", topic="condition")),
    ("Under what conditions was it grown?", 1, dict(kind="mc_condition", topic="condition")),
    ("What was the treatment?", 1, dict(kind="mc_condition", topic="condition")),
    ("Identify the growth condition.", 1, dict(kind="mc_condition", topic="condition")),
    ("Which environment did this plant grow in?", 1, dict(kind="mc_condition", topic="condition")),
    ("Which nutrient was lacking?", 1, dict(kind="mc_condition", topic="condition")),
    ("What growing conditions produced these roots?", 1, dict(kind="mc_condition", topic="condition")),
    ("Was it drought-stressed?", 1, dict(kind=("mc_condition", "inference"), topic="condition")),
    ("Was it grown under nitrogen deficiency?", 1, dict(kind=("mc_condition", "inference"), topic="condition")),
    ("Is this a control plant?", 1, dict(kind=("mc_condition", "inference"), topic="condition")),
    ("Was the soil compacted?", 1, dict(kind=("mc_condition", "inference"), topic="condition")),
    ("Did it suffer from phosphorus deficiency?", 1, dict(kind=("mc_condition", "inference"), topic="condition")),
    ("Was it well watered?", 1, dict(kind=("mc_condition", "inference"), topic="condition")),
    (
        "Which condition? A) drought B) N deficiency C) compacted soil D) well watered",
        1,
        dict(kind="mc_condition", classes=("condition", ("drought", "nitrogen_deficit", "compaction", "control"))),
    ),
    (
        "Treatment: A) control B) P deficit C) water deficit",
        1,
        dict(kind="mc_condition", classes=("condition", ("control", "phosphorus_deficit", "drought"))),
    ),
    # ---- inference (open questions about the environment)
    ("What does this root system tell us about soil moisture?", 1, dict(kind="inference", topic="condition")),
    ("What can the roots tell us about nutrient availability?", 1, dict(kind="inference", topic="condition")),
    ("Infer the growing environment.", 1, dict(kind="inference", topic="condition")),
    ("Does the morphology suggest drought?", 1, dict(kind="inference", topic="condition")),
    ("What environmental stress does this suggest?", 1, dict(kind="inference", topic="condition")),
    ("Do these roots show signs of nutrient stress?", 1, dict(kind="inference", topic="condition")),
    ("What does the architecture suggest about the soil?", 1, dict(kind="inference", topic="condition")),
    ("Is there evidence of soil compaction?", 1, dict(kind="inference", topic="condition")),
    ("Why would the roots be so deep, what stress explains that?", 1, dict(kind="inference", topic="condition")),
    ("Interpret the root system: was water limiting?", 1, dict(kind="inference", topic="condition")),
    ("Was this plant stressed?", 1, dict(kind="inference", topic="condition")),
    ("What do the roots indicate about the growing conditions?", 1, dict(kind="inference", topic="condition")),
    ("Explain what the morphology says about the environment.", 1, dict(kind="inference", topic="condition")),
    ("Is there any sign of water stress?", 1, dict(kind="inference", topic="condition")),
    (
        "Was the plant under some kind of stress, and which?",
        1,
        dict(kind=("inference", "mc_condition"), topic="condition"),
    ),
    ("Does the high root count suggest anything about the soil?", 1, dict(kind="inference", topic="condition")),
    # ---- double questions: the first topic
    ("Was it drought-stressed, and which species is it?", 1, dict(kind="inference", topic="condition")),
    ("What species is it and what type of root system does it have?", 1, dict(kind="mc_species", topic="species")),
]

#: two more batches, each written in one go before its routes were looked at (the first
#: routed 57/68 and the second 44/49 before the phrases they showed missing were added)
FREE_BLIND = [
    ("What's the depth of this root system?", 1, dict(kind="value", field="max_depth")),
    ("How big is this root system?", 1, dict(kind="value", field="total_length")),
    ("Roughly how many roots are there?", 1, dict(kind="value", field="root_count")),
    ("What is the length of the main root?", 1, dict(kind="value", field="longest_root_length")),
    ("Could you tell me how long all the roots are together?", 1, dict(kind="value", field="total_length")),
    ("How much volume does the root system occupy?", 1, dict(kind="value", field="convex_hull_volume")),
    ("What's the average root thickness?", 1, dict(kind="value", field="mean_radius")),
    ("Root count?", 1, dict(kind="value", field="root_count")),
    ("depth?", 1, dict(kind="value", field="max_depth")),
    ("Is the plant rooting deeply?", 1, dict(kind="level", field="max_depth")),
    ("Are there lots of laterals?", 1, dict(kind="level", field="count_order_2")),
    ("Do the laterals branch at wide angles?", 1, dict(kind="level", field="mean_branching_angle_deg")),
    ("Is the system more spread out than deep?", 1, dict(kind="level", field="spread_ratio")),
    ("Is the primary root long?", 1, dict(kind="level", field="longest_root_length")),
    ("Is root growth concentrated near the surface?", 1, dict(kind="level", field="length_share_upper")),
    ("Are most roots in the upper soil?", 1, dict(kind="level", field="length_share_upper")),
    ("Does it root below 40 cm?", 1, dict(kind="judgment", field="max_depth", op=">", value=40)),
    ("Does the root system extend beyond 40 cm depth?", 1, dict(kind="judgment", field="max_depth", op=">", value=40)),
    ("Is the average radius smaller than 0.3 mm?", 1, dict(kind="judgment", field="mean_radius", op="<", value=0.03)),
    ("Are there over 200 root tips?", 1, dict(kind="judgment", field="root_count", op=">", value=200)),
    ("Is the number of laterals greater than 80?", 1, dict(kind="judgment", field="count_order_2", op=">", value=80)),
    ("Does the longest root exceed 30 cm?", 1, dict(kind="judgment", field="longest_root_length", op=">", value=30)),
    ("Is the width more than 20 cm?", 1, dict(kind="judgment", field="width", op=">", value=20)),
    (
        "Does the plant have fewer than 5 seminal roots?",
        1,
        dict(kind="judgment", field="count_order_1", op="<", value=5),
    ),
    ("Which of the two is deeper rooted?", 2, dict(kind="compare", field="max_depth", sup="max")),
    (
        "Which one branches more?",
        2,
        dict(kind="compare", field=("count_order_2", "branching_density_middle"), sup="max"),
    ),
    ("Which plant invested more in laterals?", 2, dict(kind="compare", field="count_order_2", sup="max")),
    ("Which has the bigger root system?", 2, dict(kind="compare", field="total_length", sup="max")),
    ("Which plant is shallowest?", 3, dict(kind="compare", field="max_depth", sup="min")),
    ("Compare rooting depth.", 2, dict(kind="compare", field="max_depth")),
    ("How do the plants differ in root count?", 2, dict(kind="compare", field="root_count")),
    ("Which plant has thinner roots?", 2, dict(kind="compare", field="mean_radius", sup="min")),
    ("Which root system is more tortuous?", 2, dict(kind="compare", field="tortuosity", sup="max")),
    ("Is plant 1 wider than plant 2?", 2, dict(kind="compare", field="width", sup="max")),
    ("What species is this likely to be?", 1, dict(kind="mc_species", topic="species")),
    ("Any idea what crop this is?", 1, dict(kind="mc_species", topic="species")),
    ("Is this a cereal or a legume?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Is it wheat?", 1, dict(kind="mc_species", topic="species")),
    ("Which of maize, wheat or barley is it?", 1, dict(kind="mc_species", topic="species")),
    ("Could this be carrot?", 1, dict(kind="mc_species", topic="species")),
    ("Name the species.", 1, dict(kind="mc_species", topic="species")),
    ("Is this a dicot root system?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Does this plant have a fibrous root system?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Tap root or fibrous roots?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Is the root architecture fibrous or tap?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("What root system type does it have?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Was water limited?", 1, dict(kind=("inference", "mc_condition"), topic="condition")),
    ("Was this plant grown in dry soil?", 1, dict(kind=("inference", "mc_condition"), topic="condition")),
    ("Was the plant nutrient starved?", 1, dict(kind=("inference", "mc_condition"), topic="condition")),
    ("Which condition best fits?", 1, dict(kind="mc_condition", topic="condition")),
    ("What was this plant exposed to?", 1, dict(kind="mc_condition", topic="condition")),
    ("Was there nitrogen deficiency?", 1, dict(kind=("inference", "mc_condition"), topic="condition")),
    ("Is this plant under phosphorus stress?", 1, dict(kind=("inference", "mc_condition"), topic="condition")),
    ("What does the root system say about the growing conditions?", 1, dict(kind="inference", topic="condition")),
    ("Could the soil have been compacted?", 1, dict(kind=("inference", "mc_condition"), topic="condition")),
    ("What stress might explain these roots?", 1, dict(kind=("mc_condition", "inference"), topic="condition")),
    ("How was this plant grown?", 1, dict(kind=("mc_condition", "inference"), topic="condition")),
    ("Is the root system deep for its species?", 1, dict(kind="level", field="max_depth")),
    ("Is the root density unusually low?", 1, dict(kind="level", field="root_density")),
    ("Are the roots straight?", 1, dict(kind="level", field="tortuosity")),
    ("Is the system symmetric?", 1, dict(kind="level", field="asymmetry")),
    ("What's the root length density?", 1, dict(kind="value", field="root_density")),
    ("How steep are the axial roots?", 1, dict(kind="value", field="axial_angle_deg")),
    ("What's the tortuosity index?", 1, dict(kind="value", field="tortuosity")),
    ("How much of the length is in laterals?", 1, dict(kind="value", field="lateral_length_share")),
    ("How many branches are there?", 1, dict(kind="value", field="count_order_2")),
    ("How dense is the branching in the lower third?", 1, dict(kind="value", field="branching_density_lower")),
    ("What is the spread?", 1, dict(kind="value", field="width")),
    # ---- the second blind batch
    ("What is the total length of roots in this sample?", 1, dict(kind="value", field="total_length")),
    ("How deep is the deepest root?", 1, dict(kind="value", field="max_depth")),
    ("How many nodal roots has the maize plant produced?", 1, dict(kind="value", field="count_order_1")),
    ("What's the average diameter of the roots?", 1, dict(kind="value", field="mean_radius")),
    ("Can you give me the width of the root system?", 1, dict(kind="value", field="width")),
    ("How much soil volume do the roots explore?", 1, dict(kind="value", field="convex_hull_volume")),
    ("What is the proportion of root length in the bottom third?", 1, dict(kind="value", field="length_share_lower")),
    ("How curved are the roots?", 1, dict(kind="value", field="tortuosity")),
    (
        "What is the angle between laterals and their parent root?",
        1,
        dict(kind="value", field="mean_branching_angle_deg"),
    ),
    ("How many second order laterals are there?", 1, dict(kind="value", field=("count_order_2", "count_order_3"))),
    ("Is the root system deeper than 50 cm?", 1, dict(kind="judgment", field="max_depth", op=">", value=50)),
    ("Is the root count less than 30?", 1, dict(kind="judgment", field="root_count", op="<", value=30)),
    ("Are the laterals longer than 5 cm on average?", 1, dict(kind="judgment", field=None)),
    (
        "Does the root system span more than 30 cm horizontally?",
        1,
        dict(kind="judgment", field="width", op=">", value=30),
    ),
    (
        "Is the share of length in the topsoil above 50 %?",
        1,
        dict(kind="judgment", field="length_share_upper", op=">", value=50),
    ),
    (
        "Is the mean branching angle below 60 deg?",
        1,
        dict(kind="judgment", field="mean_branching_angle_deg", op="<", value=60),
    ),
    ("Is the radius above 0.2 mm?", 1, dict(kind="judgment", field="mean_radius", op=">", value=0.02)),
    ("Does it have over 300 roots?", 1, dict(kind="judgment", field="root_count", op=">", value=300)),
    ("Are the roots dense?", 1, dict(kind="level", field="root_density")),
    ("Is the root system narrow?", 1, dict(kind="level", field="width")),
    ("Is the branching sparse?", 1, dict(kind="level", field="branching_density_middle")),
    ("Is the root system shallow for a maize plant?", 1, dict(kind="level", field="max_depth")),
    ("Do the axial roots grow steeply?", 1, dict(kind="level", field="axial_angle_deg")),
    ("Are the roots fine?", 1, dict(kind="level", field="mean_radius")),
    ("Is the hull volume large?", 1, dict(kind="level", field="convex_hull_volume")),
    ("Which plant roots deepest?", 2, dict(kind="compare", field="max_depth", sup="max")),
    ("Which plant has the thickest roots?", 3, dict(kind="compare", field="mean_radius", sup="max")),
    ("Which of these root systems is widest?", 3, dict(kind="compare", field="width", sup="max")),
    ("Plant 1 or plant 2: which has more roots?", 2, dict(kind="compare", field="root_count", sup="max")),
    ("Which plant has the largest total root length?", 2, dict(kind="compare", field="total_length", sup="max")),
    (
        "Is the root system of plant 1 larger than that of plant 2?",
        2,
        dict(kind="compare", field="total_length", sup="max"),
    ),
    (
        "Which is more branched, plant 1 or plant 2?",
        2,
        dict(kind="compare", field="branching_density_middle", sup="max"),
    ),
    ("Compare the root counts of the plants.", 3, dict(kind="compare", field="root_count")),
    ("Which species is this plant?", 1, dict(kind="mc_species", topic="species")),
    ("What crop produced these roots?", 1, dict(kind="mc_species", topic="species")),
    ("Is this barley or wheat?", 1, dict(kind="mc_species", topic="species")),
    ("Is it a legume?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Does this look like a monocot?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Tap-rooted or fibrous-rooted?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Which root system type best describes it?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("What kind of roots does this plant have, tap or fibrous?", 1, dict(kind="mc_system_type", topic="system_type")),
    ("Was it grown under drought?", 1, dict(kind=("inference", "mc_condition"), topic="condition")),
    ("Which stress treatment was applied?", 1, dict(kind="mc_condition", topic="condition")),
    ("Is the soil compacted?", 1, dict(kind=("inference", "mc_condition"), topic="condition")),
    ("Was phosphorus limiting?", 1, dict(kind=("inference", "mc_condition"), topic="condition")),
    ("Do the roots point to nitrogen deficiency?", 1, dict(kind="inference", topic="condition")),
    ("What does the root architecture reveal about soil conditions?", 1, dict(kind="inference", topic="condition")),
    ("Given these roots, was the plant stressed at all?", 1, dict(kind="inference", topic="condition")),
    ("What can we conclude about the growth environment?", 1, dict(kind="inference", topic="condition")),
]
FREE += FREE_BLIND

#: free phrasings accepted to route wrong, with why (each asserted to still miss)
MISSES = {
    "Are the laterals longer than 5 cm on average?": "no field measures the laterals' mean length; 'laterals' "
    "routes to count_order_2, so the threshold is read as a count of 5 (a read on the wrong field)",
    "Is the root system of plant 1 larger than that of plant 2?": "'larger' names no measure (size is total_length "
    "only in 'larger root system'); the kind and direction are right, the field is None",
}


def routes(q, n, exp):
    """Return the first thing that differs from ``exp`` (None: the question routes right)."""
    r = read_question(q, n, "cm")
    kinds = exp["kind"] if isinstance(exp["kind"], tuple) else (exp["kind"],)
    if r["kind"] not in kinds:
        return f"kind {r['kind']}"
    if "field" in exp and r["field"] not in (exp["field"] if isinstance(exp["field"], tuple) else (exp["field"],)):
        return f"field {r['field']}"
    if "op" in exp and (r["threshold"] or {}).get("op") != exp["op"]:
        return f"threshold {r['threshold']}"
    if "value" in exp and (r["threshold"] is None or r["threshold"]["value"] != pytest.approx(exp["value"])):
        return f"threshold {r['threshold']}"
    if "sup" in exp and r["superlative"] != exp["sup"]:
        return f"superlative {r['superlative']}"
    if "topic" in exp and r["topic"] != exp["topic"]:
        return f"topic {r['topic']}"
    if "classes" in exp and r["option_classes"] != exp["classes"]:
        return f"classes {r['option_classes']}"
    return None


def test_free_phrasings_have_enough_of_each_kind():
    per = {}
    for _, _, exp in FREE:
        for k in (exp["kind"] if isinstance(exp["kind"], tuple) else (exp["kind"],))[:1]:
            per[k] = per.get(k, 0) + 1
    for k in ("value", "judgment", "level", "compare", "mc_species", "mc_system_type", "inference"):
        assert per.get(k, 0) >= 15, (k, per)
    assert per.get("mc_condition", 0) + sum(1 for _, _, e in FREE if e.get("topic") == "condition") >= 15


@pytest.mark.parametrize("q, n, exp", [pytest.param(*c, id=c[0][:60]) for c in FREE if c[0] not in MISSES])
def test_free_phrasing(q, n, exp):
    assert routes(q, n, exp) is None


def test_free_phrasings_route_right():
    wrong = {q: routes(q, n, exp) for q, n, exp in FREE}
    wrong = {q: why for q, why in wrong.items() if why}
    share = 1 - len(wrong) / len(FREE)
    print(f"free phrasings: {len(FREE) - len(wrong)}/{len(FREE)} route right ({share:.1%})")
    assert set(wrong) == set(MISSES), wrong
    assert share >= 0.9


def test_one_plant_compare_question_is_a_value():
    assert kind("Which plant has the most roots?", 1) == "value"
