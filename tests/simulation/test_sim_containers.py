"""Containers in the simulator: pots, columns, rhizotrons confine growth; the benchmark's slice."""

from collections import Counter

import numpy as np
import pytest

from rootscope.dataset import assign_splits
from rootscope.errors import RootscopeError
from rootscope.simulation.containers import CONTAINERS, get_container
from rootscope.simulation.dataset import plan_dataset, simulate_tree


def test_benchmark_preset_has_a_container_slice_of_at_least_20_percent():
    plan = plan_dataset("benchmark")
    by_box = Counter(p.container for p in plan)
    assert by_box == {"none": 600, "pot": 60, "column": 60, "rhizotron": 60}
    assert (len(plan) - by_box["none"]) / len(plan) >= 0.20
    # every condition in every (species, container) cell of 5
    cells = Counter((p.species, p.container, p.condition) for p in plan if p.container != "none")
    assert set(cells.values()) == {1} and len(cells) == 12 * 3 * 5


def test_the_slice_leaves_the_other_plants_their_ids_seeds_ages_and_splits():
    plan = plan_dataset("benchmark", seed=3)
    plain = plan_dataset("benchmark", seed=3, containers="none")
    assert len(plain) == 600
    assert [p for p in plan if p.container == "none"] == plain
    with_box, without = assign_splits(plan, seed=3), assign_splits(plain, seed=3)
    assert all(with_box[p.plant_id] == without[p.plant_id] for p in plain)
    boxed = Counter(with_box[p.plant_id] for p in plan if p.container != "none")
    assert boxed == {"train": 126, "val": 36, "test": 18}


def test_containers_can_be_chosen_and_bad_names_are_refused():
    plan = plan_dataset("benchmark", containers=["pot,column"], species=["zea_mays"])
    assert Counter(p.container for p in plan) == {"none": 50, "pot": 5, "column": 5}
    assert {p.plant_id for p in plan if p.container == "pot"} >= {"zea_mays-pot-control-0000"}
    boxes = plan_dataset("containers")
    bench = [p for p in plan_dataset("benchmark") if p.container != "none"]
    assert boxes == bench and len(boxes) == 180  # the benchmark's slice, plant for plant
    assert assign_splits(boxes) == {
        k: v
        for k, v in assign_splits(plan_dataset("benchmark")).items()
        if "-pot-" in k or "-column-" in k or "-rhizotron-" in k
    }
    with pytest.raises(RootscopeError, match="valid containers: none, pot, column, rhizotron"):
        plan_dataset("benchmark", containers=["bucket"])
    assert get_container("open") is CONTAINERS["none"]


@pytest.mark.parametrize("box", ["pot", "column", "rhizotron"])
def test_roots_stay_in_their_container_and_reach_its_walls(box):
    c = CONTAINERS[box]
    tree, _ = simulate_tree("zea_mays", "control", age=20, seed=3, container=box)
    pts = np.vstack([r.points for r in tree.roots])
    tol = 0.3  # CPlantBox's last step may poke out by less than a segment
    assert pts[:, 2].min() >= -c.depth - tol
    if c.kind == "rhizotron":
        assert np.abs(pts[:, 0]).max() <= c.thickness / 2 + tol
        assert np.abs(pts[:, 1]).max() <= c.width / 2 + tol
        reach = np.abs(pts[:, 0]).max() / (c.thickness / 2)
    else:
        rxy = np.hypot(pts[:, 0], pts[:, 1])
        assert rxy.max() <= c.top_radius + tol
        reach = rxy.max() / c.top_radius
    assert reach >= 0.9  # the roots reach the walls and are turned there
    # the same plant without a container grows beyond it
    free, _ = simulate_tree("zea_mays", "control", age=20, seed=3)
    fp = np.vstack([r.points for r in free.roots])
    assert fp[:, 2].min() < -c.depth - 1.0
