"""W-LBC: direction- and density-aware weighted Laplacian contraction (paper eqs 1-6).

Lengths in the settings are in units of ``h``, the median distance from a point to its
nearest neighbour in the input cloud, so the defaults hold for mm and cm alike.

Decisions where the paper is loose:

- Eq. (5) is an explicit step. By default each iteration instead minimises the energy
  of eq. (6), ``||S - X||^2 + a1 tr(S^T L S) + a2 tr(S^T L^T L S)``, exactly: the
  normal equations ``(I + a1 L + a2 L^T L) S = X`` (as Cao et al. 2010 do for plain LBC)
  are stable with large steps. ``solver="explicit"`` runs eq. (5) as written; a test
  checks that the two agree for small steps.
- The system is symmetric positive definite, so it is solved matrix-free by a
  Jacobi-preconditioned conjugate gradient with x, y and z as three columns of one
  block iteration (no factorisation at all, warm-started from X).
- Direction awareness also enters the update itself: with ``project_tangent`` the
  displacement of point i is restricted to the plane normal to t_i, so roots contract
  onto their axis without retracting along it (plain LBC shortens every tip).
- The kNN connectivity is fixed from the input cloud (Cao's "one ring"), so two roots
  that touch after contraction are not merged; weights are recomputed every iteration
  from the current positions, and t_i is re-estimated from them (on the raw surface a
  small neighbourhood is a plane patch whose principal axis is arbitrary).
- On a root thinner than the voxel the cloud is a line of points, and its k nearest
  neighbours span k/2 spacings either way, into the parent beside a lateral's base; there
  the neighbours beyond ``reach`` x the ``reach_rank``-th nearest distance are left out of
  N(i) (the Laplacian's pairs and the neighbourhoods t_i is estimated on); the density
  rho_i, and a learned provider's first t_i, are read on all k.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from ..types import Contraction
from .arrays import spacing, unique_sorted
from .config import WLBCConfig
from .directions import DirectionDensityProvider, GeometricProvider, knn, pca_frame, pca_linearity, pca_tangents

# --------------------------------------------------------------------------- Laplacians


def _pairs(neighbors: np.ndarray):
    n, k = neighbors.shape
    i = np.repeat(np.arange(n), k)
    j = neighbors.ravel()
    # symmetric pattern: keep each unordered pair once
    a, b = np.minimum(i, j), np.maximum(i, j)
    other = a != b  # a point is never its own neighbour (the diagonal is added apart)
    key = unique_sorted(a[other].astype(np.int64) * n + b[other])
    return (key // n).astype(np.int64), (key % n).astype(np.int64)


class LaplacianPattern:
    """The fixed sparsity pattern of L for pairs (i, j); refills its values in O(nnz).

    The connectivity never changes between iterations, only the weights do, so the
    CSR structure (with the diagonal) is built once and reused.
    """

    def __init__(self, n: int, i: np.ndarray, j: np.ndarray):
        m = len(i)
        rows = np.concatenate([i, j, np.arange(n)])
        cols = np.concatenate([j, i, np.arange(n)])
        slot = np.arange(2 * m + n)
        M = sp.csr_matrix((slot.astype(np.float64) + 1, (rows, cols)), shape=(n, n))
        M.sort_indices()
        order = M.data.astype(np.int64) - 1  # position k of the CSR data holds entry order[k]
        self.n, self.m = n, m
        self.indptr, self.indices = M.indptr, M.indices
        self.src = order  # which (pair or diagonal) entry each CSR slot holds
        self.i, self.j = i, j

    def laplacian(self, w: np.ndarray) -> sp.csr_matrix:
        """Return D - W for symmetric weights w on the pairs, eq. (2)."""
        deg = np.bincount(self.i, w, self.n) + np.bincount(self.j, w, self.n)
        vals = np.concatenate([-w, -w, deg])[self.src]
        return sp.csr_matrix((vals, self.indices, self.indptr), shape=(self.n, self.n))


def _pair_dot(v: np.ndarray, i: np.ndarray, j: np.ndarray, difference: bool = False) -> np.ndarray:
    """Return v_i . v_j, or |v_i - v_j|^2 with ``difference``, for every pair (i, j).

    Gathered coordinate by coordinate from v^T, so each gather and product runs over one
    contiguous row (30 % faster than ``((v[i] - v[j]) ** 2).sum(1)``; the same sums, added
    in the same order).
    """
    vt = np.ascontiguousarray(v.T)
    if difference:
        e = vt[:, i] - vt[:, j]
        e *= e
    else:
        e = vt[:, i] * vt[:, j]
    return e[0] + e[1] + e[2]


def pair_weights(x, pattern: LaplacianPattern, t, rho, h, cfg: WLBCConfig):
    """Return (W_a, W_c) on the pairs: eqs. (3) and (4), or uniform W_a for plain LBC."""
    i, j = pattern.i, pattern.j
    if cfg.weights == "uniform":
        return np.ones(len(i)), np.zeros(len(i))
    d2 = _pair_dot(x, i, j, difference=True)
    dens = 0.5 * (rho[i] + rho[j])
    wa = np.exp(-d2 / (cfg.sigma_a * h) ** 2) * dens * np.exp(cfg.kappa * np.abs(_pair_dot(t, i, j)))  # eq. (3)
    wc = np.exp(-d2 / (cfg.sigma_c * h) ** 2) * dens  # eq. (4)
    return wa, wc


def _unit_degree_scale(pattern: LaplacianPattern, w: np.ndarray) -> float:
    """Scale making a Laplacian with pair weights w have mean degree 1 (alpha then means
    "steps of neighbour averaging" at any sampling density)."""
    return pattern.n / max(2.0 * w.sum(), 1e-30)


def laplacians(x, pattern: LaplacianPattern, t, rho, h, cfg: WLBCConfig):
    """Return (L_a, L_c) = (D_a - W_a, D_c - W_c) of eq. (2), scaled so L_a + mu L_c has unit mean degree."""
    wa, wc = pair_weights(x, pattern, t, rho, h, cfg)
    scale = _unit_degree_scale(pattern, wa + cfg.mu * wc)
    return pattern.laplacian(wa * scale), pattern.laplacian(wc * scale)


def weighted_laplacian(x, pattern: LaplacianPattern, t, rho, h, cfg: WLBCConfig) -> sp.csr_matrix:
    """Return L = D_a - W_a + mu (D_c - W_c) of eq. (1), scaled to unit mean degree."""
    wa, wc = pair_weights(x, pattern, t, rho, h, cfg)
    w = wa + cfg.mu * wc  # eq. (1): both Laplacians share the pattern, so add the weights
    return pattern.laplacian(w * _unit_degree_scale(pattern, w))


# --------------------------------------------------------------------------- solvers


def _block_cg(matvec, diag, b, x0, tol, maxiter):
    """Solve A X = B for SPD A, all columns of B at once, Jacobi-preconditioned."""
    x = x0.copy()
    r = b - matvec(x)
    minv = (1.0 / diag)[:, None]
    z = minv * r
    p = z.copy()
    rz = np.einsum("ij,ij->j", r, z)
    stop = (tol * np.maximum(np.linalg.norm(b, axis=0), 1e-30)) ** 2
    for _ in range(maxiter):
        if np.all(np.einsum("ij,ij->j", r, r) <= stop):
            break
        ap = matvec(p)
        alpha = rz / np.maximum(np.einsum("ij,ij->j", p, ap), 1e-300)
        x += alpha * p
        r -= alpha * ap
        z = minv * r
        rz_new = np.einsum("ij,ij->j", r, z)
        p = z + (rz_new / np.maximum(rz, 1e-300)) * p
        rz = rz_new
    return x


def implicit_step(x, L, a1, a2, tol=1e-2, maxiter=200, anchor=None):
    """Return S minimising sum_i w_i ||s_i - x_i||^2 + a1 tr(S^T L S) + a2 tr(S^T L^T L S).

    With w = 1 (``anchor=None``) this is eq. (6) exactly. Solved for the displacement
    D = S - X from (W + a1 L + a2 L^2) D = -(a1 L + a2 L^2) X, so the CG tolerance is
    relative to the size of this iteration's move, not to the coordinates. L is
    symmetric, so L^T L v = L (L v).
    """

    def apply_l(v):
        lv = L @ v
        out = a1 * lv
        if a2:
            out += a2 * (L @ lv)
        return out

    w = np.ones(len(x)) if anchor is None else anchor
    diag = w + a1 * L.diagonal() + a2 * np.asarray(L.multiply(L).sum(axis=1)).ravel()
    b = -apply_l(x)
    d = _block_cg(lambda v: w[:, None] * v + apply_l(v), diag, b, np.zeros_like(x), tol, maxiter)
    return x + d


def explicit_step(x, La, Lc, eta, nu):
    """Return eq. (5): x - eta sum W_a (x_i - x_j) + nu sum W_c (x_j - x_i)."""
    return x - eta * (La @ x) - nu * (Lc @ x)


# --------------------------------------------------------------------------- energies


def wlbc_energy(s, x, L, a1, a2) -> float:
    """Return eq. (6) for the solution S of this iteration started from X."""
    ls = L @ s
    return float(((s - x) ** 2).sum() + a1 * (s * ls).sum() + a2 * (ls * ls).sum())


def smoothness_loss(t, i, j) -> float:
    """Return eq. (8): mean squared deviation of t_i from its neighbours' mean (sign-aligned).

    N(i) is the symmetric neighbour set of the pairs (i, j); tangents are unsigned, so each
    neighbour's t_j is flipped to agree with t_i before averaging.
    """
    n = len(t)
    sgn = np.sign(_pair_dot(t, i, j))
    sgn[sgn == 0] = 1.0
    cnt = np.bincount(i, minlength=n) + np.bincount(j, minlength=n)
    tt = np.ascontiguousarray(t.T)
    mean = (
        np.stack([np.bincount(i, sgn * tt[a][j], n) + np.bincount(j, sgn * tt[a][i], n) for a in range(3)], 1)
        / np.maximum(cnt, 1)[:, None]
    )
    return float(((t - mean) ** 2).sum(1).mean())


def connectivity_loss(x, rho, i, j, sigma) -> float:
    """Return eq. (9): sum over neighbour pairs of |rho_i - rho_j| exp(-d^2 / sigma^2)."""
    d2 = _pair_dot(x, i, j, difference=True)
    return float((np.abs(rho[i] - rho[j]) * np.exp(-d2 / sigma**2)).sum())


def geometric_loss(s, original, inside_radius) -> float:
    """Return the mean squared distance by which contracted points leave the input shape.

    A contracted point is inside the shape when it is within ``inside_radius`` (per
    point, the local half-thickness) of its own original position's neighbourhood.
    """
    d = np.linalg.norm(s - original, axis=1)
    return float((np.maximum(d - inside_radius, 0.0) ** 2).mean())


def linearity_loss(s, neighbors) -> float:
    """Return mean (1 - linearity) of contracted neighbourhoods: 0 when all are 1-D."""
    return float((1.0 - pca_linearity(s, neighbors)).mean())


def _anchor(spread, h, cfg: WLBCConfig):
    """Return per-point attraction weights (Cao et al.'s W_H): 1 while a neighbourhood is
    still a tube surface, up to 1 + anchor_weight once it has collapsed onto a line
    (spread across its axis below anchor_spread x h). Thin roots finish in a few steps and
    then hold still while thick roots, which need larger alphas, go on collapsing."""
    if cfg.anchor_weight <= 0:
        return None
    done = np.clip(1.0 - spread / (cfg.anchor_spread * h), 0.0, 1.0)
    return 1.0 + cfg.anchor_weight * done


def _radius_cap(x0, nbrs, h, cfg: WLBCConfig):
    """Return each point's alpha cap (``WLBCConfig.alpha_radius``), or None when it is off."""
    if cfg.alpha_radius <= 0:
        return None
    r = pca_frame(x0, nbrs)[1] / 0.7
    return np.maximum((cfg.alpha_radius * r / h) ** 2, cfg.alpha1)


def _freeze(anchor, ceiling, spread, unit, a_now, a_next, cfg: WLBCConfig):
    """Return the attraction weights with alpha held per point (``WLBCConfig.freeze_spread``
    and ``alpha_radius``).

    ``ceiling`` (updated in place) is the alpha each point is held at, inf where it is not
    held: the lower of its radius cap and the alpha at which its neighbourhood first became
    a tube thinner than freeze_spread x ``unit`` (h, or per point its spread after the
    first step); alpha only grows, so keeping the minimum keeps the first. A held point's
    weight is at least a_next / its ceiling, so a step moves it as one at its own alpha would.
    """
    if cfg.freeze_spread <= 0 and cfg.alpha_radius <= 0:
        return anchor
    if cfg.freeze_spread > 0:
        thin = spread < cfg.freeze_spread * unit
        ceiling[thin] = np.minimum(ceiling[thin], a_now)
    hold = np.maximum(a_next / ceiling, 1.0)  # 1 where not held (a_next / inf = 0)
    return hold if anchor is None else np.maximum(anchor, hold)


def _normal_part(d, t, power=0.0):
    """Return the part of displacements d normal to t_i, damped where d is mostly along t_i.

    Where the Laplacian pulls a point along its own axis (at a tip, at a junction) the
    normal remainder is mostly the error of t_i and could curl the tip sideways, so it
    is scaled by (|d_normal| / |d|) ** power: 1 where the move is across the root, ~0
    along it (``WLBCConfig.damping_power``; 0, the default, does not damp).
    """
    dn = d - (d * t).sum(1, keepdims=True) * t
    nn = (dn * dn).sum(1, keepdims=True)
    dd = np.maximum((d * d).sum(1, keepdims=True), 1e-300)
    return dn * np.sqrt(nn / dd) ** power


# --------------------------------------------------------------------------- driver


def _within_reach(x0, dist, nbrs, cfg: WLBCConfig):
    """Return the kNN table with the neighbours out of reach replaced by the point itself.

    Only where a point's ``reach_rank + 2`` nearest lie on a line (linearity >=
    ``reach_linearity``), the neighbours farther than ``reach`` x its ``reach_rank``-th
    nearest distance are out of reach: a replaced entry forms no pair of the Laplacian and
    adds the point again to its neighbourhood's covariance.
    """
    rank = cfg.reach_rank
    if cfg.reach <= 0 or nbrs.shape[1] <= rank:
        return nbrs
    far = dist > cfg.reach * dist[:, rank - 1 : rank]
    if cfg.reach_linearity > 0:
        far &= (pca_linearity(x0, nbrs[:, : rank + 2]) >= cfg.reach_linearity)[:, None]
    return np.where(far, np.arange(len(x0))[:, None], nbrs)


def contract(
    points: np.ndarray, config: WLBCConfig | None = None, provider: DirectionDensityProvider | None = None
) -> Contraction:
    """Return the W-LBC contraction of ``points`` (N, 3)."""
    cfg = config or WLBCConfig()
    provider = provider or GeometricProvider()
    x0 = np.asarray(points, dtype=np.float64)
    n = len(x0)
    dist, full = knn(x0, cfg.k)
    h = spacing(dist)
    nbrs = _within_reach(x0, dist, full, cfg)
    if isinstance(provider, GeometricProvider):  # t_i: the principal axis of the N(i) the Laplacian uses
        t, rho = pca_tangents(x0, nbrs), provider.density(x0, full)
    else:  # a learned provider reads the neighbourhoods it was trained on
        t, rho = provider.estimate(x0, full)
    i, j = _pairs(nbrs)
    pattern = LaplacianPattern(n, i, j)
    x = x0.copy()
    a1, a2 = cfg.alpha1, cfg.alpha2
    anchor = None
    cap = _radius_cap(x0, nbrs, h, cfg)
    ceiling = np.full(n, np.inf) if cap is None else cap
    unit: np.ndarray | float = h
    wide = knn(x0, cfg.freeze_k)[1] if cfg.freeze_spread > 0 and cfg.freeze_k > 0 else None
    energy: list = []
    converged = False
    it = 0
    scale = 1.0 / (n * h * h)
    for it in range(1, cfg.max_iter + 1):  # noqa: B007 - its last value is the iteration count returned
        L = weighted_laplacian(x, pattern, t, rho, h, cfg)
        if cfg.solver == "explicit":
            La, Lc = laplacians(x, pattern, t, rho, h, cfg)
            s = explicit_step(x, La, Lc, cfg.eta, cfg.nu)
        else:
            s = implicit_step(x, L, a1, a2, cfg.cg_tol, cfg.cg_maxiter, anchor)
        if cfg.project_tangent:
            s = x + _normal_part(s - x, t, cfg.damping_power)
        # energies at different alphas are not comparable: the rule applies once the
        # schedule has reached alpha_max (otherwise a rise then fall can stop it early)
        saturated = a1 >= cfg.alpha_max and a2 >= cfg.alpha_max
        # the rule reads this iteration's energy and the one before it, so an energy is
        # computed only from the iteration before the schedule saturates (NaN before that)
        if saturated or (a1 * cfg.growth >= cfg.alpha_max and a2 * cfg.growth >= cfg.alpha_max):
            e = scale * (
                wlbc_energy(s, x, L, a1, a2)
                + cfg.beta1 * n * smoothness_loss(t, i, j)
                + cfg.beta2 * connectivity_loss(s, rho, i, j, cfg.sigma_c * h) * h * h
            )
        else:
            e = math.nan
        energy.append(e)
        x = s
        t_new, spread = pca_frame(x, nbrs, init=t)  # warm start: neighbourhoods change little
        if cfg.weights != "uniform" or cfg.project_tangent:
            t = t_new
        a_next = min(a1 * cfg.growth, cfg.alpha_max)
        held = spread if wide is None else pca_frame(x, wide)[1]
        if it == 1 and cfg.freeze_to == "first":
            unit = held.copy()
        anchor = _freeze(_anchor(spread, h, cfg), ceiling, held, unit, a1, a_next, cfg)
        if saturated and len(energy) > 1 and abs(energy[-1] - energy[-2]) < cfg.epsilon * abs(energy[-2]):
            converged = True
            break
        a1 = min(a1 * cfg.growth, cfg.alpha_max)
        a2 = min(a2 * cfg.growth, cfg.alpha_max)
    return Contraction(
        points=x,
        original=x0,
        tangents=t,
        density=rho,
        iterations=it,
        energy=energy,
        converged=converged,
        pairs=(i, j),
        spacing=h,
        neighbors=full,
    )
