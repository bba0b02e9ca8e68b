"""Writing everything one skeleton produced, as one unit: all five files or none.

The files are written into a hidden temporary folder beside the outputs
(``DIR/.<stem>.<random>.partial``) and moved into place together by
``io.writers.publish``, with interrupts held back for those few renames; an error or a
Ctrl-C before that removes the temporary folder, so a scan's outputs are complete or
absent, never four of five.
"""

from __future__ import annotations

import shutil
import uuid
from pathlib import Path

from .errors import RootscopeError, shown
from .io import write_roots_csv, write_rsml, write_skeleton_ply, write_traits_json
from .io.writers import check_writable_dir, publish
from .skeleton.pipeline import Skeleton
from .version import __version__

PARTIAL_SUFFIX = ".partial"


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


def plural(n: int, word: str) -> str:
    """Return "1 root", "2 roots"."""
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def run_record(sk: Skeleton, extra: dict | None = None) -> dict:
    """Return what traits.json records besides the traits: the input, the run's settings
    (up, method, target points, resolution... as ``settings``), the resolution the
    visibility rule used, timings, the plausibility verdict and the rootscope version."""
    rec = {
        "file": shown(sk.cloud.source or ""),
        "n_points": len(sk.cloud),
        "n_points_contracted": len(sk.points),
        "n_outliers": sk.n_outliers,
        "voxel_size": sk.voxel_size,
        "resolution": sk.resolution,
        "contraction_iterations": sk.contraction.iterations,
        "seconds": {k: round(v, 4) for k, v in sk.seconds.items()},
        "plausibility": sk.plausibility.to_dict() if sk.plausibility is not None else None,
        "rootscope_version": __version__,
        "settings": sk.config.to_dict(),
    }
    rec.update(extra or {})
    return rec


def write_skeleton_outputs(
    sk: Skeleton,
    out_dir,
    stem: str | None = None,
    *,
    debug: bool = False,
    extra: dict | None = None,
    png: bool = True,
    drawer=None,
) -> dict:
    """Write the five outputs of ``rootscope skeleton`` (plus a debug PNG) as one unit;
    return their paths. ``extra`` adds keys to traits.json (the CLI adds the read time);
    ``png=False`` leaves out the picture (``rootscope batch --outputs`` without ``--png``);
    a ``drawer.Drawer`` draws it in its second process while the other files are written."""
    out = check_writable_dir(out_dir)
    if stem is None:
        stem = Path(sk.cloud.source).stem if sk.cloud.source else "scan"
    paths = output_paths(out, stem)
    if not png:
        del paths["png"]
    if debug:
        paths["debug_png"] = out / f"{stem}.debug.png"
    tmp = out / f".{stem}.{uuid.uuid4().hex[:12]}{PARTIAL_SUFFIX}"
    try:
        tmp.mkdir()
    except OSError as e:
        raise RootscopeError(f"cannot write: {e.strerror or e}", out) from None
    try:
        staged = {k: tmp / p.name for k, p in paths.items()}
        _write_all(sk, staged, shown(stem), debug, extra, drawer)
        publish([(staged[k], paths[k]) for k in paths])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return paths


def _write_all(sk: Skeleton, paths: dict, label: str, debug: bool, extra: dict | None, drawer=None) -> None:
    units = sk.tree.units
    title = f"{label}: total length {sk.traits.total_length:.1f} {units}"
    picture = None
    if "png" in paths and drawer is not None:  # drawn beside the four files below
        picture = drawer.draw(sk.tree, paths["png"], points=sk.points, title=title)
    try:
        method = {"wlbc": "W-LBC", "lbc": "LBC"}.get(sk.config.method, sk.config.method)
        meta = {"source": shown(sk.cloud.source or ""), "method": f"rootscope {method}"}
        meta["scanner-resolution"] = repr(float(sk.resolution))
        write_rsml(sk.tree, paths["rsml"], plant_label=label, extra_metadata=meta)
        write_skeleton_ply(sk.graph, paths["skeleton_ply"], units)
        write_traits_json(sk.traits, paths["traits_json"], extra=run_record(sk, extra))
        write_roots_csv(sk.tree, paths["roots_csv"])
        if picture is not None:
            picture()
    finally:
        if drawer is not None:  # a file failed or Ctrl-C came before the picture was in:
            drawer.abandon()  # stop the drawing before the staged folder is removed
    if ("png" not in paths or picture is not None) and not debug:
        return
    # matplotlib costs ~0.3 s to import: only a run that draws a picture pays it
    from .render import render_debug_png, render_tree_png

    if "png" in paths and picture is None:
        render_tree_png(sk.tree, paths["png"], points=sk.points, title=title)
    if debug:
        render_debug_png(
            paths["debug_png"],
            original=sk.points,
            contracted=sk.contraction.points,
            graph=sk.debug.get("mst"),
            pruned_graph=sk.graph,
            up=sk.tree.up,
            units=units,
        )


def stale_partials(out_dir) -> list:
    """Return the temporary folders a killed run left in ``out_dir`` (``.*.partial``)."""
    d = Path(out_dir)
    if not d.is_dir():
        return []
    return [p for p in d.glob(f".*{PARTIAL_SUFFIX}") if p.is_dir()]
