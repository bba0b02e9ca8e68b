"""Angle between each provider's t_i and the true root axis on a generated root system.

    python benchmarks/experiments/learned_directions_axis.py [PROVIDER]   (default: learned)

A diagnostic only (the training never sees a truth): the same generated tap root system as
benchmarks/skeleton_speed.py at 100k points, cleaned to the contraction's input, each point's
true axis taken from the nearest centre-line segment; "thick" is the half of the points on the
thicker segments.
"""

import sys

import numpy as np
from scipy.spatial import cKDTree

from rootscope import synthetic
from rootscope.skeleton.clean import clean
from rootscope.skeleton.directions import GeometricProvider, get_provider, knn
from rootscope.types import PointCloud

model = sys.argv[1] if len(sys.argv) > 1 else "learned"
tree = synthetic.random_root_system(n_laterals=40, n_sub=3, depth=400.0, rng=5)
pts = clean(PointCloud(synthetic.sample_tube_surface(tree, n_points=100000, noise=0.03, rng=1))).points
a, b, rad, _ = tree.segments()
dirs = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
_, seg = cKDTree(0.5 * (a + b)).query(pts)
_, nb = knn(pts, 12)
thick = rad[seg] > np.median(rad[seg])
for name, prov in (("geometric", GeometricProvider()), (model, get_provider(model))):
    t, _ = prov.estimate(pts, nb)
    ang = np.degrees(np.arccos(np.clip(np.abs((t * dirs[seg]).sum(1)), 0, 1)))
    print(
        f"{name}: angle to the true axis median {np.median(ang):.1f} deg, p90 {np.percentile(ang, 90):.1f}; "
        f"thick half median {np.median(ang[thick]):.1f}, thin half {np.median(ang[~thick]):.1f}"
    )
