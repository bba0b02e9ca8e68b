"""The whole skeleton path: clean -> directions/density -> W-LBC -> graph -> roots -> traits."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import RootscopeError, warn
from ..types import Contraction, PointCloud, RootTree, SkeletonGraph
from .config import SkeletonConfig
from .directions import get_provider
from .graph import build_skeleton_graph
from .plausibility import Plausibility, plausibility
from .stages import Stages
from .traits import Traits


@dataclass
class Skeleton:
    """Everything ``skeletonize`` made: the stages' typed results, timings and the settings.

    ``config`` is the resolved ``SkeletonConfig`` the skeleton was made with (the
    contraction settings filled in), so a result carries what made it.
    """

    cloud: PointCloud
    points: np.ndarray  # cleaned, downsampled input of the contraction
    contraction: Contraction
    graph: SkeletonGraph
    tree: RootTree
    traits: Traits
    voxel_size: float
    n_outliers: int
    seconds: dict
    config: SkeletonConfig = field(default_factory=SkeletonConfig)
    debug: dict = field(default_factory=dict)
    plausibility: Plausibility | None = None

    @property
    def resolution(self) -> float:
        """The scanner resolution the visibility rule used: the setting, else the voxel size."""
        res = self.config.graph.visibility.resolution
        return float(self.voxel_size if res is None else res)


def skeletonize(
    cloud: PointCloud, config: SkeletonConfig | None = None, *, stages: Stages | None = None, debug: bool = False
) -> Skeleton:
    """Return the Skeleton (graph, root tree, traits) of a point cloud.

    ``stages`` replaces stage functions (see ``skeleton.stages``); ``debug`` keeps the
    unpruned tree and what pruning removed in ``Skeleton.debug``.
    """
    cfg = (config or SkeletonConfig()).resolved()
    st = stages or Stages()
    up = np.asarray(cfg.up, dtype=np.float64)
    if up.shape != (3,) or not np.isfinite(up).all() or np.linalg.norm(up) == 0:
        raise RootscopeError(f"--up must be a non-zero 3-vector, got {cfg.up!r}")
    up = up / np.linalg.norm(up)
    _check_settings(cfg, cloud)
    secs = {}
    t0 = time.perf_counter()
    cr = st.clean(cloud, cfg.clean)
    secs["clean"] = time.perf_counter() - t0
    pts = cr.points
    t0 = time.perf_counter()
    con = st.contract(pts, cfg.contraction, get_provider(cfg.provider))
    secs["contract"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    dbg: dict | None = {} if debug else None
    graph = build_skeleton_graph(
        con, up, cfg.graph, base_point=cfg.base_point, resolution=cr.voxel_size, stages=st, debug=dbg
    )
    secs["graph"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    tree = st.roots(graph, cloud.units, up, cfg.roots)
    tree.source = cloud.source
    traits = st.traits(tree, cfg.traits)
    secs["traits"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    verdict = plausibility(tree, traits, con, pts, cr.voxel_size, _extent(cloud.points))
    secs["plausibility"] = time.perf_counter() - t0
    if verdict.reasons:
        warn(f"{verdict.verdict}: " + "; ".join(verdict.reasons) + "; the traits are probably wrong", cloud.source)
    return Skeleton(
        cloud=cloud,
        points=pts,
        contraction=con,
        graph=graph,
        tree=tree,
        traits=traits,
        voxel_size=cr.voxel_size,
        n_outliers=cr.n_outliers,
        seconds=secs,
        config=cfg,
        debug=dbg or {},
        plausibility=verdict,
    )


def _extent(points: np.ndarray) -> float:
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) if len(points) else 0.0


def _check_settings(cfg: SkeletonConfig, cloud: PointCloud) -> None:
    """Raise RootscopeError for a setting no cloud can use: a negative or non-finite
    resolution or root-length floor, a base point farther outside the cloud's box than the
    box is big."""
    res = cfg.graph.visibility.resolution
    if res is not None and not (np.isfinite(res) and res >= 0):  # 0: no resolution term (a data set without one)
        raise RootscopeError(f"the resolution must be a length >= 0 (--resolution: > 0), got {res!r}")
    floor = cfg.graph.visibility.min_root_length
    if not (np.isfinite(floor) and floor >= 0):
        raise RootscopeError(f"--min-root-length must be a length >= 0, got {floor!r}")
    if cfg.base_point is not None:
        bp = np.asarray(cfg.base_point, dtype=np.float64)
        if bp.shape != (3,) or not np.isfinite(bp).all():
            raise RootscopeError(f"--base-point must be three finite numbers, got {cfg.base_point!r}")
        lo, hi = cloud.points.min(axis=0), cloud.points.max(axis=0)
        size = float(np.linalg.norm(hi - lo))
        outside = float(np.linalg.norm(bp - np.clip(bp, lo, hi)))
        if outside > size:
            box = ", ".join(f"{a:g}..{b:g}" for a, b in zip(lo, hi, strict=True))
            raise RootscopeError(
                f"--base-point {tuple(float(v) for v in bp)} is {outside:.4g} {cloud.units} outside the cloud's "
                f"bounding box (x, y, z: {box}), more than the box's size {size:.4g}",
                cloud.source,
            )
