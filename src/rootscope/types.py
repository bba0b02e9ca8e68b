"""The typed results passed from stage to stage: PointCloud, Contraction, SkeletonGraph, RootTree."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .units import Units


@dataclass
class PointCloud:
    """An (N, 3) float64 array of points with its length unit.

    ``units`` is what the user or the file said (mm, cm, m); ``Units.UNKNOWN`` when
    neither did. Every length trait is reported in these units.
    """

    points: np.ndarray
    units: str = Units.UNKNOWN  # any unit name; a Units value once constructed
    source: str | None = None

    def __post_init__(self):
        self.points = np.ascontiguousarray(self.points, dtype=np.float64).reshape(-1, 3)
        self.units = Units.parse(self.units)

    def __len__(self) -> int:
        return len(self.points)


@dataclass
class Contraction:
    """The result of W-LBC: contracted positions for the (cleaned) input points.

    ``points`` are the contracted positions S, ``original`` the positions X they came
    from (same order), ``tangents``/``density`` the t_i and rho_i used for the weights,
    ``energy`` the total energy after each iteration (the stopping rule reads it), from the
    iteration before the alpha schedule saturates on; NaN before that (the rule does not read it).
    """

    points: np.ndarray
    original: np.ndarray
    tangents: np.ndarray
    density: np.ndarray
    iterations: int
    energy: list = field(default_factory=list)
    converged: bool = False
    pairs: tuple | None = None  # (i, j) input-neighbour pairs of the fixed connectivity
    spacing: float = 0.0  # h: median nearest-neighbour distance of the input
    neighbors: np.ndarray | None = None  # (N, k) kNN of ``original``, nearest first: the connectivity's


@dataclass
class SkeletonGraph:
    """A loop-free skeleton: node positions, undirected edges, per-node radius.

    ``base`` is the index of the node at the top of the root system; ``resolution`` the
    scanner resolution the graph was judged at (the visibility rule's; 0: none known).
    """

    nodes: np.ndarray  # (K, 3)
    edges: np.ndarray  # (E, 2) int
    radii: np.ndarray  # (K,)
    base: int = 0
    resolution: float = 0.0

    def degrees(self) -> np.ndarray:
        return np.bincount(self.edges.ravel(), minlength=len(self.nodes))

    def edge_lengths(self) -> np.ndarray:
        if len(self.edges) == 0:
            return np.zeros(0)
        d = self.nodes[self.edges[:, 0]] - self.nodes[self.edges[:, 1]]
        return np.sqrt((d * d).sum(1))


@dataclass
class Root:
    """One root: a polyline from its start to its tip, as RSML stores it.

    For a lateral, ``points[0]`` is the branching node on the parent (so the length
    includes the segment from the parent's axis, as CPlantBox counts it), and
    ``parent_node`` is the index of that node in the parent's polyline.
    ``order`` is 1 for roots that start at the base (primary, seminal, crown roots),
    2 for their laterals, and so on.
    """

    id: int
    points: np.ndarray  # (M, 3)
    radii: np.ndarray  # (M,)
    parent: int = -1  # id of the parent root, -1 for a first-order root
    parent_node: int = -1  # index into the parent's points where this root branches
    order: int = 1
    label: str = ""

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        self.radii = np.asarray(self.radii, dtype=np.float64).reshape(-1)
        if len(self.radii) != len(self.points):
            raise ValueError("Root.radii must have one value per point")

    @property
    def length(self) -> float:
        if len(self.points) < 2:
            return 0.0
        return float(np.sqrt((np.diff(self.points, axis=0) ** 2).sum(1)).sum())


@dataclass
class RootTree:
    """A root system decomposed into roots (parent/child, order), rooted at the base.

    ``roots`` are ordered so that a parent always comes before its children.
    ``up`` is the unit vector pointing from the soil towards the shoot.
    """

    roots: list
    units: str = Units.UNKNOWN  # any unit name; a Units value once constructed
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    base: np.ndarray | None = None
    source: str | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        self.units = Units.parse(self.units)
        self.up = np.asarray(self.up, dtype=np.float64)
        self.up = self.up / np.linalg.norm(self.up)
        if self.base is None and self.roots:
            self.base = self.roots[0].points[0].copy()

    def __len__(self) -> int:
        return len(self.roots)

    def by_id(self) -> dict:
        return {r.id: r for r in self.roots}

    def children(self) -> dict:
        """Map root id -> list of child roots."""
        out: dict[int, list[Root]] = {r.id: [] for r in self.roots}
        for r in self.roots:
            if r.parent >= 0 and r.parent in out:
                out[r.parent].append(r)
        return out

    def all_points(self) -> np.ndarray:
        if not self.roots:
            return np.zeros((0, 3))
        return np.vstack([r.points for r in self.roots])

    def segments(self):
        """Return (starts (S,3), ends (S,3), radii at start (S,), root index (S,))."""
        starts, ends, rad, idx = [], [], [], []
        for k, r in enumerate(self.roots):
            if len(r.points) < 2:
                continue
            starts.append(r.points[:-1])
            ends.append(r.points[1:])
            rad.append(0.5 * (r.radii[:-1] + r.radii[1:]))
            idx.append(np.full(len(r.points) - 1, k))
        if not starts:
            z = np.zeros((0, 3))
            return z, z, np.zeros(0), np.zeros(0, dtype=int)
        return np.vstack(starts), np.vstack(ends), np.concatenate(rad), np.concatenate(idx)
