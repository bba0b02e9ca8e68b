"""Evidence levels come from quantiles of a reference population; the prompt says which."""

from rootscope.corpus.evidence import (
    LEVELS,
    Reference,
    build_references,
    evidence_block,
    evidence_text,
    traits_values,
)
from rootscope.corpus.fields import FIELD_NAMES


def _rows(values, name="root_count"):
    return [{f: (float(v) if f == name else 1.0) for f in FIELD_NAMES} for v in values]


def test_levels_follow_the_10_30_70_90_percent_cuts():
    ref = Reference.from_values("all", "all", _rows(range(100)))
    assert ref.level("root_count", 5) == "very low"
    assert ref.level("root_count", 20) == "low"
    assert ref.level("root_count", 50) == "typical"
    assert ref.level("root_count", 80) == "high"
    assert ref.level("root_count", 95) == "very high"
    assert ref.level("root_count", None) is None


def test_ties_are_typical_not_extreme():
    ref = Reference.from_values("all", "all", _rows([1] * 30))
    assert ref.level("root_count", 1) == "typical"
    assert ref.level("root_count", 2) == "very high"


def test_species_reference_needs_enough_plants_else_global():
    vals = {f"p{i}": _rows([i])[0] for i in range(20)}
    species = {f"p{i}": ("big" if i < 14 else "rare") for i in range(20)}
    refs = build_references(vals, species, {"big": "Big sp.", "rare": "Rare sp."}, min_species=8)
    assert set(refs.species) == {"big"}
    assert refs.for_species("big").n == 14
    assert refs.for_species("rare") is refs.global_ref
    assert refs.for_species(None) is refs.global_ref


def test_count_per_order_folds_high_orders_into_the_last_field():
    v = traits_values({"root_count": 10, "total_length": 5.0, "count_per_order": {"1": 1, "2": 5, "4": 3, "5": 1}})
    assert (v["count_order_1"], v["count_order_2"], v["count_order_3"], v["count_order_4"]) == (1, 5, 0, 4)


def test_evidence_text_names_the_reference_and_every_field():
    ref = Reference.from_values("all", "all reference plants (100)", _rows(range(100)))
    block = evidence_block({f: 50.0 for f in FIELD_NAMES}, ref)
    text = evidence_text(
        {"index": 2, "species_label": None, "reference_label": ref.label, "fields": block}, "cm", multi=True
    )
    assert "Levels against all reference plants (100)" in text and "Species: not given" in text
    for f in FIELD_NAMES:
        assert f"plant_2.{f} = " in text
    assert all(lv in LEVELS for lv in [e["level"] for e in block.values()])
