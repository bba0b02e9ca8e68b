"""PNG pictures of a root tree (three orthographic views) and of the pipeline stages.

Matplotlib is used through ``Figure`` + ``FigureCanvasAgg`` directly, so no global
backend or pyplot state is touched, and it is imported only when a picture is drawn.
Polylines go into one ``LineCollection`` per panel, so a tree of hundreds of roots
draws in a fraction of a second. Files are written atomically: a temporary file in
the target directory is renamed over the destination only once it is complete.
"""

from __future__ import annotations

import os

import numpy as np

from .errors import shown
from .io.writers import atomic_open
from .types import Contraction, PointCloud, RootTree, SkeletonGraph

__all__ = ["render_tree_png", "render_debug_png", "view_frame"]

MAX_POINTS = 50_000
ORDER_COLOURS = {1: "#7f2704", 2: "#e6550d", 3: "#3182bd", 4: "#31a354"}
ORDER_WIDTHS = {1: 1.8, 2: 1.1, 3: 0.8, 4: 0.6}
POINT_COLOUR = "0.55"
_AXIS = "xyz"


def view_frame(up=None):
    """Return ``(R, names)``: a 3x3 matrix whose rows are (horizontal 1, horizontal 2,
    vertical) directions, and their axis names.

    When ``up`` is (close to) a coordinate axis the axes are just permuted (and the
    vertical one negated for a negative axis): +z up gives x, y, z. Otherwise an
    orthonormal frame with ``up`` as the vertical is built (names "u", "v", "up").
    """
    u = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=np.float64).reshape(3)
    norm = np.linalg.norm(u)
    if not np.isfinite(norm) or norm == 0:
        u, norm = np.array([0.0, 0.0, 1.0]), 1.0
    u = u / norm
    k = int(np.argmax(np.abs(u)))
    if abs(u[k]) > 0.999:
        a, b = (k + 1) % 3, (k + 2) % 3
        sign = 1.0 if u[k] > 0 else -1.0
        R = np.zeros((3, 3))
        R[0, a] = 1.0
        R[1, b] = sign  # keep the frame right-handed when the vertical is flipped
        R[2, k] = sign
        names = (_AXIS[a], _AXIS[b] if sign > 0 else "-" + _AXIS[b], _AXIS[k] if sign > 0 else "-" + _AXIS[k])
        return R, names
    ref = np.eye(3)[int(np.argmin(np.abs(u)))]
    e1 = ref - u * (ref @ u)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    return np.vstack([e1, e2, u]), ("u", "v", "up")


# (horizontal, vertical) row indices of the frame for each view
_VIEWS = (("front", 0, 2), ("side", 1, 2), ("top", 0, 1))


def _label(name: str, units: str) -> str:
    return f"{name} ({units})" if units and units != "unknown" else name


def _subsample(points, limit: int = MAX_POINTS) -> np.ndarray:
    if points is None:
        return np.zeros((0, 3))
    if isinstance(points, PointCloud):
        p = points.points
    elif isinstance(points, Contraction):
        p = points.points
    else:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) > limit:
        idx = np.random.default_rng(0).choice(len(p), limit, replace=False)
        p = p[np.sort(idx)]
    return p[np.isfinite(p).all(axis=1)]


def _limits(arrays, margin: float = 0.04):
    pts = [a for a in arrays if a is not None and len(a)]
    if not pts:
        return np.array([[-1.0, 1.0]] * 3)
    allp = np.vstack([a.reshape(-1, a.shape[-1]) for a in pts])
    allp = allp[np.isfinite(allp).all(axis=1)]
    if not len(allp):
        return np.array([[-1.0, 1.0]] * 3)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = hi - lo
    pad = np.maximum(span * margin, max(float(span.max()) * 0.01, 1e-9))
    return np.stack([lo - pad, hi + pad], axis=1)


def _new_figure(width: float, height: float):
    # matplotlib takes seconds to import: only when a picture is drawn
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _write_atomic(fig, path, dpi: int) -> None:
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=dpi)


def _draw_points(ax, p2: np.ndarray, colour=POINT_COLOUR, size=1.0, alpha=0.35):
    if len(p2):
        ax.plot(
            p2[:, 0],
            p2[:, 1],
            linestyle="none",
            marker=".",
            markersize=size,
            markeredgewidth=0,
            color=colour,
            alpha=alpha,
            rasterized=True,
        )


def _setup_axes(ax, lim_h, lim_v, xlabel, ylabel, title):
    ax.set_xlim(*lim_h)
    ax.set_ylim(*lim_v)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.tick_params(labelsize=8)


def render_tree_png(tree: RootTree, path, *, points=None, title: str | None = None, dpi: int = 110) -> str:
    """Write a PNG with front, side and top orthographic views of ``tree``.

    Root polylines are coloured by order (1, 2, 3, 4+; legend shows the counts);
    ``points`` (array, PointCloud or Contraction), when given, are drawn faintly in
    grey underneath, subsampled to at most 50 000. ``tree.up`` is drawn vertical in
    the front and side views. Returns the path written.
    """
    from matplotlib.collections import LineCollection  # matplotlib: see _new_figure
    from matplotlib.lines import Line2D

    R, names = view_frame(tree.up)
    orders = np.array([max(int(r.order), 1) for r in tree.roots], dtype=np.int64)
    # one polyline per root (far fewer paths than one per segment); low orders are
    # drawn last so the main axes stay on top
    draw = [k for k in np.argsort(-np.minimum(orders, 4), kind="stable") if len(tree.roots[k].points) >= 2]
    polys = [tree.roots[k].points @ R.T for k in draw]
    line_c = [ORDER_COLOURS[min(int(orders[k]), 4)] for k in draw]
    line_w = [ORDER_WIDTHS[min(int(orders[k]), 4)] for k in draw]
    pts = _subsample(points) @ R.T
    single = [r.points[:1] @ R.T for r in tree.roots if len(r.points) == 1]
    lim = _limits(polys + [pts] + single)

    fig = _new_figure(15.0, 6.2)
    axes = fig.subplots(1, 3)
    units = tree.units
    for ax, (vname, h, v) in zip(axes, _VIEWS, strict=True):
        _draw_points(ax, pts[:, [h, v]])
        if polys:
            lc = LineCollection(
                [q[:, [h, v]] for q in polys], colors=line_c, linewidths=line_w, capstyle="round", joinstyle="round"
            )
            ax.add_collection(lc)
        if single:
            s = np.vstack(single)
            ax.plot(s[:, h], s[:, v], "o", markersize=2, color=ORDER_COLOURS[1])
        _setup_axes(
            ax, lim[h], lim[v], _label(names[h], units), _label(names[v], units), f"{vname} ({names[h]}, {names[v]})"
        )

    handles = []
    for o in range(1, 5):
        n = int(np.count_nonzero(np.minimum(orders, 4) == o)) if len(orders) else 0
        if n:
            lab = f"order {o}" if o < 4 else "order 4+"
            handles.append(Line2D([0], [0], color=ORDER_COLOURS[o], lw=2, label=f"{lab} ({n})"))
    if handles:
        axes[0].legend(handles=handles, loc="lower left", fontsize=8, framealpha=0.8)
    if not tree.roots:
        for ax in axes:
            ax.text(0.5, 0.5, "no roots", transform=ax.transAxes, ha="center", va="center")
    head = title if title is not None else (os.path.basename(tree.source) if tree.source else "root system")
    n = len(tree.roots)
    fig.suptitle(f"{shown(head)} \u2014 {n} root{'' if n == 1 else 's'}", fontsize=12)
    # fixed margins, not tight_layout: that draws the whole figure once more to measure
    # the labels (~0.15 s of every `rootscope skeleton`); these fit the three panels' labels
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.1, top=0.87, wspace=0.22)
    _write_atomic(fig, path, dpi)
    return os.fspath(path)


def _graph_arrays(graph):
    nodes = np.asarray(graph.nodes, dtype=np.float64).reshape(-1, 3)
    edges = np.asarray(graph.edges, dtype=np.int64).reshape(-1, 2)
    return nodes, edges


def render_debug_png(
    path,
    *,
    original,
    contracted=None,
    graph: SkeletonGraph | None = None,
    pruned_graph: SkeletonGraph | None = None,
    up=None,
    units: str | None = None,
    title: str | None = None,
    dpi: int = 100,
) -> str:
    """Write a PlantCV-style debug picture: the stages side by side in the front view.

    Panels, in order and only for the inputs given: original points, contracted
    points (over the original, faint), skeleton graph before pruning, after pruning.
    Graph panels mark tips (degree 1) in red, branch nodes (degree >= 3) in blue and
    the base as a black star. All panels share one scale. Returns the path written.
    """
    R, names = view_frame(up)
    if units is None:
        units = original.units if isinstance(original, PointCloud) else "unknown"
    orig = _subsample(original) @ R.T
    # (name, points, None) or (name, None, graph)
    panels: list[tuple[str, np.ndarray | None, SkeletonGraph | None]] = [("original", orig, None)]
    if contracted is not None:
        panels.append(("contracted", _subsample(contracted) @ R.T, None))
    for name, g in (("graph", graph), ("pruned graph", pruned_graph)):
        if g is not None:
            panels.append((name, None, g))

    graph_nodes = [(_graph_arrays(g)[0] @ R.T) for _, _, g in panels if g is not None]
    lim = _limits([orig] + [p for _, p, _ in panels if p is not None] + graph_nodes)
    h, v = 0, 2
    fig = _new_figure(4.2 * len(panels), 6.0)
    axes = np.atleast_1d(fig.subplots(1, len(panels), sharex=True, sharey=True))
    for ax, (name, p, g) in zip(axes, panels, strict=True):
        extra = ""
        if p is not None:
            if name == "original":
                _draw_points(ax, p[:, [h, v]], colour="0.3", size=1.2, alpha=0.5)
            else:
                _draw_points(ax, orig[:, [h, v]], alpha=0.15)
                _draw_points(ax, p[:, [h, v]], colour="#d95f02", size=1.5, alpha=0.6)
            extra = f"{len(p)} pts"
        else:
            assert g is not None  # a panel without points has a graph
            nodes, edges = _graph_arrays(g)
            n3 = nodes @ R.T
            _draw_points(ax, orig[:, [h, v]], alpha=0.12)
            if len(edges):
                # all edges as one NaN-separated path: one draw call however many edges
                segs = np.full((len(edges), 3, 2), np.nan)
                segs[:, :2] = n3[edges][:, :, [h, v]]
                ax.plot(segs[:, :, 0].ravel(), segs[:, :, 1].ravel(), "-", color="#1b9e77", lw=0.9)
            deg = np.bincount(edges.ravel(), minlength=len(nodes)) if len(nodes) else np.zeros(0, int)
            tips, branch = n3[deg == 1], n3[deg >= 3]
            if len(tips):
                ax.plot(tips[:, h], tips[:, v], "o", color="#e41a1c", markersize=2.5, markeredgewidth=0)
            if len(branch):
                ax.plot(branch[:, h], branch[:, v], "o", color="#377eb8", markersize=2.5, markeredgewidth=0)
            if 0 <= int(g.base) < len(nodes):
                b = n3[int(g.base)]
                ax.plot([b[h]], [b[v]], "*", color="black", markersize=9)
            extra = f"{len(nodes)} nodes, {len(edges)} edges, {len(tips)} tips"
        _setup_axes(ax, lim[h], lim[v], _label(names[h], units), _label(names[v], units), f"{name}\n{extra}")
    if title:
        fig.suptitle(title, fontsize=11)
        fig.tight_layout(rect=(0, 0, 1, 0.95))
    else:
        fig.tight_layout()
    _write_atomic(fig, path, dpi)
    return os.fspath(path)


def render_tree_pair_png(left: RootTree, right: RootTree, path, *, titles=("truth", "skeleton"), dpi: int = 100) -> str:
    """Write a PNG comparing two trees (front and side views each), coloured by root order."""
    from matplotlib.collections import LineCollection  # matplotlib: see _new_figure

    R, names = view_frame(left.up)
    polys = [[r.points @ R.T for r in t.roots if len(r.points) >= 2] for t in (left, right)]
    cols = [[ORDER_COLOURS[min(max(int(r.order), 1), 4)] for r in t.roots if len(r.points) >= 2] for t in (left, right)]
    lim = _limits(polys[0] + polys[1])
    fig = _new_figure(14.0, 6.5)
    axes = fig.subplots(1, 4)
    for k, (vname, h, v) in enumerate(_VIEWS[:2]):
        for side in (0, 1):
            ax = axes[2 * side + k]
            if polys[side]:
                ax.add_collection(
                    LineCollection([q[:, [h, v]] for q in polys[side]], colors=cols[side], linewidths=1.0)
                )
            _setup_axes(
                ax,
                lim[h],
                lim[v],
                _label(names[h], left.units),
                _label(names[v], left.units),
                f"{titles[side]}\n{vname}",
            )
    fig.tight_layout()
    _write_atomic(fig, path, dpi)
    return os.fspath(path)
