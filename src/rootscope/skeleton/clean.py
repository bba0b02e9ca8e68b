"""Point-cloud cleaning: outlier removal, voxel downsampling, connected components.

The hot paths are vectorised (``scipy.spatial.cKDTree`` queried on all cores, see ``threads``,
integer voxel keys + ``np.bincount``) so that :func:`clean` handles a 1M-point cloud
in a few seconds on two cores.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..errors import RootscopeError
from ..types import PointCloud
from .config import MIN_POINTS, CleanConfig
from .threads import kd_workers

__all__ = [
    "CleanResult",
    "statistical_outlier_removal",
    "voxel_downsample",
    "downsample_to_count",
    "largest_component",
    "clean",
]


def _as_points(points) -> np.ndarray:
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        p = p.reshape(-1, 3)
    return p


def _tree(points: np.ndarray) -> cKDTree:
    # An unbalanced, non-compact tree builds ~30 % faster and queries just as well.
    return cKDTree(points, leafsize=32, balanced_tree=False, compact_nodes=False)


def _knn_distances(points: np.ndarray, k: int):
    """Mean distance to the k nearest neighbours (self excluded) and nearest-neighbour
    distance, for every point, in input order.

    The query points are fed in the tree's own leaf order (a spatial sort) and the
    result is scattered back: this halves the query time on large, unordered clouds
    because neighbouring queries touch the same tree nodes.
    """
    n = len(points)
    k = int(min(k, n - 1))
    if k < 1:
        return np.zeros(n), np.zeros(n)
    tree = _tree(points)
    order = tree.indices
    mean = np.empty(n)
    nn = np.empty(n)
    # In blocks, so the (block, k+1) distance and index arrays stay ~50 MB each.
    step = max(1, 3_000_000 // (k + 1))
    for s in range(0, n, step):
        o = order[s : s + step]
        d, _ = tree.query(points[o], k=k + 1, workers=kd_workers())
        # Column 0 is the point itself (distance 0, or a duplicate at distance 0).
        mean[o] = d[:, 1:].mean(axis=1)
        nn[o] = d[:, 1]
    return mean, nn


def _sor_mask(mean_dist: np.ndarray, std_ratio: float) -> np.ndarray:
    mu = mean_dist.mean()
    sd = mean_dist.std()
    return mean_dist <= mu + std_ratio * sd


def statistical_outlier_removal(points, k: int = 16, std_ratio: float = 3.0) -> np.ndarray:
    """Boolean mask of the points to keep (True = inlier).

    For each point the mean distance to its ``k`` nearest neighbours is computed; a
    point is an outlier when that mean exceeds the global mean + ``std_ratio`` times
    the global standard deviation (the PCL / Open3D rule).
    """
    p = _as_points(points)
    if len(p) < 2:
        return np.ones(len(p), dtype=bool)
    if k < 1:
        raise RootscopeError(f"outlier k must be >= 1, got {k}")
    mean, _ = _knn_distances(p, k)
    return _sor_mask(mean, std_ratio)


# ---------------------------------------------------------------------------
# voxel grid


def _voxel_keys(points: np.ndarray, voxel_size: float, origin: np.ndarray) -> np.ndarray:
    """One int64 key per point identifying its voxel (mixed radix on the cell index)."""
    cell = np.floor((points - origin) / voxel_size).astype(np.int64)
    dims = cell.max(axis=0) + 1 if len(cell) else np.ones(3, dtype=np.int64)
    if float(dims[0]) * float(dims[1]) * float(dims[2]) < 2.0**62:
        return cell[:, 0] + dims[0] * (cell[:, 1] + dims[1] * cell[:, 2])
    # A grid too fine for one int64 key: number the distinct cells instead.
    _, key = np.unique(cell, axis=0, return_inverse=True)
    return key.reshape(-1).astype(np.int64)


def _check_voxel(voxel_size) -> float:
    v = float(voxel_size)
    if not np.isfinite(v) or v <= 0:
        raise RootscopeError(f"voxel size must be a positive number, got {voxel_size!r}")
    return v


def voxel_downsample(points, voxel_size: float):
    """Replace the points of each occupied voxel by their centroid.

    Returns ``(centroids (M, 3), labels (N,))`` where ``labels[i]`` is the row of
    ``centroids`` holding input point ``i``'s voxel. The grid is anchored at the
    minimum corner of the points.
    """
    p = _as_points(points)
    v = _check_voxel(voxel_size)
    if len(p) == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    keys = _voxel_keys(p, v, p.min(axis=0))
    _, labels = np.unique(keys, return_inverse=True)
    labels = labels.reshape(-1).astype(np.int64, copy=False)
    m = int(labels.max()) + 1
    counts = np.bincount(labels, minlength=m).astype(np.float64)
    cent = np.empty((m, 3))
    for j in range(3):
        cent[:, j] = np.bincount(labels, weights=p[:, j], minlength=m) / counts
    return cent, labels


def _voxel_count(points: np.ndarray, voxel_size: float, origin: np.ndarray) -> int:
    keys = np.sort(_voxel_keys(points, voxel_size, origin))
    return int(np.count_nonzero(np.diff(keys))) + 1


def downsample_to_count(points, target: int, tol: float = 0.1, *, spacing: float | None = None, max_iter: int = 16):
    """Voxel-downsample to roughly ``target`` points.

    Returns ``(centroids, labels, voxel_size)``. The voxel size is searched in
    log space: a secant step on log(count) vs log(voxel size) (starting from the
    slope of a surface, count ~ size^-2), safeguarded by bisection once the target is
    bracketed, until the count is within ``tol * target`` of ``target`` (or the
    closest size seen after ``max_iter`` tries). The start comes from ``spacing``
    (mean nearest-neighbour distance, if known) or from the bounding box.

    When ``len(points) <= target`` the points are returned unchanged with
    ``labels = arange(N)`` and ``voxel_size = 0.0``.
    """
    p = _as_points(points)
    n = len(p)
    target = int(target)
    if target < 1:
        raise RootscopeError(f"target point count must be >= 1, got {target}")
    if n <= target:
        return p.copy(), np.arange(n, dtype=np.int64), 0.0

    origin = p.min(axis=0)
    ext = p.max(axis=0) - origin
    diag = float(np.linalg.norm(ext))
    if diag == 0.0:  # all points coincide: one voxel
        return voxel_downsample(p, 1.0) + (1.0,)

    if spacing is not None and np.isfinite(spacing) and spacing > 0:
        v = float(spacing) * np.sqrt(n / target)  # surface: count ~ area / v^2
    else:
        big = np.sort(ext)[::-1]
        # volume of the bounding box over the target count, with flat boxes handled
        if big[2] > diag * 1e-6:
            v = float(np.prod(big) / target) ** (1.0 / 3.0)
        elif big[1] > diag * 1e-6:
            v = float(big[0] * big[1] / target) ** 0.5
        else:
            v = big[0] / target
    v = max(v, diag * 1e-9)

    lt = np.log(target)
    lo = None  # (log v, log count) with count > target  (voxels too small)
    hi = None  # (log v, log count) with count < target  (voxels too large)
    prev = None
    best = None  # (|count - target|, v)
    slope = 2.0
    lv = np.log(v)
    if max_iter < 1:
        raise RootscopeError(f"max_iter must be >= 1, got {max_iter}")
    for _ in range(max_iter):
        v = float(np.exp(lv))
        c = _voxel_count(p, v, origin)
        err = abs(c - target)
        if best is None or err < best[0]:
            best = (err, v)
        if err <= tol * target:
            break
        lc = np.log(c)
        if c > target:
            if lo is None or lv > lo[0]:
                lo = (lv, lc)
        elif hi is None or lv < hi[0]:
            hi = (lv, lc)
        if prev is not None and prev[0] != lv and prev[1] != lc:
            slope = float(np.clip(-(lc - prev[1]) / (lv - prev[0]), 0.3, 4.0))
        prev = (lv, lc)
        nxt = lv + (lc - lt) / slope
        if lo is not None and hi is not None:
            a, b = lo[0], hi[0]
            if not (min(a, b) < nxt < max(a, b)) or abs(b - a) < 1e-12:
                nxt = 0.5 * (a + b)
            else:  # keep at least a quarter of the bracket away from its ends
                w = abs(b - a)
                nxt = float(np.clip(nxt, min(a, b) + 0.1 * w, max(a, b) - 0.1 * w))
        lv = nxt
    assert best is not None  # set on the first of max_iter >= 1 tries
    v = best[1]
    cent, labels = voxel_downsample(p, v)
    return cent, labels, v


# ---------------------------------------------------------------------------
# connectivity


def largest_component(points, radius: float) -> np.ndarray:
    """Mask of the points in the largest connected component of the radius graph
    (points closer than ``radius`` are linked).

    Meant for the downsampled cloud (~10^4-10^5 points): the pair list grows with
    N times the neighbours within ``radius``, so run it after
    :func:`downsample_to_count`, with ``radius`` a few voxel sizes.
    """
    p = _as_points(points)
    n = len(p)
    r = float(radius)
    if not np.isfinite(r) or r <= 0:
        raise RootscopeError(f"component radius must be a positive number, got {radius!r}")
    if n <= 1:
        return np.ones(n, dtype=bool)
    pairs = cKDTree(p).query_pairs(r, output_type="ndarray")
    if len(pairs) == 0:
        mask = np.zeros(n, dtype=bool)
        mask[0] = True
        return mask
    g = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    return lab == np.argmax(np.bincount(lab))


# ---------------------------------------------------------------------------
# the whole step


@dataclass
class CleanResult:
    """What :func:`clean` produced.

    ``points``: the downsampled, cleaned cloud (voxel centroids).
    ``inliers``: the original points kept (outlier removal, and the largest-component
    filter when it ran), in input order.
    ``labels``: for each row of ``inliers``, the row of ``points`` it was merged into.
    ``voxel_size``: the voxel edge used; when no downsampling was needed, the mean
    nearest-neighbour spacing of the inliers, so it is always a usable length scale.
    """

    points: np.ndarray
    inliers: np.ndarray
    voxel_size: float
    n_input: int
    n_outliers: int
    n_output: int
    labels: np.ndarray | None = None
    units: str = "unknown"


def clean(cloud: PointCloud, cfg: CleanConfig | None = None) -> CleanResult:
    """Return the cloud without outliers, voxel-downsampled to about ``cfg.target_points``
    points and, with ``cfg.keep_largest``, only its largest connected piece.

    Non-finite points count as outliers. Raises :class:`RootscopeError` when fewer than
    ``MIN_POINTS`` (10) points remain.
    """
    cfg = cfg or CleanConfig()
    target_points, outlier_k, outlier_std = cfg.target_points, cfg.outlier_k, cfg.outlier_std
    if isinstance(cloud, PointCloud):
        pts, units, src = cloud.points, cloud.units, cloud.source
    else:
        pts, units, src = _as_points(cloud), "unknown", None
    n_input = len(pts)
    if n_input < MIN_POINTS:
        raise RootscopeError(f"the cloud has {n_input} points; at least {MIN_POINTS} are needed", src)
    if target_points is None or int(target_points) < MIN_POINTS:
        raise RootscopeError(f"target_points must be at least {MIN_POINTS}, got {target_points}")
    if outlier_k < 1:
        raise RootscopeError(f"outlier k must be >= 1, got {outlier_k}")

    finite = np.isfinite(pts).all(axis=1)
    p = pts if finite.all() else pts[finite]
    if len(p) < MIN_POINTS:
        raise RootscopeError(f"only {len(p)} finite points; at least {MIN_POINTS} are needed", src)

    mean, nn = _knn_distances(p, outlier_k)
    keep = _sor_mask(mean, outlier_std)
    inliers = p[keep]
    nn_in = nn[keep]
    n_outliers = n_input - len(inliers)
    if len(inliers) < MIN_POINTS:
        raise RootscopeError(
            f"only {len(inliers)} points left after outlier removal; at least {MIN_POINTS} are needed", src
        )

    spacing = float(nn_in.mean()) if len(nn_in) else None
    cent, labels, vs = downsample_to_count(inliers, int(target_points), spacing=spacing)
    if vs == 0.0:
        vs = (
            spacing
            if spacing and spacing > 0
            else float(np.linalg.norm(np.ptp(inliers, axis=0)) / max(len(inliers), 1))
        )

    if cfg.keep_largest and len(cent) > 1:
        radius = 3.0 * vs if cfg.component_radius is None else float(cfg.component_radius)
        cmask = largest_component(cent, radius)
        if not cmask.all():
            remap = np.full(len(cent), -1, dtype=np.int64)
            remap[cmask] = np.arange(int(cmask.sum()))
            keep_in = cmask[labels]
            inliers = inliers[keep_in]
            labels = remap[labels[keep_in]]
            cent = cent[cmask]

    if len(cent) < MIN_POINTS:
        raise RootscopeError(f"only {len(cent)} points left after cleaning; at least {MIN_POINTS} are needed", src)
    return CleanResult(
        points=cent,
        inliers=inliers,
        voxel_size=float(vs),
        n_input=n_input,
        n_outliers=int(n_outliers),
        n_output=len(cent),
        labels=labels,
        units=units,
    )
