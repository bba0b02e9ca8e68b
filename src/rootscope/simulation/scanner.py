"""A virtual 3D scanner: turns a RootTree (tubes) into a point cloud like a real scan.

Steps, each recorded in the returned ``info``:

1. **Surface sampling** by area on the root tubes (``rootscope.synthetic.sample_tube_surface``),
   a lateral's part inside its parent's tube left out. The density (points per unit
   area) is chosen per plant from the preset: ``target_points`` / effective area, clipped
   to ``[density_min, density_max]``, so scans land at about 30k-150k points whatever
   the plant's size (like a scanner zoomed to the plant; at most ``max_raw_points`` are
   drawn before the rejection steps below); the density used is recorded.
2. **Fine roots**: a root thinner than the resolution is seen by few pixels: its points
   are kept with probability ``min(1, 2 r / resolution) ** 2``; roots with
   ``r < min_radius_fraction * resolution`` are lost entirely.
3. **Non-uniform density**: a smooth random field over the plant (random Fourier
   features, length scale ``density_length`` cm) multiplies the density by
   ``exp(density_amplitude * g(x))``, applied by rejection.
4. **Self-occlusion** from ``n_views`` viewpoints around the plant (azimuths evenly
   spaced, elevations cycling through ``view_elevations_deg``), orthographic: the tube
   surfaces are rendered into a z-buffer on a pixel grid at the scanner resolution
   (from a dense occluder sample of the same surfaces), and a point survives when, in at
   least one view, its depth is within ``depth_tolerance`` pixels of the nearest surface
   in its pixel. Vectorised numpy (``np.minimum.at``).
5. **Sensor noise**: isotropic Gaussian, sd ``noise``.
6. **Outliers**: ``outlier_fraction`` of the points, uniform in the bounding box padded
   by ``outlier_padding`` of its extent.

Presets: ``clean`` (no occlusion, outliers, modulation or fine-root loss; small noise)
and ``realistic``. Lengths in the tree's units (cm for simulated plants).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from ..errors import RootscopeError
from ..synthetic import sample_tube_surface
from ..types import RootTree


@dataclass(frozen=True)
class ScannerSettings:
    """Settings of the virtual scanner (lengths in the tree's units, cm here)."""

    name: str = "realistic"
    resolution: float = 0.05
    target_points: int = 100_000
    density_min: float = 100.0
    density_max: float = 10000.0
    max_raw_points: int = 600_000  # bounds the work of the rejection steps
    noise: float = 0.01
    n_views: int = 4
    view_elevations_deg: tuple = (20.0, -20.0)
    depth_tolerance: float = 1.0  # in pixels
    occluder_density: float = 3.0  # occluder samples per pixel area
    max_occluders: int = 1_500_000
    max_pixels: int = 16_000_000
    outlier_fraction: float = 0.01
    outlier_padding: float = 0.05
    density_amplitude: float = 0.4
    density_length: float = 4.0
    fine_roots: bool = True
    min_radius_fraction: float = 0.15

    def to_dict(self) -> dict:
        d = asdict(self)
        d["view_elevations_deg"] = list(self.view_elevations_deg)
        return d


SCANNERS: dict = {
    "clean": ScannerSettings(
        name="clean", noise=0.002, n_views=0, outlier_fraction=0.0, density_amplitude=0.0, fine_roots=False
    ),
    "realistic": ScannerSettings(name="realistic"),
}


def get_scanner(name_or_settings) -> ScannerSettings:
    """Return a preset by name (or the given ScannerSettings unchanged)."""
    if isinstance(name_or_settings, ScannerSettings):
        return name_or_settings
    k = str(name_or_settings).strip().lower()
    if k in SCANNERS:
        return SCANNERS[k]
    raise RootscopeError(f"unknown scanner preset {name_or_settings!r}; valid presets: {', '.join(SCANNERS)}")


def scanner_settings(name: str = "realistic", **overrides) -> ScannerSettings:
    """A preset with some fields changed, e.g. ``scanner_settings('realistic', n_views=8)``."""
    return replace(get_scanner(name), **overrides)


# --------------------------------------------------------------------------- helpers


def _segment_arrays(tree: RootTree):
    a, b, _, ridx = tree.segments()
    r0 = np.concatenate([r.radii[:-1] for r in tree.roots if len(r.points) >= 2])
    r1 = np.concatenate([r.radii[1:] for r in tree.roots if len(r.points) >= 2])
    L = np.linalg.norm(b - a, axis=1)
    return a, b, r0, r1, L, ridx


def _fine_root_keep(radius: np.ndarray, s: ScannerSettings) -> np.ndarray:
    """Probability that a surface point of a root of this radius is recorded."""
    if not s.fine_roots:
        return np.ones_like(radius)
    keep = np.minimum(1.0, 2.0 * radius / s.resolution) ** 2
    keep[radius < s.min_radius_fraction * s.resolution] = 0.0
    return keep


def view_directions(n_views: int, elevations_deg=(20.0, -20.0)) -> np.ndarray:
    """Unit vectors from the plant towards each viewpoint (z up)."""
    if n_views <= 0:
        return np.zeros((0, 3))
    az = np.radians(np.arange(n_views) * 360.0 / n_views)
    els = np.asarray(elevations_deg if len(elevations_deg) else [0.0], float)
    el = np.radians(els[np.arange(n_views) % len(els)])
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)


def _basis(d: np.ndarray):
    a = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(a, d)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    return e1, e2


def visible_mask(
    points: np.ndarray,
    occluders: np.ndarray,
    directions: np.ndarray,
    pixel: float,
    tolerance: float,
    max_pixels: int = 16_000_000,
):
    """True for points seen from at least one direction, by z-buffers of the occluders.

    Orthographic views along ``-directions[k]``; pixel size ``pixel``; a point is seen
    when its depth is within ``tolerance`` of its pixel's nearest occluder depth (points
    are always their own occluders too). Returns (mask, pixel used).
    """
    seen = np.zeros(len(points), dtype=bool)
    if len(points) == 0 or len(directions) == 0:
        return np.ones(len(points), dtype=bool), pixel
    occ = np.vstack([occluders, points])
    lo, hi = occ.min(0), occ.max(0)
    diag = float(np.linalg.norm(hi - lo))
    npx_side = diag / pixel + 2
    if npx_side * npx_side > max_pixels:  # a huge plant: coarser pixels, same tolerance in pixels
        coarse = diag / (np.sqrt(max_pixels) - 2)
        tolerance *= coarse / pixel
        pixel = coarse
    for d in directions:
        e1, e2 = _basis(d)
        ou, ov, od = occ @ e1, occ @ e2, -(occ @ d)
        u0, v0 = ou.min(), ov.min()
        nu = int((ou.max() - u0) / pixel) + 1
        nv = int((ov.max() - v0) / pixel) + 1
        oi = ((ou - u0) / pixel).astype(np.int64) * nv + ((ov - v0) / pixel).astype(np.int64)
        zbuf = np.full(nu * nv, np.inf)
        np.minimum.at(zbuf, oi, od)
        pi = oi[len(occluders) :]
        pd = od[len(occluders) :]
        seen |= pd <= zbuf[pi] + tolerance
    return seen, pixel


class _DensityField:
    """A smooth random log-density field: amplitude x g(x), g of zero mean, unit variance.

    Random Fourier features with wave vectors ~ N(0, 1/length^2), i.e. a Gaussian-kernel
    random field of correlation length ``length``.
    """

    def __init__(self, rng: np.random.Generator, amplitude: float, length: float, n_features: int = 16):
        self.w = rng.normal(scale=1.0 / max(length, 1e-9), size=(n_features, 3))
        self.b = rng.uniform(0, 2 * np.pi, n_features)
        self.amplitude = amplitude
        self.offset = 0.0

    def __call__(self, points: np.ndarray) -> np.ndarray:
        n = len(self.b)
        return self.amplitude * np.sqrt(2.0 / n) * np.cos(points @ self.w.T + self.b).sum(1)


# --------------------------------------------------------------------------- the scanner


def scan(tree: RootTree, settings="realistic", rng=None, return_root_index: bool = False):
    """Scan a root tree; return (points (N, 3), info dict) [and the root index per point].

    ``settings`` is a preset name or ScannerSettings. Outliers get root index -1.
    """
    s = get_scanner(settings)
    rng = np.random.default_rng(rng)
    tree_roots = [r for r in tree.roots if len(r.points) >= 2]
    if not tree_roots:
        raise RootscopeError("cannot scan an empty root system (no root has two nodes)")
    a, b, r0, r1, L, _ = _segment_arrays(tree)
    area = np.pi * (r0 + r1) * L
    seg_keep = _fine_root_keep(0.5 * (r0 + r1), s)
    total_area = float(area.sum())
    eff_area = float((area * seg_keep).sum())
    if eff_area <= 0:
        eff_area = total_area
    # the density field is drawn first, so the expected loss to its rejection step is
    # known (from the segment midpoints) and the density can make up for it
    field = None
    mod_keep = 1.0
    if s.density_amplitude > 0:
        field = _DensityField(rng, s.density_amplitude, s.density_length)
        fm = field(0.5 * (a + b))
        # densest 7 % or so of the surface at full density: little is wasted on rejection
        field.offset = float(min(fm.max(), 1.5 * s.density_amplitude))
        w = area * seg_keep
        mod_keep = float((w * np.exp(fm - field.offset)).sum() / max(w.sum(), 1e-300))
    density = float(np.clip(s.target_points / (eff_area * mod_keep), s.density_min, s.density_max))
    density = min(density, s.max_raw_points / total_area)
    info = {
        "settings": s.to_dict(),
        "units": tree.units,
        "surface_area": total_area,
        "effective_area": eff_area,
        "density_modulation_keep": mod_keep,
        "density": density,
    }

    # 1. area-weighted surface samples
    pts, root_of = sample_tube_surface(tree, density=density, rng=rng, hide_inside_parent=True, return_root_index=True)
    info["n_sampled"] = len(pts)
    radius = np.array([float(np.mean(r.radii)) for r in tree.roots])[root_of]

    # 2. fine roots + 3. non-uniform density, by rejection
    keep_p = _fine_root_keep(radius, s)
    if field is not None and len(pts):
        keep_p = keep_p * np.minimum(1.0, np.exp(field(pts) - field.offset))
    keep = rng.random(len(pts)) < keep_p
    pts, root_of = pts[keep], root_of[keep]
    info["n_after_fine_roots_and_density"] = len(pts)

    # 4. self-occlusion
    dirs = view_directions(s.n_views, s.view_elevations_deg)
    if len(dirs):
        pixel = s.resolution
        n_occ = int(min(s.max_occluders, s.occluder_density * total_area / pixel**2))
        occ_pixel = float(np.sqrt(s.occluder_density * total_area / max(n_occ, 1)))
        pixel = max(pixel, occ_pixel)  # too few occluders for the resolution: coarser pixels
        occ = sample_tube_surface(tree, n_points=n_occ, rng=rng, hide_inside_parent=False)
        seen, pixel = visible_mask(pts, occ, dirs, pixel, s.depth_tolerance * pixel, s.max_pixels)
        pts, root_of = pts[seen], root_of[seen]
        info.update(n_occluders=n_occ, pixel=float(pixel), view_directions=dirs.round(6).tolist())
    info["n_after_occlusion"] = len(pts)

    # 5. sensor noise
    if s.noise > 0 and len(pts):
        pts = pts + rng.normal(scale=s.noise, size=pts.shape)

    # 6. outliers
    n_out = round(s.outlier_fraction * len(pts) / max(1e-9, 1 - s.outlier_fraction))
    if n_out > 0:
        allp = tree.all_points()
        lo, hi = allp.min(0), allp.max(0)
        pad = s.outlier_padding * float((hi - lo).max())
        out = rng.uniform(lo - pad, hi + pad, size=(n_out, 3))
        pts = np.vstack([pts, out])
        root_of = np.concatenate([root_of, np.full(n_out, -1)])
    info["n_outliers"] = n_out
    order = rng.permutation(len(pts))
    pts, root_of = pts[order], root_of[order]
    info["n_points"] = len(pts)
    return (pts, info, root_of) if return_root_index else (pts, info)
