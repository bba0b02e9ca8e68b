"""Generated root shapes with exact answers: trees of tubes and their sampled surfaces.

Used by the tests (known root counts, lengths, angles), the speed benchmark and the
demo. The virtual scanner of ``rootscope.simulation`` builds on ``sample_tube_surface``.
"""

from __future__ import annotations

import numpy as np

from .types import Root, RootTree


def _orthonormal(d: np.ndarray):
    """Two unit vectors perpendicular to each row of d (rows unit length)."""
    a = np.where(np.abs(d[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = np.cross(d, a)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(d, u)
    return u, v


def sample_tube_surface(
    tree: RootTree,
    n_points: int | None = None,
    *,
    density: float | None = None,
    noise: float = 0.0,
    rng=None,
    hide_inside_parent: bool = True,
    caps: bool = True,
    return_root_index: bool = False,
):
    """Return points sampled uniformly by area on the surfaces of the tree's root tubes.

    Each polyline segment is a truncated cone between the radii of its end points;
    segments are chosen with probability proportional to their lateral area.
    Give either ``n_points`` or ``density`` (points per unit area). ``noise`` is the
    standard deviation of isotropic Gaussian sensor noise. With ``hide_inside_parent``,
    a lateral's surface inside its parent's tube is not sampled (a scanner cannot see it).
    With ``caps``, each root tip is closed by a flat disc (a real root ends in its root
    cap, not in an open tube) and so is the top of each first-order root (the cut stem),
    sampled at the same areal density.
    """
    rng = np.random.default_rng(rng)
    a, b, _, ridx = tree.segments()
    if len(a) == 0:
        raise ValueError("tree has no segments")
    r0 = np.concatenate([r.radii[:-1] for r in tree.roots if len(r.points) >= 2])
    r1 = np.concatenate([r.radii[1:] for r in tree.roots if len(r.points) >= 2])
    seg = b - a
    L = np.linalg.norm(seg, axis=1)
    area = np.pi * (r0 + r1) * L
    if n_points is None:
        if density is None:
            raise ValueError("give n_points or density")
        n_points = int(rng.poisson(density * area.sum()))
    # (root index, centre, outward direction, radius) of each disc: every tip, and the
    # cut top of each first-order root (the stem face a crown scan sees)
    tips = []
    if caps:
        for j, r in enumerate(tree.roots):
            if len(r.points) < 2:
                continue
            tips.append((j, r.points[-1], r.points[-1] - r.points[-2], r.radii[-1]))
            if r.parent < 0:
                tips.append((j, r.points[0], r.points[0] - r.points[1], r.radii[0]))
    cap_area = np.array([np.pi * c[3] ** 2 for c in tips])
    total = area.sum() + cap_area.sum()
    n_cap = rng.binomial(n_points, cap_area.sum() / total) if len(tips) else 0
    cap_pts, cap_root = _sample_caps(tips, cap_area, n_cap, rng)
    n_points -= n_cap
    p = area / area.sum()
    k = rng.choice(len(a), size=n_points, p=p)
    t = rng.random(n_points)
    # area grows linearly with radius along a cone: sample t accordingly
    ra, rb = r0[k], r1[k]
    lin = np.abs(rb - ra) > 1e-12
    if lin.any():
        u0 = t[lin]
        x0, x1 = ra[lin], rb[lin]
        t[lin] = (np.sqrt(x0**2 + u0 * (x1**2 - x0**2)) - x0) / (x1 - x0)
    d = seg[k] / np.maximum(L[k], 1e-12)[:, None]
    u, v = _orthonormal(d)
    phi = rng.random(n_points) * 2 * np.pi
    rad = ra + t * (rb - ra)
    pts = a[k] + t[:, None] * seg[k] + rad[:, None] * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    root_of = ridx[k]
    pts = np.vstack([pts, cap_pts])
    root_of = np.concatenate([root_of, cap_root])
    n_points = len(pts)
    if hide_inside_parent:
        keep = np.ones(n_points, dtype=bool)
        by_id = tree.by_id()
        for j, r in enumerate(tree.roots):
            if r.parent < 0 or r.parent not in by_id:
                continue
            par = by_id[r.parent]
            pr = par.radii[min(max(r.parent_node, 0), len(par.radii) - 1)]
            m = root_of == j
            if m.any():
                keep[m] &= np.linalg.norm(pts[m] - r.points[0], axis=1) > pr
        pts, root_of = pts[keep], root_of[keep]
    if noise > 0:
        pts = pts + rng.normal(scale=noise, size=pts.shape)
    return (pts, root_of) if return_root_index else pts


def _sample_caps(caps, cap_area, n, rng):
    """Return n points uniform on the discs (chosen by area) and their root index."""
    if n == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=int)
    c = rng.choice(len(caps), size=n, p=cap_area / cap_area.sum())
    centre = np.array([cp[1] for cp in caps])
    d = np.array([cp[2] for cp in caps], dtype=float)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    u, v = _orthonormal(d)
    rad = np.array([cp[3] for cp in caps])[c] * np.sqrt(rng.random(n))
    phi = rng.random(n) * 2 * np.pi
    pts = centre[c] + rad[:, None] * (np.cos(phi)[:, None] * u[c] + np.sin(phi)[:, None] * v[c])
    return pts, np.array([cp[0] for cp in caps])[c]


# --------------------------------------------------------------------------- shapes


def polyline(start, direction, length, step, bend=None, bend_rate=0.0):
    """Return points of a root from ``start`` growing along ``direction``.

    With ``bend`` (a unit vector) the direction turns towards it at ``bend_rate``
    radians per unit length, giving a smoothly curved root of the same arc length.
    """
    n = max(2, int(np.ceil(length / step)) + 1)
    ds = length / (n - 1)
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    pts = [np.asarray(start, float)]
    for _ in range(n - 1):
        if bend is not None and bend_rate > 0:
            g = np.asarray(bend, float) - (np.asarray(bend, float) @ d) * d
            gn = np.linalg.norm(g)
            if gn > 1e-9:
                ang = min(bend_rate * ds, np.arccos(np.clip(d @ bend, -1, 1)))
                d = np.cos(ang) * d + np.sin(ang) * g / gn
                d /= np.linalg.norm(d)
        pts.append(pts[-1] + ds * d)
    return np.array(pts)


_DOWN = np.array([0, 0, -1.0])


def _dir(angle_deg: float, azimuth_deg: float, parent_dir=_DOWN):
    """Unit vector at ``angle_deg`` from ``parent_dir``, rotated by azimuth about it."""
    pd = parent_dir / np.linalg.norm(parent_dir)
    u, v = _orthonormal(pd[None])
    u, v = u[0], v[0]
    a, z = np.radians(angle_deg), np.radians(azimuth_deg)
    return np.cos(a) * pd + np.sin(a) * (np.cos(z) * u + np.sin(z) * v)


def _lateral(
    tree_roots, parent: Root, node: int, length, radius, angle, azimuth, step, order, bend=None, bend_rate=0.0
):
    i0, i1 = max(node - 1, 0), min(node + 1, len(parent.points) - 1)
    pd = parent.points[i1] - parent.points[i0]
    pts = polyline(parent.points[node], _dir(angle, azimuth, pd), length, step, bend, bend_rate)
    r = Root(
        id=len(tree_roots), points=pts, radii=np.full(len(pts), radius), parent=parent.id, parent_node=node, order=order
    )
    tree_roots.append(r)
    return r


def single_root(length=100.0, radius=1.0, step=1.0, curved=False, units="mm") -> RootTree:
    """Return a tree of one straight (or curved) root growing down from the origin."""
    bend, rate = (np.array([1.0, 0, 0]), 0.6 / length * np.pi) if curved else (None, 0.0)
    pts = polyline([0, 0, 0], [0, 0, -1], length, step, bend, rate)
    return RootTree([Root(0, pts, np.full(len(pts), radius))], units=units)


def y_shape(
    length=100.0, lateral_length=50.0, radius=1.0, lateral_radius=0.6, angle=45.0, step=1.0, units="mm"
) -> RootTree:
    """Return a primary root with one lateral branching at mid length."""
    return comb(
        1,
        length=length,
        lateral_length=lateral_length,
        radius=radius,
        lateral_radius=lateral_radius,
        angle=angle,
        step=step,
        units=units,
    )


def comb(
    n_laterals=5,
    length=150.0,
    lateral_length=40.0,
    radius=1.0,
    lateral_radius=0.6,
    angle=60.0,
    step=1.0,
    first=0.2,
    last=0.8,
    units="mm",
    rng=None,
) -> RootTree:
    """Return a primary root with ``n_laterals`` laterals spread between fractions first..last."""
    rng = np.random.default_rng(rng)
    pts = polyline([0, 0, 0], [0, 0, -1], length, step)
    prim = Root(0, pts, np.full(len(pts), radius))
    roots = [prim]
    nodes = np.linspace(first * (len(pts) - 1), last * (len(pts) - 1), n_laterals).round().astype(int)
    for j, node in enumerate(nodes):
        _lateral(roots, prim, int(node), lateral_length, lateral_radius, angle, 137.5 * j, step, 2)
    return RootTree(roots, units=units)


def second_order(
    n_laterals=4,
    n_sub=2,
    length=160.0,
    lateral_length=60.0,
    sub_length=20.0,
    radius=1.2,
    lateral_radius=0.7,
    sub_radius=0.4,
    angle=60.0,
    step=1.0,
    units="mm",
) -> RootTree:
    """Return a comb whose laterals carry ``n_sub`` second-order laterals each."""
    tree = comb(
        n_laterals,
        length=length,
        lateral_length=lateral_length,
        radius=radius,
        lateral_radius=lateral_radius,
        angle=angle,
        step=step,
        units=units,
    )
    roots = tree.roots
    for lat in list(roots[1:]):
        nodes = np.linspace(0.35 * (len(lat.points) - 1), 0.75 * (len(lat.points) - 1), n_sub).round()
        for j, node in enumerate(nodes.astype(int)):
            _lateral(roots, lat, int(node), sub_length, sub_radius, 70.0, 90.0 + 180.0 * j, step, 3)
    return RootTree(roots, units=units)


def curved_system(
    n_laterals=4, length=150.0, lateral_length=50.0, radius=1.0, lateral_radius=0.6, step=1.0, units="mm"
) -> RootTree:
    """Return a gently curved primary with laterals that bend downwards (gravitropism)."""
    pts = polyline([0, 0, 0], [0.3, 0, -1], length, step, np.array([-0.3, 0.2, -1.0]), 0.01)
    prim = Root(0, pts, np.full(len(pts), radius))
    roots = [prim]
    nodes = np.linspace(0.2 * (len(pts) - 1), 0.8 * (len(pts) - 1), n_laterals).round().astype(int)
    for j, node in enumerate(nodes):
        _lateral(
            roots,
            prim,
            int(node),
            lateral_length,
            lateral_radius,
            70.0,
            90.0 * j,
            step,
            2,
            bend=np.array([0, 0, -1.0]),
            bend_rate=0.02,
        )
    return RootTree(roots, units=units)


def random_root_system(
    n_primary=1, n_laterals=30, n_sub=2, depth=300.0, radius=1.5, rng=0, step=2.0, units="mm"
) -> RootTree:
    """Return a random branched system (tap root with laterals and sub-laterals) for benchmarks."""
    rng = np.random.default_rng(rng)
    roots: list = []
    for _primary in range(n_primary):
        d0 = _dir(rng.uniform(0, 25) if n_primary > 1 else 0.0, rng.uniform(0, 360))
        pts = polyline([0, 0, 0], d0, depth * rng.uniform(0.8, 1.0), step, np.array([0, 0, -1.0]), 0.002)
        prim = Root(len(roots), pts, np.full(len(pts), radius))
        roots.append(prim)
        nodes = np.sort(
            rng.choice(
                np.arange(int(0.1 * len(pts)), int(0.9 * len(pts))),
                size=min(n_laterals, int(0.8 * len(pts))),
                replace=False,
            )
        )
        for node in nodes:
            frac = node / len(pts)
            lat = _lateral(
                roots,
                prim,
                int(node),
                depth * rng.uniform(0.15, 0.35) * (1.2 - frac),
                radius * 0.5,
                rng.uniform(50, 80),
                rng.uniform(0, 360),
                step,
                2,
                bend=np.array([0, 0, -1.0]),
                bend_rate=0.004,
            )
            for _ in range(n_sub):
                lo = int(0.3 * len(lat.points))
                sn = int(rng.integers(lo, max(int(0.8 * len(lat.points)), lo + 1)))
                _lateral(
                    roots,
                    lat,
                    sn,
                    lat.length * rng.uniform(0.15, 0.3),
                    radius * 0.3,
                    rng.uniform(55, 80),
                    rng.uniform(0, 360),
                    step,
                    3,
                )
    return RootTree(roots, units=units)
