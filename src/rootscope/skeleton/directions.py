"""Per-point direction t_i and density index rho_i (paper Sec. III-A), behind one interface.

A provider is any object with ``estimate(points, neighbors) -> (tangents, density)``.
The W-LBC solver only sees that call, so the learned provider (a Point-Transformer-style
network with two MLP heads) plugs in without touching the solver.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.spatial import cKDTree

from ..errors import RootscopeError
from .threads import kd_workers


class DirectionDensityProvider(Protocol):
    """Gives unit tangents t_i (N, 3) and a density index rho_i (N,) with mean 1."""

    name: str

    def estimate(self, points: np.ndarray, neighbors: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


def knn(points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (distances, indices) of the k nearest other points of every point."""
    k = min(k, len(points) - 1)
    d, i = cKDTree(points).query(points, k=k + 1, workers=kd_workers())
    # Column 0 is the point itself, unless duplicates tie with it at distance 0 and the
    # tree lists one of them first: then swap the point itself into column 0, so it is
    # never its own neighbour (a self-pair breaks the Laplacian's pattern). Without
    # duplicates nothing moves.
    own = np.arange(len(points))
    rows = np.flatnonzero(i[:, 0] != own)
    if len(rows):
        hit = i[rows] == own[rows, None]
        has = hit.any(axis=1)
        r, c = rows[has], hit[has].argmax(axis=1)
        i[r, c] = i[r, 0]
        i[r, 0] = own[r]
    return d[:, 1:], i[:, 1:]


def _covariances(points: np.ndarray, neighbors: np.ndarray) -> np.ndarray:
    """Return the (N, 3, 3) covariance of each point's neighbourhood (itself plus neighbors).

    The neighbourhoods are gathered coordinate by coordinate, (3, N, k+1), so that every
    product below runs over contiguous rows: 20 % faster than slicing an (N, k+1, 3)
    array, with the same sums (traits of 48 benchmark scans identical to the digit).
    """
    n = len(points)
    idx = np.concatenate([np.arange(n)[:, None], neighbors], axis=1)
    q = np.ascontiguousarray(points.T)[:, idx]  # (3, N, k+1)
    q -= q.mean(axis=2, keepdims=True)
    c = np.empty((n, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            c[:, a, b] = c[:, b, a] = np.einsum("nk,nk->n", q[a], q[b])
    return c


def principal_axes(cov: np.ndarray, init: np.ndarray | None = None, iters: int = 4) -> np.ndarray:
    """Return the unit principal axis of each (N, 3, 3) covariance.

    With ``init`` (the axes of a previous, similar neighbourhood) a few power iterations
    replace the batched eigen-solve, which costs ten times more on large clouds.
    """
    if init is None:
        return np.linalg.eigh(cov)[1][:, :, 2]
    v = init.copy()
    for _ in range(iters):
        v = np.einsum("nij,nj->ni", cov, v)
        v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    return v


def pca_tangents(points: np.ndarray, neighbors: np.ndarray, init: np.ndarray | None = None) -> np.ndarray:
    """Return the principal axis of each point's neighbourhood (itself plus neighbors)."""
    return principal_axes(_covariances(points, neighbors), init)


def pca_frame(points: np.ndarray, neighbors: np.ndarray, init: np.ndarray | None = None):
    """Return (principal axis (N, 3), spread across it sqrt(l2) (N,)) of each neighbourhood.

    The spread is the standard deviation across the principal axis: about 0.7 x the
    radius on a tube's surface, near 0 once the neighbourhood has collapsed to a line.
    """
    cov = _covariances(points, neighbors)
    t = principal_axes(cov, init)
    total = np.trace(cov, axis1=1, axis2=2)
    along = np.einsum("ni,nij,nj->n", t, cov, t)
    n = neighbors.shape[1] + 1
    return t, np.sqrt(np.maximum(total - along, 0.0) / n)


def pca_linearity(points: np.ndarray, neighbors: np.ndarray) -> np.ndarray:
    """Return (l1 - l2) / l1 per neighbourhood: 1 for a line, 0 for a blob or a plane."""
    w = np.linalg.eigvalsh(_covariances(points, neighbors))
    return (w[:, 2] - w[:, 1]) / np.maximum(w[:, 2], 1e-30)


@dataclass
class GeometricProvider:
    """Local-PCA tangent and kNN density, normalised to mean 1.

    Parameters
    ----------
    k_density : int, default 8
        Neighbours for the density estimate rho_i ~ 1 / (mean distance to the k
        nearest)^2 (surface samples: points per area), normalised to mean 1.
    """

    k_density: int = 8
    name: str = "geometric"

    def estimate(self, points: np.ndarray, neighbors: np.ndarray):
        return pca_tangents(points, neighbors), self.density(points, neighbors)

    def density(self, points: np.ndarray, neighbors: np.ndarray) -> np.ndarray:
        """Return rho_i from the first ``k_density`` neighbours' mean distance, mean 1."""
        kd = min(self.k_density, neighbors.shape[1])
        d = np.linalg.norm(points[neighbors[:, :kd]] - points[:, None, :], axis=2).mean(1)
        rho = 1.0 / np.maximum(d, 1e-12) ** 2
        rho = np.clip(rho / rho.mean(), 0.05, 20.0)
        return rho / rho.mean()


def learned_provider(folder=None) -> DirectionDensityProvider:
    """Return the learned provider with the weights in ``folder`` (default: shipped; needs torch)."""
    try:
        from .learned.provider import shipped  # torch is optional: imported only here
    except ImportError as e:
        raise RootscopeError(
            f"the learned direction provider needs torch ({e}); install it with pip install 'rootscope[lm]'"
        ) from e
    return shipped(folder=folder)


PROVIDERS: dict[str, Callable[[], DirectionDensityProvider]] = {
    "geometric": GeometricProvider,
    "learned": learned_provider,
}


def get_provider(name_or_obj) -> DirectionDensityProvider:
    """Return a provider by name ("geometric", "learned", "learned:MODEL_DIR") or pass an object through.

    "learned" loads the weights shipped in the package; "learned:MODEL_DIR" the weights of a
    ``rootscope train-directions`` run folder.
    """
    if isinstance(name_or_obj, str) and name_or_obj.startswith("learned:"):
        return learned_provider(name_or_obj[len("learned:") :])
    if isinstance(name_or_obj, str):
        if name_or_obj not in PROVIDERS:
            raise RootscopeError(f"unknown direction provider {name_or_obj!r}; valid: {', '.join(PROVIDERS)}")
        return PROVIDERS[name_or_obj]()
    return name_or_obj
