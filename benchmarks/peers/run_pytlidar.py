"""Run PyTLidar (TreeQSM's Python port) on a point cloud and write its cylinders as JSON.

Executed with the PyTLidar venv's python (see install.sh), never imported by rootscope:

    python run_pytlidar.py points.npy out.json [--up 0 0 1] [--height 20]

Input: an (N, 3) float .npy (or whitespace .xyz) file, the raw scan as rootscope gets it.
Output JSON, all coordinates in the input's frame and units:

    cylinders: start (C, 3), end (C, 3), radius (C,), length (C,), parent (C,) (0-based,
               -1 for the base cylinder), extension (C,) (the cylinder continuing this
               one, 0 for none), branch (C,), order (C,) (TreeQSM's BranchOrder)
    seconds    the peer's own time (build_inputs + treeqsm), seconds_import
    inputs     the TreeQSM inputs used (PatchDiam1, PatchDiam2Min/Max, BallRad1/2, ...)
    transform  how the cloud was moved into TreeQSM's frame (see below)

Settings: TreeQSM's own input estimate (PyTLidar.build_inputs -> define_input, one value
of each patch size), with output files, plots and PDFs off. Two things adapt a root scan
to a model made for standing trees, both undone on the output:

- orientation: TreeQSM grows a tree up from its lowest point; a root system grows down
  from its base at the top, so the cloud is turned upside down (a rotation taking ``up``
  to -z, not a mirror image).
- scale: TreeQSM works in metres and has tree-sized constants (the stem section it fits
  lies 2 % to 10 % of the height, capped at 4 m; default radii of 1 cm; merge gaps of
  2 and 6 cm; MinCylRad 2.5 mm). A root system of 0.4 m with 0.5-1.5 mm roots sits far
  below all of them, so the cloud is scaled uniformly to a ``--height`` (default 20 m,
  a mid-sized tree) along ``up``; its roots then have tree-branch proportions.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import os
import sys
import tempfile
import time

import numpy as np


def load_points(path: str) -> np.ndarray:
    if path.endswith(".npy"):
        pts = np.load(path)
    else:
        pts = np.loadtxt(path)
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 3 or len(pts) == 0:
        raise SystemExit(f"run_pytlidar: {path} holds no (N, 3) points")
    return pts[:, :3]


def rotation_to(a, b) -> np.ndarray:
    """Return the rotation matrix taking unit vector a to unit vector b."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1 + 1e-12:  # opposite: half a turn about any axis perpendicular to a
        p = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
        p = p - (p @ a) * a
        p /= np.linalg.norm(p)
        return 2.0 * np.outer(p, p) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("points")
    ap.add_argument("out")
    ap.add_argument("--up", type=float, nargs=3, default=(0.0, 0.0, 1.0))
    ap.add_argument(
        "--height", type=float, default=20.0, help="extent along up given to TreeQSM, in its metres (0: keep the scale)"
    )
    ap.add_argument(
        "--seed", type=int, default=0, help="seed of TreeQSM's random cover-set order (numpy's and numba's)"
    )
    args = ap.parse_args(argv)

    pts = load_points(args.points)
    up = np.asarray(args.up, float)
    up /= np.linalg.norm(up)
    R = rotation_to(up, [0.0, 0.0, -1.0])
    h = pts @ up
    extent = float(h.max() - h.min())
    if extent <= 0:
        raise SystemExit("run_pytlidar: the cloud has no extent along up")
    scale = args.height / extent if args.height > 0 else 1.0
    origin = pts.mean(0)
    q = (pts - origin) @ R.T * scale  # TreeQSM frame: base lowest, tree-sized

    def back(x):
        return np.asarray(x, dtype=np.float64) / scale @ R + origin

    t_import = time.perf_counter()
    os.environ.setdefault("MPLBACKEND", "Agg")  # tree_data draws its report figures
    logging.getLogger("matplotlib").setLevel(logging.ERROR)
    import numba
    from PyTLidar import build_inputs, run_qsm

    try:
        from importlib.metadata import version

        ver = version("PyTLidar")
    except Exception:  # pragma: no cover
        ver = "unknown"
    t_import = time.perf_counter() - t_import

    @numba.njit
    def _seed_numba(seed):
        np.random.seed(seed)

    np.random.seed(args.seed)
    _seed_numba(args.seed)
    log = io.StringIO()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as results, contextlib.redirect_stdout(log):
        inputs = build_inputs(q, savemat=0, savetxt=0, plot=0, disp=0, savepdf=0)[0]
        models, _ = run_qsm(q, inputs, results_dir=results)
    secs = time.perf_counter() - t0
    if not models:
        raise SystemExit("run_pytlidar: TreeQSM made no model (no cylinders fitted)")
    cyl = models[0]["cylinder"]
    start = np.asarray(cyl["start"], dtype=np.float64)
    axis = np.asarray(cyl["axis"], dtype=np.float64)
    length = np.asarray(cyl["length"], dtype=np.float64)
    end = start + axis * length[:, None]
    out = {
        "peer": "pytlidar",
        "version": ver,
        "method": "TreeQSM",
        "inputs": {
            k: (np.asarray(v).tolist() if isinstance(v, (np.ndarray, list, tuple)) else v)
            for k, v in inputs.items()
            if isinstance(v, (int, float, str, list, tuple, np.ndarray))
        },
        "transform": {
            "rotation": R.tolist(),
            "scale": scale,
            "origin": origin.tolist(),
            "height": args.height,
            "up": up.tolist(),
        },
        "n_points": int(len(pts)),
        "seed": args.seed,
        "seconds": secs,
        "seconds_import": t_import,
        "cylinders": {
            "start": np.round(back(start), 6).tolist(),
            "end": np.round(back(end), 6).tolist(),
            "radius": np.round(np.asarray(cyl["radius"], dtype=np.float64) / scale, 8).tolist(),
            "length": np.round(length / scale, 6).tolist(),
            "parent": np.asarray(cyl["parent"], dtype=np.int64).tolist(),
            "extension": np.asarray(cyl["extension"], dtype=np.int64).tolist(),
            "branch": np.asarray(cyl["branch"], dtype=np.int64).tolist(),
            "order": np.asarray(cyl["BranchOrder"], dtype=np.int64).tolist(),
        },
    }
    with open(args.out, "w") as f:
        json.dump(out, f)
    print(
        json.dumps({"seconds": secs, "cylinders": len(length), "branches": int(len(set(out["cylinders"]["branch"])))})
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
