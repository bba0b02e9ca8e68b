"""What holding alpha per point (``WLBCConfig.freeze_spread``) does on a synthetic comb (issue 16).

    python benchmarks/experiments/freeze_tube.py

A primary of radius 1 with five short laterals at 80 degrees, sampled on its surface. For
each setting it prints the share of the laterals' part beyond 2 parent radii from the
primary's axis that keeps a contracted point within a lateral radius, and how far the
contracted points end from the primary's axis (median; 0 when a thick root has collapsed).
"""

import time

import numpy as np
from scipy.spatial import cKDTree

from rootscope import synthetic
from rootscope.skeleton.contract import WLBCConfig, contract

SETTINGS = (
    {},
    {"freeze_spread": 0.5},
    {"freeze_spread": 0.3},
    {"freeze_spread": 0.6, "freeze_to": "first"},
    {"freeze_spread": 0.5, "freeze_k": 32},
    {"freeze_spread": 0.6, "freeze_to": "first", "freeze_k": 32},
)

if __name__ == "__main__":
    for radius, length, density in ((0.8, 4.0, 6.0), (0.5, 3.0, 6.0), (0.5, 4.0, 10.0)):
        tree = synthetic.comb(
            5, length=60.0, lateral_length=length, radius=1.0, lateral_radius=radius, angle=80.0, step=0.25
        )
        pts = synthetic.sample_tube_surface(tree, density=density, noise=0.02, rng=0)
        axis = cKDTree(tree.roots[0].points)
        lateral = np.concatenate([r.points for r in tree.roots[1:]])
        beyond = lateral[axis.query(lateral)[0] > 2.0]
        print(f"laterals {length} long, radius {radius}; {density} points per unit area ({len(pts)} points)")
        for kw in SETTINGS:
            t = time.perf_counter()
            c = contract(pts, WLBCConfig(**kw))
            kept = np.mean(cKDTree(c.points).query(beyond)[0] < radius)
            off = np.median(axis.query(c.points)[0])
            print(f"  {str(kw):45s} laterals kept {kept:.2f}  off the axis {off:.2f}  {time.perf_counter() - t:.1f} s")
