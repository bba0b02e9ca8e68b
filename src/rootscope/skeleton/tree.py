"""The rooted tree over skeleton nodes that every graph step and the decomposition walk."""

from __future__ import annotations

import math

import numpy as np


def adjacency(k: int, edges) -> list:
    """Return, per node, the list of its neighbours (in edge order)."""
    adj: list = [[] for _ in range(k)]
    for u, v in edges.tolist() if isinstance(edges, np.ndarray) else edges:
        adj[u].append(v)
        adj[v].append(u)
    return adj


class RootedTree:
    """A tree over node indices rooted at ``base``: parent pointers, child lists, DFS order.

    ``parent[base]`` is -1 and ``parent[u]`` is -2 for nodes the base does not reach
    (``alive`` is False there). ``order`` lists parents before children. Steps that prune
    the tree set ``alive`` to False and edit ``children``; ``parent`` stays as built.
    ``parents`` is ``parent`` as a list, for walks node by node (indexing a list is several
    times faster than indexing a numpy array one element at a time).
    """

    def __init__(self, k: int, edges, base: int):
        self.adj = adjacency(k, edges)
        self.parents: list = [-2] * k
        self.order: list = []
        self._grow(base)
        self._built()
        self.children: list = [[] for _ in range(k)]
        for v in self.order:
            if self.parents[v] >= 0:
                self.children[self.parents[v]].append(v)
        self.base = base

    def _built(self) -> None:
        self.parent = np.array(self.parents, dtype=np.int64)
        self.alive = self.parent != -2
        self._up = [int(p >= 0) for p in self.parents]

    @classmethod
    def forest(cls, k: int, edges) -> RootedTree:
        """Return every piece of a forest rooted at its lowest node index (``base`` is node 0)."""
        T = cls(k, edges, 0)
        for r in range(k):
            if T.parents[r] == -2:
                start = len(T.order)
                T._grow(r)
                for v in T.order[start + 1 :]:
                    T.children[T.parents[v]].append(v)
        T._built()
        return T

    def _grow(self, root: int) -> None:
        """Root the piece of ``root`` at it: depth-first, parents before children."""
        parents = self.parents
        parents[root] = -1
        self.order.append(root)
        stack = [root]
        while stack:
            u = stack.pop()
            for v in self.adj[u]:
                if parents[v] == -2:
                    parents[v] = u
                    self.order.append(v)
                    stack.append(v)

    def degree(self, u: int) -> int:
        return len(self.children[u]) + self._up[u]

    def edges(self) -> np.ndarray:
        """Return the (parent, child) edges of the nodes the base reaches, in DFS order."""
        return np.array([(self.parent[v], v) for v in self.order if self.parent[v] >= 0], dtype=np.int64).reshape(-1, 2)

    def ancestors(self, u: int, limit: int) -> list:
        """Return u and its ancestors, at most ``limit`` steps up."""
        return up_path(self.parents, u, limit)


def up_path(parent, u: int, limit: int) -> list:
    """Return u and its ancestors by ``parent`` pointers (-1 or -2 ends), at most ``limit`` steps.

    ``parent`` is a list or an array; walks that call this many times pass a list."""
    out = [u]
    while parent[out[-1]] >= 0 and len(out) <= limit:
        out.append(parent[out[-1]])
    return out


def parent_distances(nodes: np.ndarray, parents) -> list:
    """Return each node's distance to its parent (0 at the base and unreached nodes), as a
    list of floats: row by row ``sqrt(x . x)``, which is what ``np.linalg.norm`` of one vector
    gives (a vectorised norm differs in the last bit), without its cost per call in walks."""
    p = np.asarray(parents)
    d = nodes - nodes[np.where(p >= 0, p, np.arange(len(p)))]
    return [math.sqrt(r.dot(r)) for r in d]
