"""RSML: our files roundtrip exactly; SmartRoot, RootSystemTracker and CPlantBox dialects read."""

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest

from rootscope.errors import RootscopeError
from rootscope.io import read_rsml, read_rsml_plants, write_rsml
from rootscope.skeleton.traits import compute_traits


def _rsml(tmp_path, body, meta="<unit>cm</unit><resolution>1</resolution>", name="t.rsml"):
    p = tmp_path / name
    p.write_text(
        f"<?xml version='1.0' encoding='UTF-8'?>\n<rsml><metadata><version>1</version>{meta}"
        f"</metadata><scene>{body}</scene></rsml>"
    )
    return p


def _traits_equal(a, b):
    da, db = a.to_dict(), b.to_dict()
    assert da.keys() == db.keys()
    for k in da:
        if isinstance(da[k], float) and math.isnan(da[k]):
            assert math.isnan(db[k]), k
        else:
            assert da[k] == db[k], k


# --------------------------------------------------------------------------- roundtrip


def test_roundtrip_restores_points_radii_parent_parent_node_and_order(tmp_path, make_tree):
    tree = make_tree()
    back = read_rsml(write_rsml(tree, tmp_path / "t.rsml"))
    assert len(back) == len(tree)
    for a, b in zip(tree.roots, back.roots, strict=True):
        assert (b.id, b.parent, b.parent_node, b.order) == (a.id, a.parent, a.parent_node, a.order)
        np.testing.assert_array_equal(b.points, a.points)
        np.testing.assert_array_equal(b.radii, a.radii)


def test_roundtrip_gives_equal_traits(tmp_path, make_tree):
    tree = make_tree()
    _traits_equal(compute_traits(read_rsml(write_rsml(tree, tmp_path / "t.rsml"))), compute_traits(tree))


def test_roundtrip_keeps_units_and_a_non_default_up(tmp_path, make_tree):
    tree = make_tree(units="cm", up=(0.0, 0.0, -1.0))
    back = read_rsml(write_rsml(tree, tmp_path / "t.rsml"))
    assert back.units == "cm"
    np.testing.assert_array_equal(back.up, [0.0, 0.0, -1.0])
    _traits_equal(compute_traits(back), compute_traits(tree))


def test_roundtrip_of_unknown_units_gives_unknown(tmp_path, make_tree):
    assert read_rsml(write_rsml(make_tree(units="unknown"), tmp_path / "t.rsml")).units == "unknown"


def test_written_file_is_rsml_1_with_metadata_and_nested_laterals(tmp_path, make_tree):
    p = write_rsml(make_tree(), tmp_path / "t.rsml", plant_label="maize", extra_metadata={"user": "me"})
    root = ET.parse(p).getroot()
    assert root.tag == "rsml"
    meta = root.find("metadata")
    assert meta.findtext("version") == "1" and meta.findtext("unit") == "mm"
    assert meta.findtext("resolution") == "1" and meta.findtext("software") == "rootscope"
    assert meta.findtext("last-modified") and meta.findtext("user") == "me"
    assert "diameter" in [d.findtext("label") for d in meta.iter("property-definition")]
    plant = root.find("scene/plant")
    assert plant.get("label") == "maize"
    primary = plant.find("root")
    lat = primary.find("root[@id='1']")
    assert lat.find("properties/parent-node").get("value") == "3"
    assert lat.find("root[@id='3']") is not None  # second-order lateral inside its parent
    samples = [float(s.get("value")) for s in primary.find("functions/function[@name='diameter']")]
    assert samples[0] == 1.0  # diameter = 2 x radius 0.5


def _elementtree_rsml(tree, plant_label, extra):
    """The writer as it was, one ElementTree element per point: the bytes to match."""
    from rootscope.io.rsml import _add_metadata, _num

    rsml = ET.Element("rsml")
    meta = ET.SubElement(rsml, "metadata")
    for tag, text in (("version", "1"), ("unit", tree.units), ("resolution", "1"), ("last-modified", "T")):
        ET.SubElement(meta, tag).text = text
    ET.SubElement(meta, "software").text = "rootscope"
    ET.SubElement(meta, "up").text = " ".join(_num(v) for v in tree.up)
    _add_metadata(meta, extra)
    defs = ET.SubElement(meta, "property-definitions")
    for label, typ, unit in (("diameter", "float", tree.units), ("parent-node", "integer", "none")):
        d = ET.SubElement(defs, "property-definition")
        for tag, text in (("label", label), ("type", typ), ("unit", unit)):
            ET.SubElement(d, tag).text = text
    plant = ET.SubElement(ET.SubElement(rsml, "scene"), "plant", {"id": "1", "label": plant_label})
    ids = {r.id for r in tree.roots}

    def add(parent_el, r):
        el = ET.SubElement(parent_el, "root", {"id": str(r.id), "label": r.label or f"root_{r.id}"})
        if r.parent in ids:
            ET.SubElement(ET.SubElement(el, "properties"), "parent-node", {"value": str(int(r.parent_node))})
        poly = ET.SubElement(ET.SubElement(el, "geometry"), "polyline")
        for p in r.points:
            ET.SubElement(poly, "point", {"x": _num(p[0]), "y": _num(p[1]), "z": _num(p[2])})
        fn = ET.SubElement(ET.SubElement(el, "functions"), "function", {"name": "diameter", "domain": "polyline"})
        for rad in r.radii:
            ET.SubElement(fn, "sample", {"value": _num(2.0 * rad)})
        for child in sorted((c for c in tree.roots if c.parent == r.id), key=lambda c: c.id):
            add(el, child)

    for r in sorted((r for r in tree.roots if r.parent not in ids), key=lambda c: c.id):
        add(plant, r)
    ET.indent(rsml, space="  ")
    return ET.tostring(rsml, encoding="UTF-8", xml_declaration=True) + b"\n"


@pytest.mark.parametrize("n_roots", [None, 0])
def test_written_bytes_are_what_elementtree_writes(tmp_path, make_tree, n_roots):
    tree = make_tree()
    tree.roots = tree.roots[:n_roots]
    tree.roots[1:2] = [replace(r, label='lat "1" <&>\tx') for r in tree.roots[1:2]]
    extra = {"source": "a<b>&'c\"", "nested": {"list": [1, 2.5]}, "empty": None}
    p = write_rsml(tree, tmp_path / "t.rsml", plant_label='p&"<>\n', extra_metadata=extra)
    written = re.sub(rb"<last-modified>[^<]*<", b"<last-modified>T<", p.read_bytes())
    assert written == _elementtree_rsml(tree, 'p&"<>\n', extra)


def test_extra_metadata_with_an_invalid_name_is_refused(tmp_path, make_tree):
    with pytest.raises(ValueError, match="not a valid XML element name"):
        write_rsml(make_tree(), tmp_path / "t.rsml", extra_metadata={"bad name": 1})


# --------------------------------------------------------------------------- SmartRoot (2D)

SMARTROOT = """
<plant id="p1" label="arabidopsis">
  <root id="a1b2" label="root_0" po:accession="PO:0009005" xmlns:po="http://www.plantontology.org/xml-dtd/po.dtd">
    <properties><rulerAtOrigin>0.0</rulerAtOrigin></properties>
    <geometry><polyline>
      <point x="10" y="0"/><point x="10" y="10"/><point x="10" y="20"/><point x="10" y="30"/>
    </polyline></geometry>
    <functions><function name="diameter" domain="polyline">
      <sample>0.8</sample><sample>0.6</sample><sample>0.6</sample><sample>0.4</sample>
    </function></functions>
    <root id="c3d4" label="root_1">
      <geometry><polyline><point x="11" y="11"/><point x="15" y="14"/><point x="20" y="16"/></polyline></geometry>
      <functions><function name="diameter" domain="polyline">
        <sample>0.3</sample><sample>0.2</sample><sample>0.2</sample>
      </function></functions>
    </root>
  </root>
</plant>"""


def test_smartroot_2d_points_get_z_0_and_up_minus_y(tmp_path):
    tree = read_rsml(_rsml(tmp_path, SMARTROOT))
    assert np.all(tree.all_points()[:, 2] == 0.0)
    np.testing.assert_array_equal(tree.up, [0.0, -1.0, 0.0])


def test_smartroot_text_samples_give_radius_half_the_diameter(tmp_path):
    tree = read_rsml(_rsml(tmp_path, SMARTROOT))
    # the lateral's branching node (10, 11) is inserted between the 2nd and 3rd points,
    # its radius interpolated between theirs
    np.testing.assert_allclose(tree.roots[0].radii, [0.4, 0.3, 0.3, 0.3, 0.2])
    np.testing.assert_array_equal(tree.roots[0].points[:, 1], [0, 10, 11, 20, 30])


def test_smartroot_lateral_off_the_parent_starts_at_the_nearest_point_of_its_polyline(tmp_path):
    tree = read_rsml(_rsml(tmp_path, SMARTROOT))
    lat = tree.roots[1]
    # (11, 11) is nearest to (10, 11) on the parent's segment (10, 10)-(10, 20), not to
    # its stored point (10, 10): that point becomes the parent's node 2
    assert (lat.parent, lat.parent_node, lat.order) == (0, 2, 2)
    np.testing.assert_array_equal(lat.points[:2], [[10, 11, 0], [11, 11, 0]])
    np.testing.assert_array_equal(tree.roots[0].points[lat.parent_node], [10, 11, 0])
    np.testing.assert_allclose(lat.radii, [0.15, 0.15, 0.1, 0.1])
    assert lat.length == pytest.approx(1 + 5 + math.sqrt(29))
    assert tree.roots[0].length == pytest.approx(30.0)  # the inserted node changes nothing


def test_smartroot_ids_are_kept_as_labels_and_numbered_from_0(tmp_path):
    tree = read_rsml(_rsml(tmp_path, SMARTROOT))
    assert [(r.id, r.label) for r in tree.roots] == [(0, "a1b2"), (1, "c3d4")]


def test_pixel_coordinates_give_unknown_units_and_keep_the_resolution(tmp_path):
    tree = read_rsml(_rsml(tmp_path, SMARTROOT, meta="<unit>inch</unit><resolution>300</resolution>"))
    assert tree.units == "unknown"
    assert (tree.metadata["rsml_unit"], tree.metadata["rsml_resolution"]) == ("inch", 300.0)


def test_up_argument_overrides_the_2d_default(tmp_path):
    tree = read_rsml(_rsml(tmp_path, SMARTROOT), up=(0, 0, 1))
    np.testing.assert_array_equal(tree.up, [0.0, 0.0, 1.0])


# --------------------------------------------------------------------------- RootSystemTracker

RST = """
<plant ID="1" label="">
  <root ID="1_1" label="root_1">
    <geometry><polyline>
      <Point coord_t="1.0" coord_th="0.0" coord_x="376.0" coord_y="178.0" diameter="4.0" vx="0" vy="0"/>
      <Point coord_t="2.0" coord_th="1.5" coord_x="376.0" coord_y="200.0" diameter="3.0" vx="0" vy="1"/>
      <Point coord_t="3.0" coord_th="2.5" coord_x="377.0" coord_y="230.0" diameter="2.0" vx="0" vy="1"/>
    </polyline></geometry>
    <root ID="1_2" label="root_2">
      <geometry><polyline>
        <Point coord_t="2.5" coord_x="376.0" coord_y="200.0" diameter="1.0"/>
        <Point coord_t="3.0" coord_x="390.0" coord_y="210.0" diameter="1.0"/>
      </polyline></geometry>
    </root>
  </root>
</plant>"""


def test_rootsystemtracker_coord_points_read_as_x_y(tmp_path):
    primary = read_rsml(_rsml(tmp_path, RST)).roots[0]
    np.testing.assert_array_equal(primary.points, [[376, 178, 0], [376, 200, 0], [377, 230, 0]])


def test_rootsystemtracker_point_diameter_gives_radius(tmp_path):
    np.testing.assert_array_equal(read_rsml(_rsml(tmp_path, RST)).roots[0].radii, [2.0, 1.5, 1.0])


def test_rootsystemtracker_lateral_starting_on_the_parent_is_not_extended(tmp_path):
    lat = read_rsml(_rsml(tmp_path, RST)).roots[1]
    assert (lat.parent, lat.parent_node, len(lat.points)) == (0, 1, 2)


# --------------------------------------------------------------------------- CPlantBox (3D)

CPLANTBOX = """
<plant>
  <root ID="0">
    <geometry><polyline>
      <point x="0" y="0" z="-0.5"/><point x="0" y="0" z="-1.5"/><point x="0" y="0" z="-2.5"/>
      <point x="0" y="0" z="-3.5"/>
    </polyline></geometry>
    <properties><organType value="2"/><subType value="1"/><parent-node value="-1"/></properties>
    <root ID="5">
      <geometry><polyline><point x="1" y="0" z="-2.5"/><point x="2" y="0" z="-2.6"/></polyline></geometry>
      <properties><parent-node value="2"/><radius value="0.05"/></properties>
      <function name="emergence_time" domain="polyline"><sample value="3"/><sample value="4"/></function>
    </root>
    <function name="radius" domain="polyline">
      <sample value="0.1"/><sample value="0.1"/><sample value="0.09"/><sample value="0.08"/>
    </function>
    <function name="emergence_time" domain="polyline">
      <sample value="0"/><sample value="1"/><sample value="2"/><sample value="3"/>
    </function>
  </root>
</plant>"""


def test_cplantbox_flat_radius_function_gives_radii(tmp_path):
    tree = read_rsml(_rsml(tmp_path, CPLANTBOX))
    np.testing.assert_array_equal(tree.roots[0].radii, [0.1, 0.1, 0.09, 0.08])


def test_cplantbox_radius_property_gives_every_point_that_radius(tmp_path):
    np.testing.assert_array_equal(read_rsml(_rsml(tmp_path, CPLANTBOX)).roots[1].radii, [0.05] * 3)


def test_cplantbox_lateral_gets_its_parent_node_prepended(tmp_path):
    lat = read_rsml(_rsml(tmp_path, CPLANTBOX)).roots[1]
    assert (lat.parent, lat.parent_node, lat.order, lat.label) == (0, 2, 2, "5")
    np.testing.assert_array_equal(lat.points, [[0, 0, -2.5], [1, 0, -2.5], [2, 0, -2.6]])
    assert lat.length == pytest.approx(1.0 + math.hypot(1.0, 0.1))


def test_cplantbox_3d_file_gets_up_plus_z_and_its_unit(tmp_path):
    tree = read_rsml(_rsml(tmp_path, CPLANTBOX))
    np.testing.assert_array_equal(tree.up, [0.0, 0.0, 1.0])
    assert tree.units == "cm"


def test_missing_diameter_gives_radii_0(tmp_path):
    body = (
        '<plant><root id="r"><geometry><polyline><point x="0" y="0" z="0"/><point x="0" y="0" z="-1"/>'
        "</polyline></geometry></root></plant>"
    )
    np.testing.assert_array_equal(read_rsml(_rsml(tmp_path, body)).roots[0].radii, [0.0, 0.0])


# --------------------------------------------------------------------------- parent by index / by id


def _poly(points):
    return (
        "<geometry><polyline>"
        + "".join(f'<point x="{x}" y="{y}" z="{z}"/>' for x, y, z in points)
        + "</polyline></geometry>"
    )


PRIMARY = [(0, 0, 0), (0, 0, -1), (0, 0, -2), (0, 0, -3)]


def test_parent_node_index_wins_over_the_nearest_point(tmp_path):
    # the lateral starts nearest node 3, but the file says it branches at node 1
    body = (
        f'<plant><root id="p">{_poly(PRIMARY)}<root id="l" parentNode="1">'
        f"{_poly([(0.5, 0, -3), (2, 0, -3)])}</root></root></plant>"
    )
    lat = read_rsml(_rsml(tmp_path, body)).roots[1]
    assert lat.parent_node == 1
    np.testing.assert_array_equal(lat.points[0], [0, 0, -1])


def test_parent_node_index_past_the_parent_end_falls_back_to_the_nearest_point(tmp_path):
    body = (
        f'<plant><root id="p">{_poly(PRIMARY)}<root id="l"><properties><parent_node>40</parent_node>'
        f"</properties>{_poly([(0.5, 0, -2), (2, 0, -2)])}</root></root></plant>"
    )
    assert read_rsml(_rsml(tmp_path, body)).roots[1].parent_node == 2


def test_parent_node_of_a_lateral_on_a_lateral_counts_the_stored_points(tmp_path):
    # the lateral's stored polyline lacks its branching node, so its stored index 1 is our index 2
    body = (
        f'<plant><root id="p">{_poly(PRIMARY)}'
        f'<root id="l"><properties><parent-node value="1"/></properties>'
        f"{_poly([(1, 0, -1), (2, 0, -1), (3, 0, -1)])}"
        f'<root id="s"><properties><parent-node value="1"/></properties>{_poly([(2, 1, -1), (2, 2, -1)])}</root>'
        f"</root></root></plant>"
    )
    sub = read_rsml(_rsml(tmp_path, body)).roots[2]
    assert (sub.parent, sub.parent_node, sub.order) == (1, 2, 3)
    np.testing.assert_array_equal(sub.points[0], [2, 0, -1])


def test_flat_lateral_naming_its_parent_id_is_attached(tmp_path):
    body = (
        f'<plant><root id="p">{_poly(PRIMARY)}</root>'
        f'<root id="l"><properties><parent value="p"/><parent-node value="2"/></properties>'
        f"{_poly([(0, 0, -2), (1, 1, -2)])}</root></plant>"
    )
    tree = read_rsml(_rsml(tmp_path, body))
    assert [(r.parent, r.parent_node, r.order) for r in tree.roots] == [(-1, -1, 1), (0, 2, 2)]


# --------------------------------------------------------------------------- plants


def test_read_rsml_returns_the_first_plant_and_read_rsml_plants_all(tmp_path):
    one = f'<plant id="A"><root id="a">{_poly(PRIMARY)}</root></plant>'
    two = f'<plant id="B"><root id="b">{_poly(PRIMARY[:2])}</root><root id="c">{_poly(PRIMARY)}</root></plant>'
    p = _rsml(tmp_path, one + two)
    assert read_rsml(p).metadata["plant_id"] == "A"
    assert [len(t) for t in read_rsml_plants(p)] == [1, 2]


# --------------------------------------------------------------------------- errors


def _error(path) -> str:
    with pytest.raises(RootscopeError) as info:
        read_rsml(path)
    assert path.name in str(info.value)
    return str(info.value)


def test_malformed_xml_says_malformed(tmp_path):
    p = tmp_path / "broken.rsml"
    p.write_text("<rsml><metadata></rsml>")
    assert "malformed XML" in _error(p)


def test_file_without_plant_says_no_plant(tmp_path):
    assert "no <plant>" in _error(_rsml(tmp_path, "", name="noplant.rsml"))


def test_plant_without_roots_says_no_roots(tmp_path):
    assert "no roots" in _error(_rsml(tmp_path, '<plant id="x"/>', name="noroots.rsml"))


def test_missing_rsml_file_says_does_not_exist(tmp_path):
    assert "does not exist" in _error(tmp_path / "gone.rsml")


def test_non_numeric_coordinate_names_the_root(tmp_path):
    body = '<plant><root id="r7"><geometry><polyline><point x="a" y="0"/></polyline></geometry></root></plant>'
    assert "root 'r7'" in _error(_rsml(tmp_path, body, name="nan.rsml"))
