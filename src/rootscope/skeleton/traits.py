"""Traits of a root system, computed from a RootTree (skeleton, RSML or simulator alike).

One code path scores every source, so the skeleton's numbers and the ground truth's
numbers differ only by what the skeleton got wrong.

Definitions (paper Sec. III-C, made precise where it is loose):

- ``root_count``: number of (visible) roots. With the base counted as a degree-1 node
  this is the paper's n_r = #(degree-1 nodes) - 1: every root ends in one tip.
- ``total_length``: sum of root polyline lengths; a lateral's length starts at its
  branching node on the parent's axis (as CPlantBox and RSML count it).
- ``longest_root_length``: the longest single root of the decomposition.
- ``depth``: the paper's hierarchical depth d_h, the longest base-to-tip path length
  along the skeleton (a lateral's path runs along its parents' polylines to its node).
- ``max_depth``: extent of the root system along the up axis (highest minus lowest
  point). The path to any point is at least its drop below the base, so ``depth`` is
  never less than the reach below the base; ``max_depth`` exceeds ``depth`` only when
  part of the system lies *above* the base: laterals that rise above it (403 of the 600
  simulated truths of the benchmark preset have some, up to a few cm), or a skeleton
  whose base is below the top of the scan (the base rule takes the top of the thickest
  root; where that is not the top of the cloud, a first-order root runs upwards from it:
  the 33.25 vs 31.40 cm of a pea). Tip extension cannot cause it: an extended tip is
  part of its root's path. ``tests/skeleton/test_traits.py`` checks both statements.
- ``mean_branching_angle_deg``: mean over laterals of the angle between the parent's
  direction at the branching node and the child's initial direction, each taken as a
  chord over a fixed arc of ``TraitsConfig.angle_arc_radii`` (8) x the parent's radius at
  the branching node (capped at half the child's length). Scale-free, so the same rule
  serves mm and cm.
- ``root_density``: total length / volume of the bounding box of the root tubes (the
  centre-line box padded by the mean radius on every side, so a straight root is finite).
- ``convex_hull_volume``: volume of the convex hull of the centre-line points.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial import ConvexHull

from ..types import Root, RootTree
from .config import TraitsConfig, Visibility

TRAIT_COLUMNS = [
    "root_count",
    "total_length",
    "longest_root_length",
    "depth",
    "max_depth",
    "mean_branching_angle_deg",
    "root_density",
    "units",
]


#: the power of length in each trait column (a row in cm times 10 ** power is the row in mm)
TRAIT_LENGTH_POWERS = {
    "total_length": 1,
    "longest_root_length": 1,
    "depth": 1,
    "max_depth": 1,
    "root_density": -2,
    "width": 1,
    "mean_radius": 1,
    "convex_hull_volume": 3,
}


def row_in_units(row: dict, to: str) -> dict:
    """Return a traits row (``Traits.row()``, plus any other keys) with its lengths converted
    from ``row["units"]`` to ``to``; both must be known units."""
    from ..units import Units

    src, dst = Units.parse(row.get("units")), Units.parse(to)
    if not (src.known and dst.known):
        raise ValueError(f"cannot convert a row in {src} to {dst}")
    out = dict(row)
    for key, power in TRAIT_LENGTH_POWERS.items():
        v = out.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            out[key] = float(v) * src.factor(dst, power)
    out["units"] = str(dst)
    return out


@dataclass
class Traits:
    """Whole-plant traits; lengths in ``units``, density in 1/``units``^2."""

    root_count: int
    total_length: float
    longest_root_length: float
    depth: float
    max_depth: float
    mean_branching_angle_deg: float
    root_density: float
    units: str
    width: float = 0.0
    mean_radius: float = 0.0
    convex_hull_volume: float = 0.0
    count_per_order: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["count_per_order"] = {str(k): int(v) for k, v in self.count_per_order.items()}
        return d

    def row(self) -> dict:
        """Flat dict for a CSV row: the fixed columns first, then the extras."""
        d = self.to_dict()
        cpo = d.pop("count_per_order")
        out = {k: d[k] for k in TRAIT_COLUMNS}
        for k in ("width", "mean_radius", "convex_hull_volume"):
            out[k] = d[k]
        for order in sorted(cpo, key=int):
            out[f"count_order_{order}"] = cpo[order]
        return out


# --------------------------------------------------------------------------- visibility


def is_visible(
    length: float,
    parent_radius: float,
    resolution: float | None = None,
    min_root_length: float | None = None,
    rule: Visibility | None = None,
) -> bool:
    """True when a root protrudes beyond its parent's surface and the scanner could see it.

    The visibility rule (``Visibility``): length >= 3 x the parent's radius at the
    branching node and >= 2 x the scanner resolution; an absolute ``min_root_length``
    applies on top. ``resolution`` and ``min_root_length`` left None take the rule's own
    (0 when it has none). A lupin seedling's roots are often shorter than 1 cm yet
    protrude clearly beyond their parent, so no fixed floor is part of the rule.
    """
    rule = rule or Visibility()
    res, floor = _scan_terms(rule, resolution, min_root_length)
    return length >= rule.parent_radii * parent_radius and length >= rule.resolutions * res and length >= floor


def _scan_terms(rule: Visibility, resolution: float | None, min_root_length: float | None) -> tuple:
    """Return (resolution, min_root_length): the given ones, else the rule's, else 0."""
    res = resolution if resolution is not None else (rule.resolution or 0.0)
    floor = min_root_length if min_root_length is not None else rule.min_root_length
    return float(res), float(floor)


def branch_radius(parent: Root, root: Root) -> float:
    """Return the parent's radius at the node where ``root`` branches from it (0 without radii)."""
    if not len(parent.radii):
        return 0.0
    return float(parent.radii[min(max(root.parent_node, 0), len(parent.radii) - 1)])


def with_roots(tree: RootTree, roots: list) -> RootTree:
    """Return a copy of ``tree`` (units, up, base, source, metadata) holding ``roots``."""
    return RootTree(
        roots=list(roots),
        units=tree.units,
        up=tree.up,
        base=tree.base,
        source=tree.source,
        metadata=dict(tree.metadata),
    )


def visible_tree(
    tree: RootTree,
    resolution: float | None = None,
    min_root_length: float | None = None,
    rule: Visibility | None = None,
) -> RootTree:
    """Return the tree without roots that are not visible (and their descendants); the
    rule it applied is recorded in ``metadata["visibility"]``."""
    rule = rule or Visibility()
    resolution, min_root_length = _scan_terms(rule, resolution, min_root_length)
    by_id = tree.by_id()
    keep: dict = {}
    for r in tree.roots:  # parents come first
        if r.parent >= 0:
            if r.parent not in keep:
                continue
            pr = branch_radius(by_id[r.parent], r)
        else:
            pr = 0.0
        if is_visible(r.length, pr, resolution, min_root_length, rule):
            keep[r.id] = r
    out = with_roots(tree, list(keep.values()))
    out.metadata["visibility"] = {
        "parent_radii": rule.parent_radii,
        "resolutions": rule.resolutions,
        "resolution": resolution,
        "min_root_length": min_root_length,
    }
    return out


# --------------------------------------------------------------------------- geometry


def _arc(points: np.ndarray) -> np.ndarray:
    seg = np.sqrt((np.diff(points, axis=0) ** 2).sum(1))
    return np.concatenate([[0.0], np.cumsum(seg)])


def _point_at(points: np.ndarray, s: np.ndarray, at: float) -> np.ndarray:
    at = float(np.clip(at, 0.0, s[-1]))
    return np.array([np.interp(at, s, points[:, k]) for k in range(3)])


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else None


def branching_angle(parent: Root, child: Root, arc_radii: float = 8.0) -> float | None:
    """Angle in degrees between parent direction and child's initial direction, each a chord
    over ``arc_radii`` x the parent's radius at the branching node (at most half the child)."""
    if len(child.points) < 2 or len(parent.points) < 2:
        return None
    node = min(max(child.parent_node, 0), len(parent.points) - 1)
    pr = float(parent.radii[node]) if len(parent.radii) else 0.0
    arc = arc_radii * pr
    cs = _arc(child.points)
    arc = min(arc, 0.5 * cs[-1]) if arc > 0 else 0.5 * cs[-1]
    if arc <= 0:
        return None
    dc = _unit(_point_at(child.points, cs, arc) - child.points[0])
    ps = _arc(parent.points)
    s0 = ps[node]
    a, b = s0 - arc, s0 + arc
    if a < 0:
        a, b = 0.0, min(2 * arc, ps[-1])
    if b > ps[-1]:
        a, b = max(ps[-1] - 2 * arc, 0.0), ps[-1]
    dp = _unit(_point_at(parent.points, ps, b) - _point_at(parent.points, ps, a))
    if dc is None or dp is None:
        return None
    return float(np.degrees(np.arccos(np.clip(dp @ dc, -1.0, 1.0))))


def path_lengths(tree: RootTree) -> dict:
    """Map root id -> path length from the base to that root's tip."""
    by_id = tree.by_id()
    start: dict = {}
    tip: dict = {}
    for r in tree.roots:
        if r.parent >= 0 and r.parent in by_id:
            p = by_id[r.parent]
            node = min(max(r.parent_node, 0), len(p.points) - 1)
            start[r.id] = start[p.id] + _arc(p.points)[node]
        else:
            start[r.id] = 0.0
        tip[r.id] = start[r.id] + r.length
    return tip


# --------------------------------------------------------------------------- traits


def compute_traits(tree: RootTree, cfg: TraitsConfig | None = None) -> Traits:
    """Return the whole-plant Traits of a root tree (already filtered for visibility)."""
    cfg = cfg or TraitsConfig()
    roots = [r for r in tree.roots if len(r.points) >= 2]
    units = tree.units
    if not roots:
        return Traits(0, 0.0, 0.0, 0.0, 0.0, float("nan"), 0.0, units)
    lengths = np.array([r.length for r in roots])
    total = float(lengths.sum())
    pts = np.vstack([r.points for r in roots])
    up = tree.up
    h = pts @ up
    max_depth = float(h.max() - h.min())
    # width: largest horizontal extent, from the farthest pair of the points projected on
    # the plane normal to up (in a basis of that plane, so a tilted up is handled too)
    width = max_extent_2d(pts @ _horizontal_basis(up).T)
    seg_len = [np.sqrt((np.diff(r.points, axis=0) ** 2).sum(1)) for r in roots]
    seg_rad = [0.5 * (r.radii[:-1] + r.radii[1:]) for r in roots]
    sl = np.concatenate(seg_len)
    mean_radius = float((np.concatenate(seg_rad) * sl).sum() / sl.sum()) if sl.sum() > 0 else 0.0
    ext = pts.max(0) - pts.min(0) + 2.0 * mean_radius
    vol = float(np.prod(ext))
    density = total / vol if vol > 0 else float("nan")
    by_id = {r.id: r for r in roots}
    angles = []
    for r in roots:
        if r.parent >= 0 and r.parent in by_id:
            a = branching_angle(by_id[r.parent], r, cfg.angle_arc_radii)
            if a is not None:
                angles.append(a)
    mean_angle = float(np.mean(angles)) if angles else float("nan")
    tips = path_lengths(RootTree(roots=roots, units=units, up=up, base=tree.base))
    orders: dict = {}
    for r in roots:
        orders[r.order] = orders.get(r.order, 0) + 1
    return Traits(
        root_count=len(roots),
        total_length=total,
        longest_root_length=float(lengths.max()),
        depth=float(max(tips.values())),
        max_depth=max_depth,
        mean_branching_angle_deg=mean_angle,
        root_density=density,
        units=units,
        width=width,
        mean_radius=mean_radius,
        convex_hull_volume=_hull_volume(pts),
        count_per_order=dict(sorted(orders.items())),
    )


def per_root_table(tree: RootTree, cfg: TraitsConfig | None = None) -> list:
    """One dict per root: id, parent, order, length, branching angle, radius, tip depth."""
    cfg = cfg or TraitsConfig()
    by_id = tree.by_id()
    tips = path_lengths(tree)
    h0 = float(tree.base @ tree.up) if tree.base is not None else 0.0
    rows = []
    for r in tree.roots:
        ang = branching_angle(by_id[r.parent], r, cfg.angle_arc_radii) if r.parent in by_id else None
        rows.append(
            {
                "root_id": r.id,
                "parent_id": r.parent,
                "order": r.order,
                "parent_node": r.parent_node,
                "length": r.length,
                "branching_angle_deg": float("nan") if ang is None else ang,
                "mean_radius": float(np.mean(r.radii)) if len(r.radii) else 0.0,
                "path_length_to_tip": tips[r.id],
                "tip_depth": h0 - float(r.points[-1] @ tree.up),
                "n_points": len(r.points),
                "units": tree.units,
            }
        )
    return rows


def _horizontal_basis(up: np.ndarray) -> np.ndarray:
    """Return two orthonormal rows spanning the plane normal to the unit vector ``up``; for
    up along a coordinate axis they are the other two axes exactly."""
    up = np.asarray(up, dtype=np.float64)
    axes = np.eye(3)
    if np.count_nonzero(up) == 1:
        return axes[np.flatnonzero(up == 0)]
    a = axes[int(np.argmin(np.abs(up)))]
    e1 = np.cross(up, a)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(up, e1)])


def max_extent_2d(p: np.ndarray) -> float:
    """Return the largest distance between two of the (M, 2) points (via their convex hull)."""
    if len(p) < 2:
        return 0.0
    try:
        hv = p[ConvexHull(p).vertices]
    except Exception:  # collinear or too few: the farthest pair of a line is among a thinned set
        hv = p[:: max(1, len(p) // 2000)]
    d = hv[:, None, :] - hv[None, :, :]
    return float(np.sqrt((d * d).sum(-1)).max())


def _hull_volume(p: np.ndarray) -> float:
    if len(p) < 4:
        return 0.0
    try:
        return float(ConvexHull(p).volume)
    except Exception:  # coplanar or collinear: no volume
        return 0.0
