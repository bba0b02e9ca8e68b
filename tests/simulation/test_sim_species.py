"""Species and condition tables, the CPlantBox -> RootTree conversion, condition effects."""

import numpy as np
import pytest

from rootscope.errors import RootscopeError
from rootscope.simulation import (
    CONDITIONS,
    SPECIES,
    get_condition,
    get_species,
    plan_dataset,
    simulate_tree,
)
from rootscope.skeleton.traits import compute_traits, visible_tree


def test_twelve_species_both_systems_and_size_classes():
    assert len(SPECIES) == 12
    systems = {s.system for s in SPECIES.values()}
    assert systems == {"tap", "fibrous"}
    assert {s.size_class for s in SPECIES.values()} == {"lt100", "100to500"}
    for s in SPECIES.values():
        assert s.ages[0] < s.ages[1]


def test_unknown_species_lists_valid_ones():
    with pytest.raises(RootscopeError) as e:
        get_species("Quercus robur")
    msg = str(e.value)
    assert "Quercus robur" in msg
    for k in SPECIES:
        assert k in msg
    with pytest.raises(RootscopeError, match="daucus_carota"):
        plan_dataset("small", species=["daucus_carota", "nope"])


def test_unknown_condition_lists_valid_ones():
    with pytest.raises(RootscopeError) as e:
        get_condition("flooding")
    for k in CONDITIONS:
        assert k in str(e.value)
    with pytest.raises(RootscopeError, match="phosphorus_deficit"):
        plan_dataset("small", conditions="control,flooding")


def test_names_are_forgiving():
    assert get_species("Daucus-Carota").key == "daucus_carota"
    assert get_condition("Phosphorus deficit").key == "phosphorus_deficit"


def test_conditions_documented():
    for c in CONDITIONS.values():
        assert c.summary and c.rationale
        if c.key != "control":
            assert any(ch.isdigit() for ch in c.reference)  # a year in the citation
            for f in list(c.axial.values()) + list(c.lateral.values()):
                assert 0.6 <= f <= 1.45  # moderate changes (20-40 %)


@pytest.mark.parametrize("key", list(SPECIES))
def test_every_species_yields_roots(key):
    sp = SPECIES[key]
    tree, details = simulate_tree(key, "control", age=sp.ages[0], seed=3)
    assert tree.units == "cm"
    assert np.allclose(tree.up, [0, 0, 1])
    vis = visible_tree(tree, resolution=0.05)
    t = compute_traits(vis)
    assert t.root_count >= 5
    assert t.max_depth > 3.0
    # roots grow downwards from the seed: the deepest point is well below the base
    pts = tree.all_points()
    assert pts[:, 2].min() < tree.base[2] - 3.0
    by_id = tree.by_id()
    seen = set()
    for r in tree.roots:
        assert len(r.points) >= 2
        if r.parent < 0:
            assert r.order == 1
        else:
            assert r.parent in seen  # parents first
            p = by_id[r.parent]
            assert r.order == p.order + 1
            assert np.allclose(r.points[0], p.points[r.parent_node])  # starts on the parent
        seen.add(r.id)
    assert details["n_roots"] == len(tree)


def test_same_seed_same_plant_other_seed_other_plant():
    a, _ = simulate_tree("pisum_sativum", "control", age=18, seed=11)
    b, _ = simulate_tree("pisum_sativum", "control", age=18, seed=11)
    c, _ = simulate_tree("pisum_sativum", "control", age=18, seed=12)
    assert len(a) == len(b)
    assert all(np.array_equal(x.points, y.points) for x, y in zip(a.roots, b.roots, strict=True))
    assert not (
        len(a) == len(c) and all(np.array_equal(x.points, y.points) for x, y in zip(a.roots, c.roots, strict=True))
    )


def _mean_traits(species, condition, age, seeds):
    ts = [compute_traits(visible_tree(simulate_tree(species, condition, age, s)[0], 0.05)) for s in seeds]
    return {
        k: float(np.mean([getattr(t, k) for t in ts]))
        for k in ("root_count", "max_depth", "total_length", "mean_radius", "longest_root_length", "width")
    }


@pytest.mark.parametrize("species,age", [("pisum_sativum", 20), ("triticum_aestivum", 14), ("daucus_carota", 30)])
def test_conditions_move_traits_in_documented_direction(species, age):
    seeds = range(100, 105)
    m = {c: _mean_traits(species, c, age, seeds) for c in CONDITIONS}
    ctl = m["control"]
    # drought: deeper
    assert m["drought"]["max_depth"] > 1.1 * ctl["max_depth"]
    # phosphorus deficit: shallower, with more (laterals) roots
    assert m["phosphorus_deficit"]["max_depth"] < 0.9 * ctl["max_depth"]
    assert m["phosphorus_deficit"]["root_count"] > ctl["root_count"]
    # nitrogen deficit: longer primary (deeper), fewer laterals
    assert m["nitrogen_deficit"]["max_depth"] > ctl["max_depth"]
    assert m["nitrogen_deficit"]["root_count"] < ctl["root_count"]
    # compaction: shorter and thicker
    assert m["compaction"]["total_length"] < 0.8 * ctl["total_length"]
    assert m["compaction"]["max_depth"] < ctl["max_depth"]
    assert m["compaction"]["mean_radius"] > 1.15 * ctl["mean_radius"]
