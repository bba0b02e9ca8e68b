"""rootscope: 3D plant root phenotyping from point clouds.

A scan goes in; out come a skeleton graph, the root tree decomposed into individual
roots, a table of traits and RSML::

    import rootscope
    cloud = rootscope.load("scan.ply", units="mm")
    sk = rootscope.skeletonize(cloud)
    print(sk.traits.root_count, sk.traits.total_length, sk.traits.units)
    rootscope.write_outputs(sk, "out/")          # .rsml .skeleton.ply .traits.json .roots.csv .png
    t = rootscope.traits("traced.rsml")          # traits of a traced root system
"""

from __future__ import annotations

from .api import load, load_tree, skeletonize, traits, write_outputs
from .errors import RootscopeError
from .skeleton import Skeleton, SkeletonConfig, Stages, Traits, compute_traits, per_root_table, with_settings
from .types import Contraction, PointCloud, Root, RootTree, SkeletonGraph
from .units import Units
from .version import __version__

__all__ = [
    "Contraction",
    "PointCloud",
    "Root",
    "RootTree",
    "RootscopeError",
    "Skeleton",
    "SkeletonConfig",
    "SkeletonGraph",
    "Stages",
    "Traits",
    "compute_traits",
    "load",
    "load_tree",
    "Units",
    "__version__",
    "per_root_table",
    "skeletonize",
    "traits",
    "with_settings",
    "write_outputs",
]
