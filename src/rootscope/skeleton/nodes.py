"""Skeleton nodes from contracted points: grouping, per-node direction and radius."""

from __future__ import annotations

import numpy as np


def cluster_nodes(contracted: np.ndarray, spacing: float):
    """Return (node positions (K, 3), label of each point (N,)): the points grouped on a grid
    of ``spacing``, so the node count follows root length, not point count."""
    key = np.floor((contracted - contracted.min(0)) / spacing).astype(np.int64)
    dims = key.max(0) + 1
    flat = (key[:, 0] * dims[1] + key[:, 1]) * dims[2] + key[:, 2]
    _, labels = np.unique(flat, return_inverse=True)
    labels = labels.ravel()
    k = labels.max() + 1
    cnt = np.bincount(labels, minlength=k).astype(np.float64)
    nodes = np.stack([np.bincount(labels, contracted[:, a], k) for a in range(3)], 1) / cnt[:, None]
    return nodes, labels


def node_tangents(nodes: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Return a unit direction per node from its graph neighbours (PCA of node + neighbours)."""
    k = len(nodes)
    t = np.zeros((k, 3))
    if len(edges) == 0:
        return t
    u, v = np.concatenate([edges[:, 0], edges[:, 1]]), np.concatenate([edges[:, 1], edges[:, 0]])
    cnt = 1.0 + np.bincount(u, minlength=k)
    s1 = nodes + np.stack([np.bincount(u, nodes[v, a], k) for a in range(3)], 1)
    outer = nodes[:, :, None] * nodes[:, None, :]
    s2 = outer.copy()
    ov = outer[v]
    for a in range(3):
        for b in range(3):
            s2[:, a, b] += np.bincount(u, ov[:, a, b], k)
    mean = s1 / cnt[:, None]
    cov = s2 / cnt[:, None, None] - mean[:, :, None] * mean[:, None, :]
    has = cnt > 1
    t[has] = np.linalg.eigh(cov[has])[1][:, :, 2]
    return t


def estimate_radii(nodes: np.ndarray, tangents: np.ndarray, labels: np.ndarray, original: np.ndarray) -> np.ndarray:
    """Return per-node median distance of its input points to the node's axis line."""
    d = original - nodes[labels]
    t = tangents[labels]
    r = np.linalg.norm(d - (d * t).sum(1, keepdims=True) * t, axis=1)
    k = len(nodes)
    order = np.lexsort((r, labels))  # by node, then by distance
    starts = np.searchsorted(labels[order], np.arange(k))
    cnt = np.bincount(labels, minlength=k)
    out = np.zeros(k)
    has = cnt > 0
    lo = order[starts[has] + (cnt[has] - 1) // 2]
    hi = order[starts[has] + cnt[has] // 2]
    out[has] = 0.5 * (r[lo] + r[hi])
    return out


def members(labels: np.ndarray, k: int) -> list:
    """Return, per node, the indices of the input points grouped into it."""
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(k + 1))
    return [order[bounds[u] : bounds[u + 1]] for u in range(k)]
