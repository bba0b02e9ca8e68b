"""The whole skeleton path: clean -> directions/density -> W-LBC -> graph -> roots -> traits."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import RootscopeError
from ..types import Contraction, PointCloud, RootTree, SkeletonGraph
from .config import SkeletonConfig
from .directions import get_provider
from .graph import build_skeleton_graph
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
    )
