"""Field values convert between length units by their kind's power, through Units."""

import pytest

from rootscope.corpus.fields import (
    FIELD_BY_NAME,
    FIELDS,
    LENGTH_POWER,
    in_units,
    unit_factor,
)

METRES = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


@pytest.mark.parametrize("kind", sorted({f.kind for f in FIELDS}))
def test_unit_factor_scales_by_the_kinds_power_between_known_units(kind):
    for a, ma in METRES.items():
        for b, mb in METRES.items():
            want = (ma / mb) ** LENGTH_POWER[kind] if kind in LENGTH_POWER else 1.0
            assert unit_factor(kind, a, b) == want


def test_unit_factor_is_one_when_a_unit_is_unknown():
    for units, to in (
        ("unknown", "cm"),
        ("cm", "unknown"),
        (None, "cm"),
        ("cm", None),
        ("", "mm"),
        ("pixels", "cm"),
        ("cm", "inch"),
    ):
        assert unit_factor("volume", units, to) == 1.0


def test_in_units_converts_known_fields_and_keeps_the_rest():
    values = {
        "total_length": 10.0,
        "convex_hull_volume": 2.0,
        "root_count": 5.0,
        "mean_radius": None,
        "not_a_field": 7.0,
    }
    out = in_units(values, "mm", "cm")
    assert out["total_length"] == pytest.approx(1.0)
    assert out["convex_hull_volume"] == pytest.approx(2e-3)
    assert out["root_count"] == 5.0 and out["mean_radius"] is None and out["not_a_field"] == 7.0
    assert FIELD_BY_NAME["root_density"].kind == "density"
    assert in_units({"root_density": 1.0}, "mm", "cm")["root_density"] == pytest.approx(100.0)
