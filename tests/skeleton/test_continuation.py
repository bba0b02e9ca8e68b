"""Known answers for continuation by radius (issue 16) on scanned tube surfaces, the whole path.

A primary (radius 1 mm) that turns 70 degrees at a pot floor keeps going past a thin
lateral that leaves there straighter; a thin lateral 3 mm above the primary's tip, whose
stub the spur rule prunes, does not take the primary over. Each compares the radius rules
(``RootsConfig.thin_ratio``, ``split_ratio``) with the direction-then-length rule alone.
"""

import numpy as np
import pytest

from rootscope import skeletonize, synthetic
from rootscope.skeleton.config import RootsConfig, SkeletonConfig, WLBCConfig
from rootscope.skeleton.traits import compute_traits
from rootscope.types import PointCloud, Root, RootTree

RADIUS = RootsConfig(thin_ratio=0.6, bend_max_deg=90.0)
SPLIT = RootsConfig(split_ratio=0.6)


def _down(deg, sign=1.0):
    t = np.radians(deg)
    return np.array([sign * np.sin(t), 0.0, -np.cos(t)])


def floor_bend():
    """60 mm down, a 70 degree turn at the floor, 40 mm along it; a 0.35 mm lateral of 30 mm
    leaves at the bend 15 degrees off the way down."""
    a = synthetic.polyline([0, 0, 0], [0, 0, -1], 60, 1.0)
    b = synthetic.polyline(a[-1], _down(70), 40, 1.0)
    p = np.vstack([a, b[1:]])
    lat = synthetic.polyline(p[60], _down(15, -1.0), 30, 1.0)
    return RootTree(
        [Root(0, p, np.full(len(p), 1.0)), Root(1, lat, np.full(len(lat), 0.35), parent=0, parent_node=60, order=2)],
        units="mm",
    )


def tip_lateral():
    """A 60 mm primary of radius 0.5 mm and a 0.2 mm lateral of 40 mm leaving 3 mm above its tip, 20 degrees off."""
    p = synthetic.polyline([0, 0, 0], [0, 0, -1], 60, 0.5)
    lat = synthetic.polyline(p[114], _down(20), 40, 0.5)
    return RootTree(
        [Root(0, p, np.full(len(p), 0.5)), Root(1, lat, np.full(len(lat), 0.2), parent=0, parent_node=114, order=2)],
        units="mm",
    )


def _run(tree, roots_cfg, density):
    pts = synthetic.sample_tube_surface(tree, density=density, noise=0.03, rng=0)
    # the contraction these rules were built on: with the default neighbour reach (1.5) the
    # primary's 3 mm tip stub is no longer pruned, and the split rule (off by default) leaves
    # it as a third root hanging from the lateral (59.5 mm longest, 3 roots of 2)
    cfg = SkeletonConfig(roots=roots_cfg, contraction=WLBCConfig(reach=0.0))
    return skeletonize(PointCloud(pts, units="mm"), cfg).traits


@pytest.mark.parametrize(
    "shape, cfg, density", [(floor_bend, RADIUS, 3.0), (tip_lateral, SPLIT, 6.0)], ids=["floor_bend", "tip_lateral"]
)
def test_the_primary_keeps_its_length_with_the_radius_rules(shape, cfg, density):
    tree = shape()
    truth = compute_traits(tree)
    got = _run(tree, cfg, density)
    assert got.root_count == truth.root_count == 2
    assert abs(got.longest_root_length / truth.longest_root_length - 1) <= 0.05
    # by direction and length alone the lateral takes over (the primary ends at the floor,
    # or runs on into the lateral)
    old = _run(tree, RootsConfig(), density)
    assert abs(old.longest_root_length / truth.longest_root_length - 1) > 0.08
