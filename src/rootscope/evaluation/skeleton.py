"""Skeleton benchmark (paper Table I): RCA, LRA and more against exact ground truth.

Metric definitions (printed in every report, so that a table is read the way it was computed):

- RCA = mean_i max(0, 1 - |n_pred_i - n_true_i| / n_true_i), n = visible root count
- LRA = the same with the longest root's length
- TLA = the same with the total root length
- angle MAE = mean |mean branching angle_pred - mean branching angle_true| (degrees)
- precision = fraction of skeleton length within 2x the local true radius of a true centre line
- recall = fraction of true centre-line length within 2x its local radius of the skeleton
- seconds = wall time per scan of the whole method (read, skeletonize, traits)
- within = per trait of the traits table, the share of plants whose measured value is within
  10 % of the truth (within 5 degrees for the branching angle); a failed scan is a miss


Buckets follow the true visible root count: ``lt100`` (< 100), ``100to500`` and ``all``.
Every method is scored by the same trait code on the RootTree it produced.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ..dataset import bucket, load_truth, read_manifest
from ..errors import RootscopeError
from ..io import read_point_cloud, write_point_cloud_ply
from ..render import render_tree_pair_png
from ..skeleton import SkeletonConfig, Stages, compute_traits, skeletonize
from ..skeleton.threads import kd_workers, set_kd_workers, worker_share
from ..types import RootTree
from .peers import PEERS

BUCKETS = ("lt100", "100to500", "all")
METRICS = ("rca", "lra", "tla", "angle_mae_deg", "precision", "recall", "seconds")
OWN_METHODS = ("wlbc", "lbc", "wlbc-learned")  # wlbc-learned: W-LBC with the learned t_i, rho_i
DEFINITIONS = [
    "RCA = mean_i max(0, 1 - |n_pred_i - n_true_i| / n_true_i), n = visible root count",
    "LRA = mean_i max(0, 1 - |l_pred_i - l_true_i| / l_true_i), l = longest root length",
    "TLA = the same form with total root length",
    "angle MAE = mean |mean branching angle (pred) - (true)| in degrees",
    "precision = fraction of skeleton length within 2x the local true radius of a true centre line",
    "recall = fraction of true centre-line length within 2x its local radius of the skeleton",
    "a root is visible when its length >= 3x its parent's radius at the branching node and "
    ">= 2x the scanner resolution",
    "within 10 % = share of plants whose trait is within 10 % of the truth (branching angle: "
    "within 5 degrees); a failed scan is a miss, a plant whose true value is 0 or undefined is left out",
]
#: trait -> ("rel", fraction) or ("abs", amount): the tolerance of the per-trait shares
TRAIT_TOLERANCES: dict[str, tuple[str, float]] = {
    "root_count": ("rel", 0.10),
    "total_length": ("rel", 0.10),
    "longest_root_length": ("rel", 0.10),
    "depth": ("rel", 0.10),
    "max_depth": ("rel", 0.10),
    "width": ("rel", 0.10),
    "mean_branching_angle_deg": ("abs", 5.0),
    "root_density": ("rel", 0.10),
    "mean_radius": ("rel", 0.10),
    "convex_hull_volume": ("rel", 0.10),
}


def accuracy(pred: float, true: float) -> float:
    """Return max(0, 1 - |pred - true| / true), the paper's accuracy form (nan if true is 0)."""
    if not np.isfinite(pred) or true == 0:
        return float("nan") if true == 0 else 0.0
    return max(0.0, 1.0 - abs(pred - true) / true)


def within_tolerance(trait: str, pred, true) -> float:
    """Return 1.0 when ``pred`` is within the trait's tolerance of ``true`` (``TRAIT_TOLERANCES``),
    0.0 when not or when ``pred`` is missing, nan when the truth is missing, 0 or not finite."""
    kind, tol = TRAIT_TOLERANCES[trait]
    if true is None or not np.isfinite(true) or (kind == "rel" and true == 0):
        return float("nan")
    if pred is None or not np.isfinite(pred):
        return 0.0
    limit = tol * abs(true) if kind == "rel" else tol
    return 1.0 if abs(pred - true) <= limit + 1e-12 * abs(true) else 0.0


def within_shares(per_scan: list) -> dict:
    """Return {trait: {bucket: share within tolerance}} of one method's per-scan rows (each with
    ``bucket``, ``pred`` and ``true`` trait dicts and ``error``), plus ``n`` {trait: {bucket: plants}}."""
    out: dict[str, Any] = {}
    counts: dict[str, dict] = {}
    for trait in TRAIT_TOLERANCES:
        out[trait], counts[trait] = {}, {}
        for b in BUCKETS:
            sel = [s for s in per_scan if b == "all" or s["bucket"] == b]
            vals = np.array(
                [
                    within_tolerance(
                        trait,
                        None if s.get("error") else (s.get("pred") or {}).get(trait),
                        (s.get("true") or {}).get(trait),
                    )
                    for s in sel
                ],
                dtype=float,
            )
            vals = vals[np.isfinite(vals)]
            out[trait][b] = float(vals.mean()) if len(vals) else None
            counts[trait][b] = len(vals)
    out["n"] = counts
    return out


def _samples(tree: RootTree, step: float):
    """Return points every ``step`` along the tree's polylines, with radius and segment length."""
    a, b, rad, _ = tree.segments()
    if len(a) == 0:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0)
    seg = b - a
    ln = np.linalg.norm(seg, axis=1)
    n = np.maximum(1, np.ceil(ln / step).astype(int))
    idx = np.repeat(np.arange(len(a)), n)
    frac = (np.concatenate([np.arange(k) for k in n]) + 0.5) / n[idx]
    pts = a[idx] + frac[:, None] * seg[idx]
    return pts, rad[idx], (ln / n)[idx]


def precision_recall(pred: RootTree, truth: RootTree, min_tolerance: float = 0.0):
    """Return (precision, recall) of a skeleton against the true centre lines.

    Tolerance is 2x the local true radius (at least ``min_tolerance``, e.g. the scanner
    resolution, so a root thinner than a pixel still has a tolerance).
    """
    tr = np.concatenate([r.radii for r in truth.roots]) if truth.roots else np.zeros(1)
    step = max(float(np.median(tr)) * 0.5, 1e-9)
    tp, trad, tlen = _samples(truth, step)
    pp, _, plen = _samples(pred, step)
    if len(tp) == 0 or len(pp) == 0:
        return 0.0, 0.0
    tol_t = np.maximum(2.0 * trad, min_tolerance)
    d, i = cKDTree(tp).query(pp, workers=kd_workers())
    precision = float(plen[d <= tol_t[i]].sum() / plen.sum())
    d2, _ = cKDTree(pp).query(tp, workers=kd_workers())
    recall = float(tlen[d2 <= tol_t].sum() / tlen.sum())
    return precision, recall


@dataclass
class ScanScore:
    """One method on one scan: its traits, the truth's, and the derived scores."""

    plant_id: str
    method: str
    bucket: str
    seconds: float
    pred: dict
    true: dict
    precision: float = float("nan")
    recall: float = float("nan")
    error: str | None = None
    extra: dict = field(default_factory=dict)
    container: str = "none"

    def scores(self) -> dict:
        if self.error:
            return {
                "rca": 0.0,
                "lra": 0.0,
                "tla": 0.0,
                "angle_mae_deg": float("nan"),
                "precision": 0.0,
                "recall": 0.0,
                "seconds": self.seconds,
            }
        pa, ta = self.pred["mean_branching_angle_deg"], self.true["mean_branching_angle_deg"]
        known = pa is not None and ta is not None and np.isfinite(pa) and np.isfinite(ta)
        ang = abs(pa - ta) if known else float("nan")
        return {
            "rca": accuracy(self.pred["root_count"], self.true["root_count"]),
            "lra": accuracy(self.pred["longest_root_length"], self.true["longest_root_length"]),
            "tla": accuracy(self.pred["total_length"], self.true["total_length"]),
            "angle_mae_deg": ang,
            "precision": self.precision,
            "recall": self.recall,
            "seconds": self.seconds,
        }


def own_config(method: str, resolution: float | None, config: SkeletonConfig | None = None) -> SkeletonConfig:
    """Return the settings rootscope's ``method`` runs with on a scan of that resolution:
    ``config`` (default ``SkeletonConfig()``) with the method and the scanner resolution."""
    cfg = config or SkeletonConfig()
    if method == "wlbc-learned":
        cfg, method = dataclasses.replace(cfg, provider="learned"), "wlbc"
    graph = dataclasses.replace(cfg.graph, visibility=dataclasses.replace(cfg.graph.visibility, resolution=resolution))
    contraction = cfg.contraction if method == cfg.method else None
    return dataclasses.replace(cfg, method=method, contraction=contraction, graph=graph)


def run_own_method(
    method: str, scan: Path, resolution: float, config: SkeletonConfig | None = None, stages: Stages | None = None
):
    """Return (RootTree, seconds) of rootscope's own ``wlbc`` or ``lbc`` on a scan."""
    t0 = time.perf_counter()
    sk = skeletonize(read_point_cloud(scan), own_config(method, resolution, config), stages=stages)
    return sk.tree, time.perf_counter() - t0


def score_scan(
    dataset: Path,
    row: dict,
    method: str,
    peer_workdir: Path | None = None,
    timeout: float = 900.0,
    config: SkeletonConfig | None = None,
    stages: Stages | None = None,
) -> ScanScore:
    """Return the ScanScore of one method on one manifest row (errors are recorded, not raised)."""
    plant_dir = dataset / row["plant_id"]
    truth, true_tree, res = load_truth(plant_dir)
    bucket_name = bucket(int(truth["root_count"]))
    container = row.get("container") or "none"
    scan = dataset / row["scan"]
    t0 = time.perf_counter()
    try:
        if method in OWN_METHODS:
            tree, secs = run_own_method(method, scan, res, config, stages)
        else:
            cloud = read_point_cloud(scan)
            wd = Path(peer_workdir or (dataset / ".peers")) / method / row["plant_id"]
            wd.mkdir(parents=True, exist_ok=True)
            pr = PEERS[method].run(cloud.points, cloud.units, up=(0.0, 0.0, 1.0), workdir=wd, timeout=timeout)
            tree, secs = pr.tree, pr.seconds
        pred = compute_traits(tree).to_dict()
        p, r = precision_recall(tree, true_tree, min_tolerance=res)
        return ScanScore(row["plant_id"], method, bucket_name, secs, pred, truth, p, r, container=container)
    except Exception as e:  # one failed scan never stops the benchmark; it scores zero
        return ScanScore(
            row["plant_id"],
            method,
            bucket_name,
            time.perf_counter() - t0,
            {},
            truth,
            error=f"{type(e).__name__}: {e}",
            container=container,
        )


def aggregate(scores: list) -> dict:
    """Return {metric: {bucket: mean}} plus n per bucket for one method's ScanScores."""
    out: dict[str, Any] = {m: {} for m in METRICS}
    n: dict[str, int] = {}
    for b in BUCKETS:
        sel = [s for s in scores if b == "all" or s.bucket == b]
        n[b] = len(sel)
        for m in METRICS:
            vals = np.array([s.scores()[m] for s in sel], dtype=float)
            vals = vals[np.isfinite(vals)]
            out[m][b] = float(vals.mean()) if len(vals) else None
    out["n"] = n
    out["failures"] = [{"plant_id": s.plant_id, "error": s.error} for s in scores if s.error]
    return out


def evaluate_skeleton(
    dataset,
    split: str = "test",
    methods=("wlbc", "lbc"),
    workers: int = 1,
    limit: int | None = None,
    progress: Callable | None = None,
    timeout: float = 900.0,
    config: SkeletonConfig | None = None,
    stages: Stages | None = None,
    containers=None,
) -> dict:
    """Return the benchmark report (JSON-ready dict) of ``methods`` on one split of a data set.

    ``containers`` (names) keeps only the plants grown in those containers (``none``: the
    plants without one, Table I's composition); None keeps every plant.

    rootscope's own methods run with ``config`` (default ``SkeletonConfig()``; each scan's
    resolution from its truth.json) and ``stages``; the report records the settings
    (``settings``: per own method, with the resolution left to each scan).
    """
    dataset = Path(dataset)
    rows = [r for r in read_manifest(dataset) if split == "all" or r["split"] == split]
    if containers is not None:
        rows = [r for r in rows if r["container"] in set(containers)]
    if not rows:
        where = f" grown in {', '.join(containers)}" if containers is not None else ""
        raise RootscopeError(f"no plants{where} in split {split!r}", dataset)
    rows = rows[:limit] if limit else rows
    for m in methods:
        if m not in OWN_METHODS and m not in PEERS:
            raise RootscopeError(f"unknown method {m!r}; valid: {', '.join(OWN_METHODS + tuple(PEERS))}")
        if m in PEERS and not PEERS[m].available():
            raise RootscopeError(f"peer {m!r} is not installed; run benchmarks/peers/install.sh")
    jobs = [(m, r) for m in methods for r in rows]
    results: list = []
    if workers > 1:
        # a process per worker already: each k-d tree query gets the cores left to it
        share = worker_share(workers)
        with ProcessPoolExecutor(max_workers=workers, initializer=set_kd_workers, initargs=(share,)) as ex:
            futs = {
                ex.submit(score_scan, dataset, r, m, None, timeout, config, stages): i for i, (m, r) in enumerate(jobs)
            }
            done: dict = {}
            for f in as_completed(futs):
                done[futs[f]] = f.result()
                if progress:
                    progress(done[futs[f]])
        # job order, not finishing order: the report (and the float sums of its means) must
        # not depend on which worker was faster
        results = [done[i] for i in range(len(jobs))]
    else:
        for m, r in jobs:
            results.append(score_scan(dataset, r, m, None, timeout, config, stages))
            if progress:
                progress(results[-1])
    report: dict[str, Any] = {
        "dataset": str(dataset),
        "split": split,
        "containers": sorted(containers) if containers is not None else "all",
        "n_scans": len(rows),
        "definitions": DEFINITIONS,
        "settings": {m: own_config(m, None, config).to_dict() for m in methods if m in OWN_METHODS},
        "methods": {m: aggregate([s for s in results if s.method == m]) for m in methods},
        "per_scan": [
            dict(
                plant_id=s.plant_id,
                method=s.method,
                bucket=s.bucket,
                container=s.container,
                **s.scores(),
                pred_root_count=s.pred.get("root_count"),
                true_root_count=s.true.get("root_count"),
                error=s.error,
                pred={k: s.pred.get(k) for k in TRAIT_TOLERANCES},
                true={k: s.true.get(k) for k in TRAIT_TOLERANCES},
            )
            for s in results
        ],
    }
    per_scan: list[dict] = report["per_scan"]
    by_method: dict[str, dict] = report["methods"]
    for m in methods:
        by_method[m]["within"] = within_shares([s for s in per_scan if s["method"] == m])
        # the container slice's own rows (and those grown without one: "none")
        boxes = sorted({s.container for s in results if s.method == m})
        if boxes != ["none"]:
            by_method[m]["by_container"] = {
                b: {
                    **aggregate([s for s in results if s.method == m and s.container == b]),
                    "within": within_shares([s for s in per_scan if s["method"] == m and s["container"] == b]),
                }
                for b in boxes
            }
    return report


def _f(v, digits=2):
    return "-" if v is None else f"{v:.{digits}f}"


def markdown_report(report: dict, command: str = "", machine: str = "") -> str:
    """Return the report as markdown: the paper's Table I layout, then the full table."""
    lines = []
    if command:
        lines.append(f"Command: `{command}`  ")
    if machine:
        lines.append(f"Machine: {machine}  ")
    lines.append(f"Data: `{report['dataset']}`, split `{report['split']}`, {report['n_scans']} scans\n")
    m0 = next(iter(report["methods"].values()))
    lines.append(
        f"Table I layout (RCA/LRA by true root count; n = {m0['n']['lt100']} plants < 100 roots, "
        f"{m0['n']['100to500']} plants 100-500 roots):\n"
    )
    lines.append("| Model | RCA (<100) | LRA (<100) | RCA (100-500) | LRA (100-500) |")
    lines.append("|---|---:|---:|---:|---:|")
    for name, m in report["methods"].items():
        lines.append(
            f"| {name} | {_f(m['rca']['lt100'])} | {_f(m['lra']['lt100'])} | "
            f"{_f(m['rca']['100to500'])} | {_f(m['lra']['100to500'])} |"
        )
    lines.append("\nAll metrics (all scans):\n")
    lines.append("| Model | RCA | LRA | TLA | angle MAE (deg) | precision | recall | s / scan | failures |")
    lines.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, m in report["methods"].items():
        lines.append(
            f"| {name} | {_f(m['rca']['all'])} | {_f(m['lra']['all'])} | {_f(m['tla']['all'])} | "
            f"{_f(m['angle_mae_deg']['all'], 1)} | {_f(m['precision']['all'])} | "
            f"{_f(m['recall']['all'])} | {_f(m['seconds']['all'])} | {len(m['failures'])} |"
        )
    if any("by_container" in m for m in report["methods"].values()):
        lines.append("\n" + container_markdown(report))
    if all("within" in m for m in report["methods"].values()):
        lines.append("\n" + within_markdown(report))
    lines.append("\nDefinitions:\n")
    lines += [f"- {d}" for d in report["definitions"]]
    if "speed" in report:
        lines.append("\n" + speed_markdown(report["speed"]))
    return "\n".join(lines) + "\n"


#: column titles of the per-trait table
_TRAIT_TITLES = {
    "root_count": "count",
    "total_length": "total length",
    "longest_root_length": "longest root",
    "depth": "depth",
    "max_depth": "max depth",
    "width": "width",
    "mean_branching_angle_deg": "angle (5 deg)",
    "root_density": "density",
    "mean_radius": "mean radius",
    "convex_hull_volume": "hull volume",
}
_BUCKET_TITLES = {"lt100": "< 100", "100to500": "100-500", "all": "all"}


def container_markdown(report: dict) -> str:
    """Return the rows per container (``none``: grown without one) of each method."""
    lines = [
        "By container (RCA/LRA by true root count; TLA and the shares within 10 % over all scans):\n",
        "| Model | container | n | RCA (<100) | LRA (<100) | RCA (100-500) | LRA (100-500) | TLA "
        "| count within 10 % | longest within 10 % |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, m in report["methods"].items():
        for box, a in m.get("by_container", {}).items():
            lines.append(
                f"| {name} | {box} | {a['n']['all']} | {_f(a['rca']['lt100'])} | {_f(a['lra']['lt100'])} | "
                f"{_f(a['rca']['100to500'])} | {_f(a['lra']['100to500'])} | {_f(a['tla']['all'])} | "
                f"{_f(a['within']['root_count']['all'])} | {_f(a['within']['longest_root_length']['all'])} |"
            )
    return "\n".join(lines)


def within_markdown(report: dict) -> str:
    """Return the per-trait table: share of plants within 10 % (angles 5 degrees), per bucket."""
    traits = list(TRAIT_TOLERANCES)
    lines = [
        "Share of plants within 10 % of the truth (branching angle: within 5 degrees), per trait:\n",
        "| Model | roots | " + " | ".join(_TRAIT_TITLES[t] for t in traits) + " |",
        "|---|---|" + "---:|" * len(traits),
    ]
    for name, m in report["methods"].items():
        for b in BUCKETS:
            if not m["n"].get(b):
                continue
            cells = " | ".join(_f(m["within"][t][b]) for t in traits)
            lines.append(f"| {name} | {_BUCKET_TITLES[b]} (n = {m['n'][b]}) | {cells} |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- speed


def resample(points: np.ndarray, n: int, rng) -> np.ndarray:
    """Return n points: a random subset, or the cloud plus jittered copies when n is larger."""
    if n <= len(points):
        return points[rng.choice(len(points), n, replace=False)]
    extra = points[rng.integers(0, len(points), n - len(points))]
    nn = cKDTree(points).query(points[:1000], k=2)[0][:, 1]
    jitter = rng.normal(scale=0.3 * float(np.median(nn)), size=extra.shape)
    return np.vstack([points, extra + jitter])


def speed_test(
    scan: Path,
    methods,
    sizes=(10_000, 30_000, 100_000, 300_000),
    workdir: Path | None = None,
    timeout: float = 900.0,
    progress: Callable | None = None,
) -> dict:
    """Return seconds per method and size on one scan resampled to each size, and ratios to wlbc."""
    cloud = read_point_cloud(scan)
    rng = np.random.default_rng(0)
    wd = Path(workdir or Path(scan).parent / ".speed")
    wd.mkdir(parents=True, exist_ok=True)
    table: dict = {m: {} for m in methods}
    for n in sizes:
        pts = resample(cloud.points, n, rng)
        path = wd / f"speed_{n}.ply"
        write_point_cloud_ply(pts, path, units=cloud.units)
        for m in methods:
            try:
                if m in OWN_METHODS:
                    _, secs = run_own_method(m, path, 0.0)
                else:
                    secs = PEERS[m].run(pts, cloud.units, workdir=wd / m / str(n), timeout=timeout).seconds
            except Exception as e:
                secs = None
                table[m][f"{n}_error"] = f"{type(e).__name__}: {e}"
            table[m][str(n)] = secs
            if progress:
                progress(m, n, secs)
    ratios = {
        m: {
            str(n): (
                table[m][str(n)] / table["wlbc"][str(n)]
                if table[m].get(str(n)) and table.get("wlbc", {}).get(str(n))
                else None
            )
            for n in sizes
        }
        for m in methods
    }
    return {"scan": str(scan), "sizes": list(sizes), "seconds": table, "ratio_to_wlbc": ratios}


def speed_markdown(speed: dict) -> str:
    """Return the speed table as markdown (seconds, and x times rootscope's wlbc)."""
    sizes = speed["sizes"]
    head = "| Model | " + " | ".join(f"{n:,} pts" for n in sizes) + " |"
    lines = [
        f"Speed on `{speed['scan']}` resampled (seconds, and ratio to wlbc measured in the same run):\n",
        head,
        "|---|" + "---:|" * len(sizes),
    ]
    for m, row in speed["seconds"].items():
        cells = []
        for n in sizes:
            s, r = row.get(str(n)), speed["ratio_to_wlbc"][m].get(str(n))
            cells.append("failed" if s is None else (f"{s:.2f} s" + (f" ({r:.1f}x)" if r and m != "wlbc" else "")))
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def failure_plots(dataset, report: dict, out_dir, k: int = 3) -> list:
    """Write truth-versus-skeleton pictures of each method's k worst scans (by RCA); return paths."""
    dataset, out = Path(dataset), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = {r["plant_id"]: r for r in read_manifest(dataset)}
    written = []
    for method in report["methods"]:
        scans = sorted(
            (s for s in report["per_scan"] if s["method"] == method and not s["error"]),
            key=lambda s: (s["rca"], s["lra"]),
        )[:k]
        for s in scans:
            row = rows[s["plant_id"]]
            _, true_tree, res = load_truth(dataset / row["plant_id"])
            if method in OWN_METHODS:
                tree, _ = run_own_method(method, dataset / row["scan"], res)
            else:
                cloud = read_point_cloud(dataset / row["scan"])
                tree = PEERS[method].run(cloud.points, cloud.units, workdir=out / ".work" / method).tree
            path = out / f"{method}_{row['plant_id']}.png"
            render_tree_pair_png(
                true_tree,
                tree,
                path,
                titles=(
                    f"truth: {s['true_root_count']} roots",
                    f"{method}: {s['pred_root_count']} roots, RCA {s['rca']:.2f}, LRA {s['lra']:.2f}",
                ),
            )
            written.append(path)
    return written
