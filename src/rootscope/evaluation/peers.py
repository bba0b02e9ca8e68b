"""Peer skeleton methods for the benchmark, each run in its own virtual environment.

A peer is another tool that turns a point cloud into a skeleton. Each one runs as a
subprocess with the python of its own venv (set up by ``benchmarks/peers/install.sh``
under ``$ROOTSCOPE_PEERS``, default ``~/.cache/rootscope-peers``), through a runner
script in ``benchmarks/peers/`` that reads the raw scan (an .npy the adapter writes) and
writes the peer's own output as JSON. The adapter here turns that JSON into a
SkeletonGraph and decomposes it into a RootTree with ``rootscope.skeleton.roots.decompose``, so
the same trait code (``rootscope.skeleton.traits.compute_traits``) scores every method.

Peers:

- ``pc-skeletor`` 1.0.0, its LBC (Laplacian-based contraction, Cao et al. 2010):
  ``benchmarks/peers/run_pcskeletor.py``; nodes and edges of its topology graph.
- ``pytlidar`` (PyTLidar, TreeQSM's Python port): ``benchmarks/peers/run_pytlidar.py``;
  the fitted cylinders (start, end, radius, parent cylinder).

What the adapter adds, and what it does not: a peer graph is made a tree only where it
must be (the piece with most skeleton length, a minimum spanning tree if it has loops,
the base at its highest node along ``up``); radii are read from the cylinders (PyTLidar)
or, for pc-skeletor, which has none, estimated from the input points around each edge.
There is **no pruning** of spurs, no gap reconnection, no junction refinement
(``refine_junctions``) and no visibility filter: the peers' graphs are scored as the
peers produced them, which is the honest comparison.

Adding a peer: a runner script that writes JSON, a converter to SkeletonGraph, and an
entry in ``PEERS``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree
from scipy.spatial import cKDTree

from ..skeleton.clean import downsample_to_count
from ..skeleton.roots import decompose
from ..types import RootTree, SkeletonGraph

PEERS_ENV = "ROOTSCOPE_PEERS"
RUNNERS_ENV = "ROOTSCOPE_PEER_RUNNERS"
DEFAULT_PEERS_DIR = "~/.cache/rootscope-peers"
INSTALL_HINT = "bash benchmarks/peers/install.sh"


class PeerError(Exception):
    """A peer is not installed, failed, timed out, or wrote output that cannot be read."""


def peers_dir() -> Path:
    """Return the folder holding the peer venvs: $ROOTSCOPE_PEERS or ~/.cache/rootscope-peers."""
    return Path(os.environ.get(PEERS_ENV) or DEFAULT_PEERS_DIR).expanduser()


def runners_dir() -> Path:
    """Return the folder of the runner scripts: $ROOTSCOPE_PEER_RUNNERS or the repo's benchmarks/peers."""
    env = os.environ.get(RUNNERS_ENV)
    if env:
        return Path(env).expanduser()
    return Path(__file__).resolve().parents[3] / "benchmarks" / "peers"


@dataclass
class PeerResult:
    """One peer run: the root tree and graph it gave, its wall time, and its raw output."""

    tree: RootTree
    graph: SkeletonGraph
    seconds: float  # wall time of the whole subprocess (interpreter start, imports, the method)
    raw: Path  # the peer's JSON output
    peer_seconds: float = float("nan")  # the method alone, as the runner timed it
    info: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- graph helpers


def _as_tree(nodes, edges, radii, up, weights=None) -> SkeletonGraph:
    """Return the loop-free piece with most edge length, based at its highest node along up.

    Self-loops and duplicate edges are dropped; a piece with loops is replaced by its
    minimum spanning tree over the given edges, weighted by length.
    """
    nodes = np.asarray(nodes, dtype=np.float64).reshape(-1, 3)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    radii = np.asarray(radii, dtype=np.float64).reshape(-1)
    k = len(nodes)
    if k < 2 or len(edges) == 0:
        raise ValueError(f"the peer's graph has {k} nodes and {len(edges)} edges: no skeleton")
    if not np.isfinite(nodes).all():
        raise ValueError("the peer's graph has non-finite node positions")
    if edges.min() < 0 or edges.max() >= k:
        raise ValueError(f"the peer's graph has edges to nodes outside 0..{k - 1}")
    edges = edges[edges[:, 0] != edges[:, 1]]
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    if len(edges) == 0:
        raise ValueError("the peer's graph has only self-loops")
    ln = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1)
    w = np.maximum(ln, 1e-12 * max(float(ln.max()), 1.0))  # 0 would mean "no edge"
    G = sp.coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(k, k)).tocsr()
    T = minimum_spanning_tree(G).tocoo()  # a tree's own edges where it has no loop
    edges = np.stack([T.row, T.col], 1).astype(np.int64)
    ln = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1)
    _, comp = connected_components(T, directed=False)
    size = np.bincount(comp[edges[:, 0]], weights=ln, minlength=comp.max() + 1)
    count = np.bincount(comp[edges[:, 0]], minlength=comp.max() + 1)
    main = int(np.lexsort((count, size))[-1])  # most length, then most edges
    keep = np.flatnonzero(comp == main)
    remap = -np.ones(k, dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    e = remap[edges[comp[edges[:, 0]] == main]]
    sub = nodes[keep]
    up = np.asarray(up, dtype=np.float64)
    base = int(np.argmax(sub @ (up / np.linalg.norm(up))))
    return SkeletonGraph(nodes=sub, edges=e, radii=radii[keep], base=base)


def estimate_edge_radii(nodes, edges, points) -> np.ndarray:
    """Return a per-node radius: the median distance of the input points to their nearest edge.

    Each edge is sampled along its length; a point belongs to the edge of its nearest
    sample. A node takes the median over its edges; an edge without points takes the
    median of all edges.
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    k = len(nodes)
    if len(edges) == 0 or len(points) == 0:
        return np.zeros(k)
    a, b = nodes[edges[:, 0]], nodes[edges[:, 1]]
    ln = np.linalg.norm(b - a, axis=1)
    diag = float(np.linalg.norm(points.max(0) - points.min(0))) or 1.0
    step = max(float(ln.sum()) / 200_000.0, diag / 4000.0)
    n = np.maximum(1, np.ceil(ln / step).astype(np.int64)) + 1
    eid = np.repeat(np.arange(len(edges)), n)
    t = np.concatenate([np.linspace(0.0, 1.0, m) for m in n])
    samples = a[eid] + t[:, None] * (b - a)[eid]
    dist, idx = cKDTree(samples).query(points)
    owner = eid[idx]
    er = np.full(len(edges), np.nan)
    order = np.argsort(owner, kind="stable")
    bounds = np.searchsorted(owner[order], np.arange(len(edges) + 1))
    for j in range(len(edges)):
        if bounds[j + 1] > bounds[j]:
            er[j] = np.median(dist[order[bounds[j] : bounds[j + 1]]])
    fill = float(np.nanmedian(er)) if np.isfinite(er).any() else 0.0
    er = np.where(np.isfinite(er), er, fill)
    out = np.full(k, fill)
    inc: list = [[] for _ in range(k)]
    for j, (u, v) in enumerate(edges):
        inc[u].append(er[j])
        inc[v].append(er[j])
    for u in range(k):
        if inc[u]:
            out[u] = float(np.median(inc[u]))
    return out


# --------------------------------------------------------------------------- converters


def graph_from_pcskeletor_json(
    data: dict, points: np.ndarray | None = None, up=(0, 0, 1), which: str = "topology"
) -> SkeletonGraph:
    """Return the SkeletonGraph (a tree) of pc-skeletor's output.

    ``which="topology"`` takes ``nodes``/``edges``, pc-skeletor's topology graph (its
    skeleton graph with degree-2 nodes removed: straight chords between junctions and
    tips); ``"skeleton"`` takes ``skeleton_nodes``/``skeleton_edges``, the MST over the
    sampled contracted points before that simplification. The graph is made a tree
    (largest piece, MST if it has loops, base = highest node along ``up``); pc-skeletor
    gives no radii, so they are estimated from ``points`` when given, else 0.
    No pruning: the graph is scored as pc-skeletor made it.
    """
    if which not in ("topology", "skeleton"):
        raise ValueError(f"which must be 'topology' or 'skeleton', got {which!r}")
    nk, ek = ("nodes", "edges") if which == "topology" else ("skeleton_nodes", "skeleton_edges")
    if nk not in data or ek not in data:
        raise ValueError(f"pc-skeletor output has no {nk!r}/{ek!r}")
    nodes = np.asarray(data[nk], dtype=np.float64).reshape(-1, 3)
    edges = np.asarray(data[ek], dtype=np.int64).reshape(-1, 2)
    g = _as_tree(nodes, edges, np.zeros(len(nodes)), up)
    if points is not None and len(points):
        g.radii = estimate_edge_radii(g.nodes, g.edges, points)
    return g


def graph_from_cylinders(data: dict, up=(0, 0, 1)) -> SkeletonGraph:
    """Return the SkeletonGraph (a tree) of a cylinder model (PyTLidar / TreeQSM).

    ``data`` is the runner's JSON or its ``cylinders`` part: ``start`` (C, 3), ``end``
    (C, 3) (or ``axis`` and ``length``), ``radius`` (C,), ``parent`` (C,) (0-based, -1
    for none). Each cylinder is an edge from its start to its end, with the cylinder's
    radius at both; a cylinder's start is joined to its parent's nearest end (the same
    node when they touch, else by an edge). Then as for every peer: the largest piece,
    based at its highest node along ``up``. No pruning.
    """
    cyl = data.get("cylinders", data)
    try:
        start = np.asarray(cyl["start"], dtype=np.float64).reshape(-1, 3)
        if "end" in cyl:
            end = np.asarray(cyl["end"], dtype=np.float64).reshape(-1, 3)
        else:
            ax = np.asarray(cyl["axis"], dtype=np.float64).reshape(-1, 3)
            end = start + ax * np.asarray(cyl["length"], dtype=np.float64).reshape(-1, 1)
        radius = np.asarray(cyl["radius"], dtype=np.float64).reshape(-1)
        parent = np.asarray(cyl["parent"], dtype=np.int64).reshape(-1)
    except KeyError as e:
        raise ValueError(f"cylinder output has no {e.args[0]!r}") from None
    c = len(start)
    if c == 0:
        raise ValueError("the cylinder model has no cylinders")
    if not (len(end) == len(radius) == len(parent) == c):
        raise ValueError("cylinder fields differ in length")
    ln = np.linalg.norm(end - start, axis=1)
    ok = np.isfinite(start).all(1) & np.isfinite(end).all(1) & np.isfinite(radius)
    # node 2i = start of cylinder i, 2i+1 = its end
    nodes = np.empty((2 * c, 3))
    nodes[0::2], nodes[1::2] = start, end
    radii = np.repeat(np.where(np.isfinite(radius), radius, 0.0), 2)
    ident = np.arange(2 * c)  # node merging: a start that touches its parent's end
    edges = [(2 * i, 2 * i + 1) for i in range(c) if ok[i]]
    touch = 1e-6 * max(float(np.median(ln[ok])) if ok.any() else 1.0, 1e-12)
    for i in range(c):
        p = parent[i]
        if not ok[i] or p < 0 or p >= c or p == i or not ok[p]:
            continue
        ends = (2 * p, 2 * p + 1)
        d = [np.linalg.norm(nodes[2 * i] - nodes[q]) for q in ends]
        q = ends[int(np.argmin(d))]
        if min(d) <= touch:
            ident[2 * i] = q
        else:
            edges.append((2 * i, q))
    # resolve merges (a chain of touching cylinders merges node by node)
    for u in range(2 * c):
        v = u
        while ident[v] != v:
            v = ident[v]
        ident[u] = v
    merged = ident[np.asarray(edges, dtype=np.int64).reshape(-1, 2)]
    used = np.unique(merged)
    remap = -np.ones(2 * c, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return _as_tree(nodes[used], remap[merged], radii[used], up)


# --------------------------------------------------------------------------- peers


# pc-skeletor's LBC factorises an N x N system per iteration: about 270 s per 100k-point
# scan here. Like rootscope's own contraction (20k points by default), it gets the scan
# down-sampled to this many points, by its own voxel filter inside its timed run.
PCSKELETOR_POINTS = 20000


def pcskeletor_voxel(points: np.ndarray, target: int) -> float:
    """Return the voxel size, in pc-skeletor's normalized units (box side 1.6), giving ~target points."""

    _, _, voxel = downsample_to_count(points, target)
    extent = float((points.max(0) - points.min(0)).max())
    return voxel * 1.6 / extent if extent > 0 else 0.0


@dataclass
class Peer:
    """A peer method: where its venv and runner are, and how its output becomes a graph."""

    name: str
    folder: str  # under peers_dir()
    runner: str  # script name under runners_dir()
    convert: Callable  # (data: dict, points, up) -> SkeletonGraph
    description: str = ""
    extra_args: tuple = ()

    @property
    def venv(self) -> Path:
        return peers_dir() / self.folder / "venv"

    @property
    def python(self) -> Path:
        return self.venv / "bin" / "python"

    @property
    def runner_path(self) -> Path:
        return runners_dir() / self.runner

    def available(self) -> bool:
        """True when the peer's venv python exists (install.sh has set it up)."""
        return self.python.is_file() and self.runner_path.is_file()

    def command(self, points_path: Path, out_path: Path, up, points=None) -> list:
        cmd = [str(self.python), str(self.runner_path), str(points_path), str(out_path)]
        if self.name == "pytlidar":
            cmd += ["--up", *[repr(float(x)) for x in up]]
        if self.name == "pc-skeletor" and points is not None and len(points) > PCSKELETOR_POINTS:
            cmd += ["--down-sample", repr(pcskeletor_voxel(points, PCSKELETOR_POINTS))]
        return cmd + list(self.extra_args)

    def run(
        self,
        points: np.ndarray,
        units: str = "unknown",
        up=(0, 0, 1),
        workdir: Path | None = None,
        timeout: float = 900.0,
    ) -> PeerResult:
        """Run the peer on an (N, 3) point cloud and return its PeerResult.

        The points go to the peer as given (the raw scan, no cleaning by rootscope);
        pc-skeletor is asked to voxel-down-sample clouds above PCSKELETOR_POINTS itself.
        ``workdir`` receives the input .npy, the peer's JSON and its log (a new temporary
        folder when None). Raises PeerError when the peer is not installed, fails, runs
        past ``timeout`` seconds or writes unreadable output.
        """
        if not self.python.is_file():
            raise PeerError(
                f"peer {self.name!r} is not installed: {self.python} does not exist; "
                f"run `{INSTALL_HINT}` (venvs go under ${PEERS_ENV}={peers_dir()})"
            )
        if not self.runner_path.is_file():
            raise PeerError(
                f"peer {self.name!r}: runner script {self.runner_path} not found "
                f"(set ${RUNNERS_ENV} to the folder holding {self.runner})"
            )
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 10 or not np.isfinite(pts).all():
            raise PeerError(f"peer {self.name!r}: need an (N, 3) array of >= 10 finite points, got shape {pts.shape}")
        up = np.asarray(up, dtype=np.float64)
        if up.shape != (3,) or not np.linalg.norm(up) > 0:
            raise PeerError(f"peer {self.name!r}: up must be a non-zero 3-vector, got {up!r}")
        up = up / np.linalg.norm(up)
        wd = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix=f"rootscope-{self.name}-"))
        wd.mkdir(parents=True, exist_ok=True)
        # absolute: the peer runs with the work folder as its cwd, where a relative path
        # (``evaluate skeleton data/benchmark``) names nothing
        wd = wd.resolve()
        src, out, log = wd / f"{self.name}.input.npy", wd / f"{self.name}.json", wd / f"{self.name}.log"
        np.save(src, pts)
        if out.exists():
            out.unlink()
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
        env.update(TQDM_DISABLE="1", MPLBACKEND="Agg", PYTHONNOUSERSITE="1")
        cmd = self.command(src, out, up, pts)
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=wd, env=env)
        except subprocess.TimeoutExpired as e:
            _write_log(log, cmd, e.stdout, e.stderr)
            raise PeerError(
                f"peer {self.name!r} ran past the timeout of {timeout:g} s on {len(pts)} points (log: {log})"
            ) from None
        except OSError as e:
            raise PeerError(f"peer {self.name!r} could not start {self.python}: {e}") from None
        seconds = time.perf_counter() - t0
        _write_log(log, cmd, proc.stdout, proc.stderr)
        if proc.returncode != 0:
            tail = "\n".join((proc.stderr or proc.stdout or "").strip().splitlines()[-5:])
            raise PeerError(
                f"peer {self.name!r} failed (exit {proc.returncode}) on {len(pts)} points: "
                f"{tail or 'no output'} (log: {log})"
            )
        try:
            data = json.loads(out.read_text())
        except (OSError, ValueError) as e:
            raise PeerError(f"peer {self.name!r} wrote no readable output {out}: {e} (log: {log})") from None
        try:
            graph = self.convert(data, pts, up)
        except ValueError as e:
            raise PeerError(f"peer {self.name!r}: its output {out} gives no skeleton: {e}") from None
        tree = decompose(graph, units=units, up=up)
        tree.source = f"peer:{self.name}"
        info = {
            k: data[k]
            for k in ("peer", "version", "method", "params", "inputs", "n_points", "seconds", "seconds_import")
            if k in data
        }
        tree.metadata["peer"] = info
        return PeerResult(
            tree=tree,
            graph=graph,
            seconds=seconds,
            raw=out,
            peer_seconds=float(data.get("seconds", float("nan"))),
            info=info,
        )


def _write_log(path: Path, cmd, stdout, stderr) -> None:
    def text(s):
        return s.decode(errors="replace") if isinstance(s, bytes) else (s or "")

    try:
        path.write_text(
            "$ " + " ".join(map(str, cmd)) + "\n--- stdout\n" + text(stdout) + "\n--- stderr\n" + text(stderr)
        )
    except OSError:  # pragma: no cover - the log is a convenience
        pass


def _pcskeletor(data, points, up):
    return graph_from_pcskeletor_json(data, points=points, up=up)


def _pytlidar(data, points, up):
    return graph_from_cylinders(data, up=up)


PEERS = {
    "pc-skeletor": Peer(
        name="pc-skeletor",
        folder="pc-skeletor",
        runner="run_pcskeletor.py",
        convert=_pcskeletor,
        description="pc-skeletor 1.0.0 LBC (Cao et al. 2010), topology graph",
    ),
    "pytlidar": Peer(
        name="pytlidar",
        folder="pytlidar",
        runner="run_pytlidar.py",
        convert=_pytlidar,
        description="PyTLidar (TreeQSM) cylinder model",
    ),
}


def main(argv=None) -> int:  # pragma: no cover - a convenience: python -m rootscope.evaluation.peers
    """Print which peers are installed."""
    for p in PEERS.values():
        print(f"{p.name:12s} {'installed' if p.available() else 'missing  '} {p.python}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
