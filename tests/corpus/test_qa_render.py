"""Field references render to measured values with units; numbers are formatted sensibly."""

from rootscope.corpus.render import REF_RE, format_value, render


def test_format_value_counts_integers_lengths_three_digits_units():
    assert format_value("root_count", 312.0, "cm") == "312"
    assert format_value("total_length", 23.4321, "cm") == "23.4 cm"
    assert format_value("total_length", 312.4, "cm") == "312 cm"
    assert format_value("mean_radius", 0.05551, "cm") == "0.0555 cm"
    assert format_value("max_depth", 42.0, "cm") == "42 cm"
    assert format_value("mean_branching_angle_deg", 54.23, "cm") == "54.2 deg"
    assert (
        format_value("root_density", 0.01525, "cm") == "0.0152 cm^-2"
        or format_value("root_density", 0.01525, "cm") == "0.0153 cm^-2"
    )
    assert format_value("convex_hull_volume", 1512.3, "cm") == "1512 cm^3"
    assert format_value("length_share_upper", 48.4, "cm") == "48 %"
    assert format_value("spread_ratio", 0.4404, "cm") == "0.44"
    assert format_value("branching_density_upper", 0.2036, "mm") == "0.204 per mm"
    assert format_value("total_length", None, "cm") == "n/a"


def _item(n_plants=1, threshold=None):
    plants = [
        {
            "index": k + 1,
            "fields": {
                "root_count": {"value": 10.0 * (k + 1), "level": "high"},
                "total_length": {"value": 23.45, "level": "low"},
            },
        }
        for k in range(n_plants)
    ]
    return {"units": "cm", "plants": plants, "threshold": threshold}


def test_render_single_plant_references():
    text = "Evidence: root count [[root_count]] (high), total [[total_length]] (low). Answer: [[root_count]]"
    assert render(text, _item()) == "Evidence: root count 10 (high), total 23.4 cm (low). Answer: 10"


def test_render_plant_k_references_and_threshold():
    item = _item(3, threshold={"value": 15.0, "kind": "count", "field": "root_count", "op": ">"})
    item["plants"] = item["plants"]
    assert render("[[plant_2.root_count]] > [[plant_1.root_count]]", item) == "20 > 10"
    assert render("[[threshold]]", item) == "15"


def test_unresolvable_reference_stays_visible():
    assert (
        render("[[root_cuont]] [[plant_4.root_count]] [[root_count]]", _item(2))
        == "[[?root_cuont]] [[?plant_4.root_count]] [[?root_count]]"
    )


def test_reference_syntax_is_regular():
    assert [m.group(0) for m in REF_RE.finditer("a [[root_count]] b [[plant_12.count_order_2]] [[x y]]")] == [
        "[[root_count]]",
        "[[plant_12.count_order_2]]",
    ]
