"""The data-set format: the manifest, the split, and each plant's truth files.

A data set is a folder ``DIR`` (``rootscope simulate`` makes one; evaluation, the corpus and
the analyst's ablations read one)::

    DIR/dataset.json          the run's settings (preset, seed, scanner, plan size)
    DIR/manifest.csv          one row per finished plant (MANIFEST_COLUMNS)
    DIR/<plant_id>/scan.ply   the scan
    DIR/<plant_id>/truth.rsml the whole root system (every organ), RSML
    DIR/<plant_id>/truth.json compute_traits(visible_tree(tree, resolution)), plus the
                              visibility rule it was filtered with (``visibility``)
    DIR/<plant_id>/meta.json  species, condition, age, seeds, scanner settings and
                              statistics; written last: a plant is finished exactly when
                              its meta.json exists

Split: 70/20/10 train/val/test within every (species, condition) cell (``assign_splits``);
the container slice (manifest column ``container`` other than ``none``) is split on its
own, by (species, container), so adding it leaves the other plants' splits as they were.
Root-count buckets follow the paper's columns: ``lt100`` (n < 100), ``100to500``
(100 <= n <= 500) and ``ge500`` (n > 500), n the number of visible roots.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
from pathlib import Path

import numpy as np

from .errors import RootscopeError
from .io import read_rsml
from .io.writers import atomic_write
from .skeleton.config import Visibility
from .skeleton.traits import visible_tree
from .types import RootTree

FORMAT_VERSION = 1
SPLITS = (("train", 0.7), ("val", 0.2), ("test", 0.1))
MANIFEST_COLUMNS = [
    "plant_id",
    "scan",
    "truth_rsml",
    "truth_json",
    "meta",
    "species",
    "system",
    "condition",
    "age_days",
    "root_count",
    "bucket",
    "n_points",
    "split",
    "container",
]
BUCKETS = ("lt100", "100to500", "ge500")
VISIBILITY_TEXT = (
    "a root counts when its length is >= parent_radii x the parent's radius at the branching "
    "node and >= resolutions x the scanner resolution (and its parent counts)"
)


def bucket(root_count: int) -> str:
    """Return lt100, 100to500 or ge500 for a visible root count (the paper's two columns)."""
    return "lt100" if root_count < 100 else ("100to500" if root_count <= 500 else "ge500")


def assign_splits(plan: list, seed: int = 0) -> dict:
    """Map plant id -> train/val/test, 70/20/10, stratified by (species, condition).

    ``plan`` holds objects with ``plant_id``, ``species`` and ``condition``. The cells are
    laid end to end (sorted), each shuffled by a permutation drawn from the global seed,
    and the plants are dealt out in that order to whichever split is furthest below its
    quota so far (systematic stratified sampling). A cell of 10 gets exactly 7/2/1, small
    cells get a share of each split as the running quota reaches it, and the whole set is
    70/20/10 to within one plant.
    """
    out: dict = {}
    plain = [ps for ps in plan if getattr(ps, "container", "none") == "none"]
    boxed = [ps for ps in plan if getattr(ps, "container", "none") != "none"]
    for part, key in ((plain, lambda ps: ps.condition), (boxed, lambda ps: ps.container)):
        cells: dict = {}
        for ps in part:
            cells.setdefault((ps.species, key(ps)), []).append(ps.plant_id)
        out.update(_deal(cells, seed))
    return out


def _deal(cells: dict, seed: int) -> dict:
    """Deal the plants of (species, key) cells out to the splits (``assign_splits``)."""
    names = [name for name, _ in SPLITS]
    frac = np.array([f for _, f in SPLITS])
    given = np.zeros(len(SPLITS))
    out = {}
    k = 0
    for (sp, c), ids in sorted(cells.items()):
        ids = sorted(ids)
        h = int.from_bytes(hashlib.sha256(f"split:{int(seed)}:{sp}:{c}".encode()).digest()[:8], "little")
        for j in np.random.default_rng(h).permutation(len(ids)):
            k += 1
            s = int(np.argmax(k * frac - given))  # ties: the earlier split (train, val, test)
            given[s] += 1
            out[ids[j]] = names[s]
    return out


def row_from_meta(meta: dict) -> dict:
    """Return a plant's manifest row (without its split) from its meta.json."""
    pid = meta["plant_id"]
    files = meta.get("files", {})
    return {
        "plant_id": pid,
        "scan": f"{pid}/{files.get('scan', 'scan.ply')}",
        "truth_rsml": f"{pid}/{files.get('truth_rsml', 'truth.rsml')}",
        "truth_json": f"{pid}/{files.get('truth_json', 'truth.json')}",
        "meta": f"{pid}/meta.json",
        "species": meta["species"],
        "system": meta.get("system", ""),
        "condition": meta["condition"],
        "age_days": meta["age_days"],
        "root_count": int(meta["root_count"]),
        "bucket": meta.get("bucket", bucket(int(meta["root_count"]))),
        "n_points": int(meta["n_points"]),
        "container": meta.get("container") or "none",
    }


def finished_meta(out_dir, plant_id: str) -> dict | None:
    """Return the plant's meta.json as a dict when the plant is finished, else None."""
    p = Path(out_dir) / plant_id / "meta.json"
    if not p.is_file():
        return None
    try:
        with open(p, encoding="utf-8") as f:
            meta = json.load(f)
        return meta if meta.get("plant_id") == plant_id else None
    except (OSError, ValueError):
        return None


def write_manifest(out_dir, plan: list, rows: dict, seed: int = 0) -> Path:
    """Write DIR/manifest.csv: the finished plants of the plan, in plan order, with splits."""
    splits = assign_splits(plan, seed)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=MANIFEST_COLUMNS, lineterminator="\n")
    w.writeheader()
    for ps in plan:
        if ps.plant_id in rows:
            w.writerow({**rows[ps.plant_id], "split": splits[ps.plant_id]})
    text = buf.getvalue()
    return atomic_write(Path(out_dir) / "manifest.csv", lambda f: f.write(text), newline="")


def read_manifest(out_dir) -> list:
    """Return the rows of DIR/manifest.csv as dicts (root_count, n_points int, age_days float)."""
    path = Path(out_dir) / "manifest.csv"
    if not path.is_file():
        raise RootscopeError(
            "no manifest.csv here: not a simulated data set (make one with `rootscope simulate --out DIR`)",
            Path(out_dir),
        )
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["root_count"] = int(r["root_count"])
        r["n_points"] = int(r["n_points"])
        r["age_days"] = float(r["age_days"])
        r["container"] = r.get("container") or "none"  # manifests before the container slice
    return rows


def truth_visibility(resolution: float, rule: Visibility | None = None) -> dict:
    """Return the ``visibility`` record of truth.json: the rule's settings and its text."""
    rule = dataclasses.replace(rule or Visibility(), resolution=float(resolution))
    return {**dataclasses.asdict(rule), "rule": VISIBILITY_TEXT}


def visibility_of(truth: dict) -> Visibility:
    """Return the Visibility a truth.json was filtered with (the defaults where it is silent)."""
    rec = truth.get("visibility", {}) or {}
    fields = {f.name for f in dataclasses.fields(Visibility)}
    rule = Visibility(**{k: float(v) for k, v in rec.items() if k in fields and v is not None})
    return dataclasses.replace(rule, resolution=float(rule.resolution or 0.0))


def truth_resolution(plant_dir) -> float:
    """Return the scanner resolution recorded in a plant's truth.json (0 when absent or unreadable)."""
    try:
        truth = json.loads((Path(plant_dir) / "truth.json").read_text())
    except (OSError, ValueError):
        return 0.0
    return float((truth.get("visibility") or {}).get("resolution") or 0.0)


def load_truth(plant_dir) -> tuple[dict, RootTree, float]:
    """Return (truth traits dict, visible true RootTree, scanner resolution) of a plant folder."""
    plant_dir = Path(plant_dir)
    truth = json.loads((plant_dir / "truth.json").read_text())
    rule = visibility_of(truth)
    res = float(rule.resolution or 0.0)
    tree = visible_tree(
        read_rsml(plant_dir / "truth.rsml"), resolution=res, min_root_length=rule.min_root_length, rule=rule
    )
    return truth, tree, res
