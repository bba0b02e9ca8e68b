"""Is the input a root system, in the unit it was given? A verdict for traits.json.

The skeleton path turns any cloud into a tree: a flat plane becomes hundreds of "roots",
fifty random points one root as thick as it is long, and a scan in metres read as cm
gives roots eight micrometres thick. None of that is an error, but none of it is a root
system either, so ``plausibility`` measures three things on the skeleton and two on its
scale, and says which fail:

- **linearity**: the median, over the contracted points, of the PCA linearity
  (l1 - l2) / l1 of each point's 8 input neighbours after contraction. Root surfaces
  contract onto curves (median 0.97 to 1.0 on the 84 simulated and synthetic root
  systems it was calibrated on, 0.967 the lowest, a dense sunflower); planes, spheres,
  boxes and random blobs stay sheets or clouds (0.75 to 0.945). Below
  ``MIN_LINEARITY`` (0.955) the shape is not root-like.
- **coverage**: the share of the cleaned points within 2 radii (+ one voxel) of a root's
  axis: the skeleton's tubes explain the points (at least 0.93 on root systems). Below
  ``MIN_COVERAGE`` (0.85) most of the cloud is not in any root.
- **elongation**: the longest root's length over the mean radius. Roots are long and
  thin (80 to 2,300 on the same plants); a blob of a few points gives one fat "root"
  (3 to 11). Below ``MIN_ELONGATION`` (20) it is not a root.
- **scale** (when the unit is known): the mean radius in mm within 0.02 to 100 and the
  extent (bounding-box diagonal) within 2 mm to 10 m. Outside, the unit is probably
  wrong (a scan in metres given as cm has a mean radius of micrometres).

A heuristic: it warns, it never refuses, and its numbers are recorded so a user can judge.
Its known blind spot is a sparse sheet: a plane of 1,000 to 2,000 points over 100 x 100 mm
(a point every 2 to 3 mm) contracts to curves about as well as a root system and can pass;
the 20,000-point plane of issue 14 and planes of 5,000 points are flagged.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..types import Contraction, RootTree
from ..units import Units
from .directions import knn, pca_linearity
from .threads import kd_workers
from .traits import Traits

MIN_LINEARITY = 0.955
MIN_COVERAGE = 0.85
MIN_ELONGATION = 20.0
RADIUS_MM = (0.02, 100.0)
EXTENT_MM = (2.0, 10_000.0)
LINEARITY_K = 8
_MAX_AXIS_SAMPLES = 400_000


@dataclass
class Plausibility:
    """The verdict on a skeleton: ``root_like`` (shape) and ``scale_ok`` (unit), with reasons."""

    verdict: str  # "plausible", "not root-like", "implausible scale", "not root-like, implausible scale"
    root_like: bool
    scale_ok: bool | None  # None when the unit is unknown
    linearity: float
    coverage: float
    elongation: float
    mean_radius_mm: float | None
    extent_mm: float | None
    reasons: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def _linearity(con: Contraction) -> float:
    if len(con.original) <= LINEARITY_K:
        return float("nan")
    nbrs = getattr(con, "neighbors", None)  # None on contractions pickled before the field existed
    if nbrs is not None and nbrs.shape[1] >= LINEARITY_K:
        # the contraction's own kNN of the same points, nearest first: its first columns are
        # this kNN (the same on 24 benchmark scans of 24; only a tie in distance at the last
        # column could pick another point), without a second k-d tree query
        nbrs = nbrs[:, :LINEARITY_K]
    else:
        _, nbrs = knn(con.original, LINEARITY_K)
    return float(np.median(pca_linearity(con.points, nbrs)))


def _coverage(points: np.ndarray, tree: RootTree, voxel: float) -> float:
    """Return the share of ``points`` within 2 radii (+ ``voxel``) of a root's axis."""
    starts, ends, radii, _ = tree.segments()
    if not len(starts) or not len(points):
        return 0.0
    seg = np.sqrt(((ends - starts) ** 2).sum(1))
    step = max(0.5 * voxel, 1e-12)
    total = float(seg.sum())
    if total / step > _MAX_AXIS_SAMPLES:
        step = total / _MAX_AXIS_SAMPLES
    counts = np.maximum(2, np.ceil(seg / step).astype(np.int64) + 1)
    owner = np.repeat(np.arange(len(seg)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    t = (np.arange(len(owner)) - first) / (counts[owner] - 1)
    axis = starts[owner] + t[:, None] * (ends[owner] - starts[owner])
    d, k = cKDTree(axis).query(points, workers=kd_workers())
    # the sampled axis is at most step / 2 off the true one
    return float(np.mean(d <= 2.0 * radii[owner[k]] + voxel + 0.5 * step))


def plausibility(
    tree: RootTree, traits: Traits, con: Contraction, points: np.ndarray, voxel: float, extent: float
) -> Plausibility:
    """Return the Plausibility of a skeleton (see the module notes).

    ``points`` are the cleaned input of the contraction, ``voxel`` its voxel size and
    ``extent`` the diagonal of the input cloud's bounding box, in the tree's unit.
    """
    lin = _linearity(con)
    cov = _coverage(points, tree, voxel)
    elong = traits.longest_root_length / traits.mean_radius if traits.mean_radius > 0 else float("inf")
    reasons = []
    if traits.root_count == 0:
        reasons.append("the skeleton has no root")
    if not lin >= MIN_LINEARITY:
        reasons.append(
            f"the contracted points do not form curves (median linearity {lin:.3f} < {MIN_LINEARITY}): "
            "a sheet or a blob, not roots"
        )
    if cov < MIN_COVERAGE:
        reasons.append(f"only {100 * cov:.0f} % of the points lie within 2 radii of a root's axis")
    if elong < MIN_ELONGATION:
        reasons.append(
            f"the longest root is only {elong:.1f} times as long as the mean radius (roots are long and thin)"
        )
    root_like = not reasons
    units = Units.parse(traits.units)
    radius_mm = extent_mm = None
    scale_ok = None
    if units.known:
        to_mm = units.factor(Units.MM)
        radius_mm, extent_mm = traits.mean_radius * to_mm, extent * to_mm
        scale_ok = True
        if traits.mean_radius > 0 and not RADIUS_MM[0] <= radius_mm <= RADIUS_MM[1]:
            scale_ok = False
            reasons.append(
                f"a mean root radius of {radius_mm:.3g} mm ({traits.mean_radius:.3g} {units}) is implausible "
                f"(roots: {RADIUS_MM[0]} to {RADIUS_MM[1]:g} mm): are the coordinates really in {units}?"
            )
        if not EXTENT_MM[0] <= extent_mm <= EXTENT_MM[1]:
            scale_ok = False
            reasons.append(
                f"an extent of {extent_mm:.3g} mm ({extent:.3g} {units}) is implausible for a root system "
                f"({EXTENT_MM[0]:g} mm to {EXTENT_MM[1] / 1000:g} m): are the coordinates really in {units}?"
            )
    verdict = ", ".join(
        w for w, bad in (("not root-like", not root_like), ("implausible scale", scale_ok is False)) if bad
    )
    return Plausibility(
        verdict=verdict or "plausible",
        root_like=root_like,
        scale_ok=scale_ok,
        linearity=lin,
        coverage=cov,
        elongation=float(elong),
        mean_radius_mm=radius_mm,
        extent_mm=extent_mm,
        reasons=reasons,
    )
