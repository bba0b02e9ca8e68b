"""A small fake data set for the corpus tests: 120 plants (12 species x 5 conditions x 2).

Plants are grown with CPlantBox when it is installed (young ages, about a second for
all of them), otherwise taken from rootscope.synthetic. Instead of skeletonizing scans
(seconds per plant), each plant's "extracted" record is computed from its visible tree
with some roots dropped and lengths rescaled, so extracted and true traits differ the
way a skeleton's do; extracted.json is written in the cache format, so the corpus
builder reuses it like a real extraction.
"""

import csv
import json

import numpy as np
import pytest

from rootscope.corpus import extract as X
from rootscope.dataset import MANIFEST_COLUMNS, assign_splits
from rootscope.simulation.dataset import plan_dataset
from rootscope.simulation.species import SPECIES
from rootscope.skeleton.traits import compute_traits, visible_tree
from rootscope.types import Root, RootTree

RESOLUTION = 0.05


def _grow(species, condition, seed):
    try:
        from rootscope.simulation.dataset import simulate_tree

        lo, _ = SPECIES[species].ages
        tree, _ = simulate_tree(species, condition, age=0.6 * lo, seed=seed)
        return tree
    except Exception:  # noqa: BLE001 - CPlantBox missing: a synthetic system shaped by species and condition
        from rootscope import synthetic

        rng = np.random.default_rng(seed)
        fibrous = SPECIES[species].system == "fibrous"
        depth = {"drought": 40, "phosphorus_deficit": 18, "compaction": 15}.get(condition, 28)
        n_lat = {"phosphorus_deficit": 14, "nitrogen_deficit": 4}.get(condition, 8)
        t = synthetic.random_root_system(
            n_primary=4 if fibrous else 1,
            n_laterals=n_lat,
            n_sub=1,
            depth=depth * rng.uniform(0.8, 1.2),
            radius=0.08 if condition == "compaction" else 0.05,
            rng=seed,
            step=0.5,
            units="cm",
        )
        return t


def _perturb(tree: RootTree, rng) -> RootTree:
    """Drop ~10 % of the tip roots and rescale lengths by a few percent: an imperfect skeleton."""
    kids = tree.children()
    drop = {r.id for r in tree.roots if r.parent >= 0 and not kids[r.id] and rng.random() < 0.1}
    s = float(rng.normal(1.0, 0.04))
    base = tree.base if tree.base is not None else tree.roots[0].points[0]
    roots = [
        Root(r.id, base + (r.points - base) * s, r.radii, r.parent, r.parent_node, r.order)
        for r in tree.roots
        if r.id not in drop
    ]
    return RootTree(roots, units=tree.units, up=tree.up, base=base)


def make_fake_dataset(out, n_per_cell=2, seed=0):
    plan = plan_dataset("benchmark", n_per_cell=n_per_cell, seed=seed, containers="none")  # no container slice
    splits = assign_splits(plan, seed)
    rows = []
    for ps in plan:
        rng = np.random.default_rng(ps.seed)
        vis = visible_tree(_grow(ps.species, ps.condition, ps.seed), resolution=RESOLUTION)
        d = out / ps.plant_id
        d.mkdir(parents=True, exist_ok=True)
        truth = compute_traits(vis).to_dict()
        truth = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in truth.items()}
        truth["visibility"] = {
            "resolution": RESOLUTION,
            "parent_radii": 3.0,
            "resolutions": 2.0,
            "min_root_length": 0.0,
        }
        (d / "truth.json").write_text(json.dumps(truth))
        sp = SPECIES[ps.species]
        meta = {
            "plant_id": ps.plant_id,
            "species": ps.species,
            "species_name": sp.name,
            "common_name": sp.common_name,
            "system": sp.system,
            "condition": ps.condition,
        }
        (d / "meta.json").write_text(json.dumps(meta))
        rec = {
            "plant_id": ps.plant_id,
            "extract_version": X.EXTRACT_VERSION,
            "skeleton_fingerprint": X.skeleton_fingerprint(),
            "method": "fake",
            "resolution": RESOLUTION,
            "units": "cm",
            **X.traits_record(_perturb(vis, rng)),
        }
        (d / X.EXTRACTED_JSON).write_text(json.dumps(rec))
        rows.append(
            {
                "plant_id": ps.plant_id,
                "scan": f"{ps.plant_id}/scan.ply",
                "truth_rsml": f"{ps.plant_id}/truth.rsml",
                "truth_json": f"{ps.plant_id}/truth.json",
                "meta": f"{ps.plant_id}/meta.json",
                "species": ps.species,
                "system": sp.system,
                "condition": ps.condition,
                "age_days": ps.age,
                "root_count": truth["root_count"],
                "bucket": "lt100",
                "n_points": 0,
                "split": splits[ps.plant_id],
            }
        )
    with open(out / "manifest.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=MANIFEST_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    return out


@pytest.fixture(scope="session")
def fake_dataset(tmp_path_factory):
    return make_fake_dataset(tmp_path_factory.mktemp("fake_dataset"))


@pytest.fixture(scope="session")
def corpus(fake_dataset, tmp_path_factory):
    """The corpus of the fake data set (400 training pairs), built once."""
    from rootscope.corpus import build_corpus

    out = tmp_path_factory.mktemp("qa")
    res = build_corpus(fake_dataset, out, n_train=400, seed=0)
    return res


@pytest.fixture(scope="session")
def builder(fake_dataset):
    """A CorpusBuilder over the fake data set's plants."""
    from rootscope.corpus.build import CorpusBuilder, choose_parts, load_plants

    plants, failed = load_plants(fake_dataset)
    assert not failed
    parts = choose_parts([p.species for p in plants.values()], 0)
    return CorpusBuilder(plants, parts, seed=0)
