"""The whole skeleton path: clean -> directions/density -> W-LBC -> graph -> roots -> traits."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .cleaning import clean
from .contraction import WLBCConfig, contract
from .directions import get_provider
from .errors import RootscopeError
from .graph import GraphConfig, build_skeleton_graph
from .roots import decompose, refine_junctions
from .traits import Traits, compute_traits
from .types import Contraction, PointCloud, RootTree, SkeletonGraph


@dataclass
class SkeletonConfig:
    """All settings of ``skeletonize``; each stage's own config documents its fields.

    Parameters
    ----------
    target_points : int, default 20000
        Voxel-downsample the cleaned cloud to about this many points before contraction.
    outlier_k, outlier_std : int, float, default 16, 3.0
        Statistical outlier removal (mean distance to k neighbours beyond mean + std x sd).
    keep_largest : bool, default False
        Keep only the largest connected piece of the cleaned cloud.
    up : sequence of 3 floats, default (0, 0, 1)
        Direction from the soil towards the shoot; the base is the highest point along it.
    base_point : sequence of 3 floats or None
        Use the skeleton node nearest to this point as the base instead.
    method : {"wlbc", "lbc"}, default "wlbc"
        W-LBC, or plain Laplacian contraction (Cao et al. 2010) for the ablation.
    provider : str, default "geometric"
        Source of t_i and rho_i.
    """

    target_points: int = 20000
    outlier_k: int = 16
    outlier_std: float = 3.0
    keep_largest: bool = False
    up: tuple = (0.0, 0.0, 1.0)
    base_point: Optional[tuple] = None
    method: str = "wlbc"
    provider: str = "geometric"
    contraction: Optional[WLBCConfig] = None
    graph: GraphConfig = field(default_factory=GraphConfig)


@dataclass
class Skeleton:
    """Everything ``skeletonize`` made: the stages' typed results and timings."""

    cloud: PointCloud
    points: np.ndarray  # cleaned, downsampled input of the contraction
    contraction: Contraction
    graph: SkeletonGraph
    tree: RootTree
    traits: Traits
    voxel_size: float
    n_outliers: int
    seconds: dict
    debug: dict = field(default_factory=dict)


def skeletonize(cloud: PointCloud, config: SkeletonConfig | None = None, *, debug: bool = False) -> Skeleton:
    """Return the Skeleton (graph, root tree, traits) of a point cloud."""
    cfg = config or SkeletonConfig()
    up = np.asarray(cfg.up, dtype=np.float64)
    if up.shape != (3,) or not np.isfinite(up).all() or np.linalg.norm(up) == 0:
        raise RootscopeError(f"--up must be a non-zero 3-vector, got {cfg.up!r}")
    up = up / np.linalg.norm(up)
    secs = {}
    t0 = time.perf_counter()
    cr = clean(cloud, target_points=cfg.target_points, outlier_k=cfg.outlier_k,
               outlier_std=cfg.outlier_std, keep_largest=cfg.keep_largest)
    secs["clean"] = time.perf_counter() - t0
    pts = cr.points
    if cfg.method not in ("wlbc", "lbc"):
        raise RootscopeError(f"unknown method {cfg.method!r}; valid: wlbc, lbc")
    ccfg = cfg.contraction or (WLBCConfig() if cfg.method == "wlbc" else WLBCConfig.lbc())
    t0 = time.perf_counter()
    con = contract(pts, ccfg, get_provider(cfg.provider))
    secs["contract"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    dbg = {} if debug else None
    graph = build_skeleton_graph(con.points, pts, con.pairs, con.spacing, up, cfg.graph,
                                 base_point=cfg.base_point, resolution=cr.voxel_size, debug=dbg)
    secs["graph"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    tree = refine_junctions(decompose(graph, units=cloud.units, up=up))
    tree.source = cloud.source
    traits = compute_traits(tree)
    secs["traits"] = time.perf_counter() - t0
    return Skeleton(cloud=cloud, points=pts, contraction=con, graph=graph, tree=tree, traits=traits,
                    voxel_size=cr.voxel_size, n_outliers=cr.n_outliers, seconds=secs, debug=dbg or {})
