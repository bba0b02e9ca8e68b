"""Extracted evidence: rootscope's own skeleton of every scan, cached next to the scan.

The evidence a corpus shows is what rootscope *measured* from the point cloud, never the
simulator's truth; the truth is kept apart for labels. Extraction is the slow part
(seconds per scan), so it is cached per plant and reused:

    DIR/<plant_id>/extracted.json   Traits.to_dict() + shape features + provenance
    DIR/<plant_id>/extracted_tree.npz the extracted RootTree, exactly (``write_tree``), so
                                    features can be recomputed (when FEATURES_VERSION
                                    changes) and skeletons drawn without re-skeletonizing

Both are written atomically. A cached record is reused when its ``EXTRACT_VERSION``
matches and it was made by the same skeleton code: ``skeleton_fingerprint`` hashes the
syntax trees (comments and docstrings stripped) of the modules the skeleton runs
through, so an edited comment keeps the cache while a changed rule re-extracts.
``reuse_stale=True`` reuses records of other code versions anyway (they are counted as
stale). A scan that fails to skeletonize gets an extracted.json with an ``error`` field
(so a rerun with the same code does not retry it) and no evidence.

The skeleton runs like ``rootscope.evaluation.skeleton.run_own_method``: default W-LBC
settings (``own_config``) with the scanner resolution from truth.json's
``visibility.resolution``, so the skeleton's tip pruning follows the same visibility
rule as the ground truth.
"""

from __future__ import annotations

import ast
import hashlib
import importlib
import json
import math
import pkgutil
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from .. import skeleton as skeleton_package
from ..dataset import read_manifest, truth_resolution
from ..errors import RootscopeError
from ..evaluation.skeleton import own_config
from ..io import atomic_open, read_point_cloud
from ..render import view_frame
from ..skeleton import compute_traits, skeletonize
from ..skeleton.traits import max_extent_2d
from ..types import Root, RootTree
from .reads import tree_read_features

#: bump when the skeleton settings or the cache format change (forces re-skeletonizing)
EXTRACT_VERSION = 2
#: bump when ``tree_features`` changes (recomputed from the cached tree, cheap)
FEATURES_VERSION = 2  # 2: read_features (corpus.reads.tree_read_features)

#: the modules whose code decides the extracted skeleton and traits: every module of
#: ``rootscope.skeleton`` (found by ``skeleton_modules``) and these
SKELETON_EXTRA_MODULES = ("types", "io.readers")

EXTRACTED_JSON = "extracted.json"
EXTRACTED_TREE = "extracted_tree.npz"

THIRDS = ("upper", "middle", "lower")


# --------------------------------------------------------------------------- features


def _clean_float(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def tree_features(tree: RootTree) -> dict:
    """Return the shape features of a root tree that the Observation and Evidence use.

    Depth is measured downwards from the highest point along ``tree.up``; the "thirds"
    split [0, max_depth] into three equal depth bands (upper, middle, lower).

    - ``length_fraction_by_third``: share of total root length (segment midpoints) per band.
    - ``branching_density_by_third``: laterals starting in the band per unit root length
      in the band (1/length unit); ``nan``-free: 0 where a band has no length.
    - ``width_by_third``: horizontal extent (2 x the 95th percentile of the distance from
      the base's vertical axis, length-weighted) per band.
    - ``spread_ratio``: whole-plant width / max depth (> 1: wider than deep).
    - ``asymmetry``: |length-weighted horizontal centroid offset from the base axis| /
      length-weighted mean horizontal distance from it; 0 = balanced, 1 = all to one side.
    - ``quadrant_fractions``: share of length in the four horizontal quadrants around the
      base axis (+x+y, -x+y, -x-y, +x-y in the horizontal frame of ``render.view_frame``).
    - ``tortuosity``: length-weighted mean over roots of path length / chord (>= 1);
      ``tortuosity_axial`` the same over first-order roots.
    - ``axial_angle_from_vertical_deg``: length-weighted mean angle between first-order
      roots' chords (start to tip) and straight down; small = steep.
    - ``lateral_length_fraction``: share of total length in roots of order >= 2;
      ``mean_lateral_length`` their mean length.
    """

    roots = [r for r in tree.roots if len(r.points) >= 2]
    out: dict[str, Any] = {
        "length_fraction_by_third": [0.0, 0.0, 0.0],
        "branching_density_by_third": [0.0, 0.0, 0.0],
        "width_by_third": [0.0, 0.0, 0.0],
        "spread_ratio": 0.0,
        "asymmetry": 0.0,
        "quadrant_fractions": [0.0, 0.0, 0.0, 0.0],
        "tortuosity": 1.0,
        "tortuosity_axial": 1.0,
        "axial_angle_from_vertical_deg": 0.0,
        "lateral_length_fraction": 0.0,
        "mean_lateral_length": 0.0,
        "n_laterals": 0,
    }
    if not roots:
        return out
    R, _ = view_frame(tree.up)
    pts_all = np.vstack([r.points for r in roots]) @ R.T  # (h1, h2, vertical)
    top = float(pts_all[:, 2].max())
    D = float(top - pts_all[:, 2].min())
    base = np.asarray(tree.base if tree.base is not None else roots[0].points[0], float) @ R.T
    a_list, b_list = [], []
    for r in roots:
        q = r.points @ R.T
        a_list.append(q[:-1])
        b_list.append(q[1:])
    a, b = np.vstack(a_list), np.vstack(b_list)
    mid = 0.5 * (a + b)
    seg = np.linalg.norm(b - a, axis=1)
    total = float(seg.sum())
    if total <= 0:
        return out

    def third(depth):
        if D <= 0:
            return np.zeros(np.shape(depth), dtype=int)
        return np.clip((np.asarray(depth) / D * 3).astype(int), 0, 2)

    t_mid = third(top - mid[:, 2])
    len_third = np.bincount(t_mid, weights=seg, minlength=3)
    out["length_fraction_by_third"] = [float(x) for x in len_third / total]

    lat = [r for r in roots if r.parent >= 0]
    if lat:
        starts = np.array([r.points[0] for r in lat]) @ R.T
        n_third = np.bincount(third(top - starts[:, 2]), minlength=3)
        out["branching_density_by_third"] = [
            float(n / length) if length > 0 else 0.0 for n, length in zip(n_third, len_third, strict=True)
        ]
    horiz = mid[:, :2] - base[:2]
    rad = np.linalg.norm(horiz, axis=1)
    for k in range(3):
        m = t_mid == k
        if m.any():
            out["width_by_third"][k] = 2.0 * _weighted_quantile(rad[m], seg[m], 0.95)
    h_all = pts_all[:, :2]
    width = max_extent_2d(h_all)
    out["spread_ratio"] = float(width / D) if D > 0 else 0.0
    mean_r = float((rad * seg).sum() / total)
    cen = (horiz * seg[:, None]).sum(0) / total
    out["asymmetry"] = float(min(1.0, float(np.linalg.norm(cen)) / mean_r)) if mean_r > 0 else 0.0
    quad = np.where(horiz[:, 0] >= 0, np.where(horiz[:, 1] >= 0, 0, 3), np.where(horiz[:, 1] >= 0, 1, 2))
    out["quadrant_fractions"] = [float(x) for x in np.bincount(quad, weights=seg, minlength=4) / total]

    lengths = np.array([r.length for r in roots])
    chords = np.array([np.linalg.norm(r.points[-1] - r.points[0]) for r in roots])
    ok = chords > 1e-9
    tort = np.where(ok, lengths / np.where(ok, chords, 1.0), 1.0)
    out["tortuosity"] = float((tort * lengths).sum() / lengths.sum()) if lengths.sum() > 0 else 1.0
    ax = np.array([r.parent < 0 for r in roots])
    if ax.any() and lengths[ax].sum() > 0:
        out["tortuosity_axial"] = float((tort[ax] * lengths[ax]).sum() / lengths[ax].sum())
        down = -R[2]
        angs, w = [], []
        for r, L in zip([r for r in roots if r.parent < 0], lengths[ax], strict=True):
            c = r.points[-1] - r.points[0]
            n = np.linalg.norm(c)
            if n > 1e-9:
                angs.append(math.degrees(math.acos(float(np.clip(c @ down / n, -1, 1)))))
                w.append(L)
        if w and sum(w) > 0:
            out["axial_angle_from_vertical_deg"] = float(np.average(angs, weights=w))
    lat_len = lengths[~ax]
    out["lateral_length_fraction"] = float(lat_len.sum() / lengths.sum()) if lengths.sum() > 0 else 0.0
    out["mean_lateral_length"] = float(lat_len.mean()) if len(lat_len) else 0.0
    out["n_laterals"] = int((~ax).sum())
    return out


def _weighted_quantile(x: np.ndarray, w: np.ndarray, q: float) -> float:
    o = np.argsort(x)
    cw = np.cumsum(w[o])
    if cw[-1] <= 0:
        return 0.0
    return float(x[o][min(np.searchsorted(cw, q * cw[-1]), len(x) - 1)])


def traits_record(tree: RootTree) -> dict:
    """Return Traits.to_dict() of the tree with non-finite floats as None, plus the shape
    features and the distribution features the reads' classifiers use."""
    t = compute_traits(tree).to_dict()
    t = {k: (_clean_float(v) if isinstance(v, float) else v) for k, v in t.items()}
    return {
        "traits": t,
        "features": tree_features(tree),
        "read_features": tree_read_features(tree),
        "features_version": FEATURES_VERSION,
    }


# --------------------------------------------------------------------------- cache

_FINGERPRINT: dict = {}


def skeleton_fingerprint() -> str:
    """Return 16 hex digits of sha256 over the skeleton modules' docstring-free syntax trees."""
    if "fp" in _FINGERPRINT:
        return _FINGERPRINT["fp"]
    h = hashlib.sha256()
    for name in skeleton_modules():
        mod = importlib.import_module(f"rootscope.{name}")
        assert mod.__file__ is not None  # a module of the rootscope package, not a namespace
        h.update(name.encode() + b"\0" + code_key(Path(mod.__file__).read_text(encoding="utf-8")).encode())
    _FINGERPRINT["fp"] = h.hexdigest()[:16]
    return _FINGERPRINT["fp"]


def skeleton_modules() -> list:
    """Return the modules (names under ``rootscope``) whose code decides a skeleton."""
    names = sorted(f"skeleton.{m.name}" for m in pkgutil.iter_modules(skeleton_package.__path__))
    return names + list(SKELETON_EXTRA_MODULES)


def code_key(source: str) -> str:
    """Return the syntax tree of Python source as text, without comments and docstrings."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if not (isinstance(body, list) and body):
            continue
        first = body[0]
        if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
            body[:] = body[1:] or [ast.Pass()]  # node.body, in place
    return ast.dump(tree, include_attributes=False)


def write_tree(tree: RootTree, path) -> None:
    """Write the tree exactly (float64 polylines, ids, parents, orders) as compressed NPZ.

    Not RSML: RSML readers re-attach a lateral to its parent's node, so a skeleton
    lateral whose first point is off that node (after junction refinement) would read
    back slightly longer; the cache must give back the very tree the traits came from.
    """

    roots = tree.roots
    pts = np.vstack([r.points for r in roots]) if roots else np.zeros((0, 3))
    rad = np.concatenate([r.radii for r in roots]) if roots else np.zeros(0)
    off = np.concatenate([[0], np.cumsum([len(r.points) for r in roots])]).astype(np.int64)
    base = np.asarray(tree.base if tree.base is not None else np.full(3, np.nan), float)
    with atomic_open(path, "wb") as f:
        np.savez_compressed(
            f,
            points=pts,
            radii=rad,
            offsets=off,
            ids=np.array([r.id for r in roots], np.int64),
            parents=np.array([r.parent for r in roots], np.int64),
            parent_nodes=np.array([r.parent_node for r in roots], np.int64),
            orders=np.array([r.order for r in roots], np.int64),
            up=np.asarray(tree.up, float),
            base=base,
            units=np.array(tree.units or "unknown"),
        )


def read_tree(path) -> RootTree:
    """Return the RootTree that ``write_tree`` wrote."""

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError) as e:
        raise RootscopeError(f"cannot read the cached tree ({e})", path) from None
    off = d["offsets"]
    roots = [
        Root(
            int(d["ids"][k]),
            d["points"][off[k] : off[k + 1]],
            d["radii"][off[k] : off[k + 1]],
            parent=int(d["parents"][k]),
            parent_node=int(d["parent_nodes"][k]),
            order=int(d["orders"][k]),
        )
        for k in range(len(off) - 1)
    ]
    base = d["base"] if np.isfinite(d["base"]).all() else None
    return RootTree(roots, units=str(d["units"]), up=d["up"], base=base, source=str(path))


def _read_json(path: Path) -> dict | None:
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def _write_json(path: Path, data: dict) -> None:

    text = json.dumps(data, indent=1, allow_nan=False) + "\n"
    with atomic_open(path) as f:
        f.write(text)


def extract_plant(
    dataset,
    plant_id: str,
    scan: str | None = None,
    *,
    force: bool = False,
    retry_failed: bool = False,
    reuse_stale: bool = False,
) -> dict:
    """Return the extracted record of one plant, computing and caching it when needed.

    The record is ``{"plant_id", "traits", "features", "resolution", "seconds", ...}``
    or ``{"plant_id", "error"}`` when the scan could not be skeletonized. A cached
    record is reused when its versions and skeleton fingerprint are current (any
    fingerprint with ``reuse_stale``); when only ``FEATURES_VERSION`` changed, features
    are recomputed from the cached tree (extracted_tree.npz).
    """
    plant_dir = Path(dataset) / plant_id
    jpath, rpath = plant_dir / EXTRACTED_JSON, plant_dir / EXTRACTED_TREE
    cached = None if force else _read_json(jpath)
    fp = skeleton_fingerprint()
    if (
        cached is not None
        and cached.get("extract_version") == EXTRACT_VERSION
        and (reuse_stale or cached.get("skeleton_fingerprint") == fp)
    ):
        if "error" in cached:
            if not retry_failed:
                return cached
        elif cached.get("features_version") == FEATURES_VERSION:
            return cached
        elif rpath.is_file():
            tree = read_tree(rpath)
            rec = {**cached, **traits_record(tree)}  # the exact tree: same traits, new features
            _write_json(jpath, rec)
            return rec
    scan_path = Path(dataset) / (scan or f"{plant_id}/scan.ply")
    res = truth_resolution(plant_dir)
    t0 = time.perf_counter()
    try:
        sk = skeletonize(read_point_cloud(scan_path), own_config("wlbc", res))
        tree = sk.tree
    except RootscopeError as e:
        rec = {"plant_id": plant_id, "extract_version": EXTRACT_VERSION, "skeleton_fingerprint": fp, "error": str(e)}
        _write_json(jpath, rec)
        return rec
    except Exception as e:  # noqa: BLE001 - one bad scan never stops the corpus
        rec = {
            "plant_id": plant_id,
            "extract_version": EXTRACT_VERSION,
            "skeleton_fingerprint": fp,
            "error": f"internal error ({type(e).__name__}: {' '.join(str(e).split())})",
        }
        _write_json(jpath, rec)
        return rec
    secs = time.perf_counter() - t0
    write_tree(tree, rpath)
    rec = {
        "plant_id": plant_id,
        "extract_version": EXTRACT_VERSION,
        "skeleton_fingerprint": fp,
        "method": "wlbc",
        "resolution": res,
        "units": tree.units,
        "seconds": round(secs, 3),
        "n_input_points": len(sk.cloud),
        **traits_record(tree),
    }
    _write_json(jpath, rec)
    return rec


def _extract_job(args):
    dataset, pid, scan, force, reuse_stale = args
    return pid, extract_plant(dataset, pid, scan, force=force, reuse_stale=reuse_stale)


def extract_dataset(
    dataset,
    rows: list | None = None,
    *,
    workers: int = 1,
    force: bool = False,
    reuse_stale: bool = False,
    progress: Callable[[str, dict], None] | None = None,
) -> dict:
    """Return {plant_id: extracted record} for the manifest rows (all when ``rows`` is None).

    Cached plants are read back, the rest skeletonized, ``workers`` at a time;
    ``progress(plant_id, record)`` is called once per plant.
    """
    dataset = Path(dataset)
    rows = read_manifest(dataset) if rows is None else rows
    jobs = [(str(dataset), r["plant_id"], r.get("scan"), force, reuse_stale) for r in rows]
    out: dict = {}
    if workers <= 1 or len(jobs) <= 1:
        for j in jobs:
            pid, rec = _extract_job(j)
            out[pid] = rec
            if progress:
                progress(pid, rec)
    else:
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as ex:
            futs = [ex.submit(_extract_job, j) for j in jobs]
            for f in as_completed(futs):
                pid, rec = f.result()
                out[pid] = rec
                if progress:
                    progress(pid, rec)
    return {r["plant_id"]: out[r["plant_id"]] for r in rows}
