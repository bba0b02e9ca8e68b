"""The skeleton path, one module per stage; ``skeletonize`` runs them all.

======================= ==============================================================
module                  stage
======================= ==============================================================
``config``              every setting, as nested dataclasses (``SkeletonConfig``)
``clean``               outlier removal, voxel downsampling, largest component
``directions``          per-point direction t_i and density index rho_i (providers)
``contract``            W-LBC contraction (paper eqs. 1-6)
``nodes``, ``edges``    skeleton nodes; G_0, its MST and the gap reconnection
``base``                the base the tree is rooted at
``loops``               loops where roots touch, re-cut where a growth from the base meets
``prune``               smoothing, tip extension, spur pruning by the visibility rule
``crossings``           roots continued through a crossing
``graph``               the graph's steps in order (``build_skeleton_graph``)
``tree``                the rooted tree type the graph steps and the decomposition share
``roots``               decomposition into roots (parent/child, order), junction refinement
``traits``              whole-plant and per-root traits, the visibility rule
``stages``              the stage functions, and how to swap one (``Stages``)
``pipeline``            ``skeletonize``: the whole path, typed results, timings
======================= ==============================================================
"""

from .config import (
    BaseRule,
    CleanConfig,
    Crossings,
    GraphConfig,
    LoopCut,
    Pruning,
    RootsConfig,
    SkeletonConfig,
    TraitsConfig,
    Visibility,
    WLBCConfig,
    with_settings,
)
from .pipeline import Skeleton, skeletonize
from .stages import Stages
from .traits import Traits, compute_traits, per_root_table

__all__ = [
    "BaseRule",
    "CleanConfig",
    "Crossings",
    "GraphConfig",
    "LoopCut",
    "Pruning",
    "RootsConfig",
    "Skeleton",
    "SkeletonConfig",
    "Stages",
    "Traits",
    "TraitsConfig",
    "Visibility",
    "WLBCConfig",
    "compute_traits",
    "per_root_table",
    "skeletonize",
    "with_settings",
]
