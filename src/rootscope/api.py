"""The package's functions for users: load a scan or a tree, skeletonize, traits, outputs.

``rootscope`` re-exports them; they live here so that library modules (the batch runner)
can call them without importing the package's ``__init__``.
"""

from __future__ import annotations

from pathlib import Path

from .errors import warn
from .io import read_point_cloud, read_rsml
from .outputs import write_skeleton_outputs
from .skeleton import Skeleton, SkeletonConfig, Stages, Traits, compute_traits, with_settings
from .skeleton import skeletonize as _skeletonize
from .types import PointCloud, RootTree


def load(path, units: str | None = None) -> PointCloud:
    """Return the PointCloud in a PLY, PCD, XYZ/TXT/CSV, LAS/LAZ or NPY file."""
    return read_point_cloud(path, units=units)


def load_tree(path, units: str | None = None) -> RootTree:
    """Return the RootTree of an RSML file (SmartRoot, RootSystemTracker, CPlantBox...)."""
    tree = read_rsml(path)
    n = tree.metadata.get("plant_count", 1)
    if n > 1:
        warn(f"the file has {n} plants; this is the first (rootscope.io.read_rsml_plants reads them all)", path)
    if units:
        tree.units = units
    return tree


def skeletonize(
    cloud,
    config: SkeletonConfig | None = None,
    *,
    units: str | None = None,
    stages: Stages | None = None,
    debug: bool = False,
    **settings,
) -> Skeleton:
    """Return the Skeleton (graph, root tree, traits) of a PointCloud or a scan file.

    Keyword ``settings`` are fields of SkeletonConfig or of a config nested in it
    (``up=(0, 1, 0)``, ``target_points=30000``, ``resolution=0.05``; see
    ``rootscope.skeleton.config.with_settings``). ``stages`` swaps stage functions.
    ``directions="learned"`` (the CLI's ``--directions``) is ``provider="learned"``.
    """
    if "directions" in settings:
        settings["provider"] = settings.pop("directions")
    if not isinstance(cloud, PointCloud):
        cloud = load(cloud, units=units)
    elif units:
        cloud.units = units
    if settings:
        config = with_settings(config, **settings)
    return _skeletonize(cloud, config, stages=stages, debug=debug)


def traits(obj, units: str | None = None, config: SkeletonConfig | None = None) -> Traits:
    """Return the Traits of a Skeleton, a RootTree, an RSML file or a scan file."""
    if isinstance(obj, Skeleton):
        return obj.traits
    if isinstance(obj, RootTree):
        return compute_traits(obj)
    if Path(str(obj)).suffix.lower() == ".rsml":
        return compute_traits(load_tree(obj, units=units))
    return skeletonize(obj, config, units=units).traits


def write_outputs(sk: Skeleton, out_dir, stem: str | None = None, *, debug: bool = False) -> dict:
    """Write a Skeleton's RSML, skeleton PLY, traits JSON, per-root CSV and PNG; return the paths."""
    return write_skeleton_outputs(sk, out_dir, stem, debug=debug)
