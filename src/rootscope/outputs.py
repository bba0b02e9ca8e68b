"""Writing everything one skeleton produced, each file atomically."""

from __future__ import annotations

from pathlib import Path

from .io import write_roots_csv, write_rsml, write_skeleton_ply, write_traits_json
from .io.writers import check_writable_dir
from .render import render_debug_png, render_tree_png
from .skeleton.pipeline import Skeleton
from .version import __version__


def output_paths(out_dir, stem: str) -> dict:
    """Return the output file paths for a scan stem."""
    d = Path(out_dir)
    return {
        "rsml": d / f"{stem}.rsml",
        "skeleton_ply": d / f"{stem}.skeleton.ply",
        "traits_json": d / f"{stem}.traits.json",
        "roots_csv": d / f"{stem}.roots.csv",
        "png": d / f"{stem}.png",
    }


def write_skeleton_outputs(sk: Skeleton, out_dir, stem: str | None = None, *, debug: bool = False) -> dict:
    """Write the five outputs of ``rootscope skeleton`` (plus a debug PNG); return their paths."""
    out = check_writable_dir(out_dir)
    if stem is None:
        stem = Path(sk.cloud.source).stem if sk.cloud.source else "scan"
    paths = output_paths(out, stem)
    units = sk.tree.units
    write_rsml(
        sk.tree,
        paths["rsml"],
        plant_label=stem,
        extra_metadata={"source": sk.cloud.source or "", "method": "rootscope W-LBC"},
    )
    write_skeleton_ply(sk.graph, paths["skeleton_ply"], units)
    write_traits_json(
        sk.traits,
        paths["traits_json"],
        extra={
            "file": sk.cloud.source or "",
            "n_points": len(sk.cloud),
            "n_points_contracted": len(sk.points),
            "n_outliers": sk.n_outliers,
            "voxel_size": sk.voxel_size,
            "contraction_iterations": sk.contraction.iterations,
            "seconds": {k: round(v, 4) for k, v in sk.seconds.items()},
            "rootscope_version": __version__,
            "settings": sk.config.to_dict(),
        },
    )
    write_roots_csv(sk.tree, paths["roots_csv"])
    render_tree_png(
        sk.tree, paths["png"], points=sk.points, title=f"{stem}: total length {sk.traits.total_length:.1f} {units}"
    )
    if debug:
        paths["debug_png"] = out / f"{stem}.debug.png"
        render_debug_png(
            paths["debug_png"],
            original=sk.points,
            contracted=sk.contraction.points,
            graph=sk.debug.get("mst"),
            pruned_graph=sk.graph,
            up=sk.tree.up,
            units=units,
        )
    return paths
