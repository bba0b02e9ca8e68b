"""Run pc-skeletor's LBC on a point cloud and write its skeleton as JSON (peer runner).

Executed with the pc-skeletor venv's python (see install.sh), never imported by rootscope:

    python run_pcskeletor.py points.npy out.json [--down-sample 0] [--max-iterations 20]

Input: an (N, 3) float .npy (or whitespace .xyz) file, the raw scan as rootscope gets it.
Output JSON, all coordinates in the input's frame and units:

    nodes, edges            pc-skeletor's topology (LBC.topology: the skeleton graph with
                            its degree-2 nodes removed, so edges are junction/tip chords)
    skeleton_nodes/_edges   LBC.skeleton_graph: the MST over the farthest-point sample of
                            the contracted cloud, before that simplification (polylines)
    seconds                 the peer's own time (LBC construction + contraction + topology)
    params, normalization, n_points, n_filtered, version

Settings: LBC's defaults (init_contraction 1, init_attraction 0.5, max_contraction 2048,
max_attraction 1024, step_wise_contraction_amplification "auto", termination_ratio
0.003, max_iteration_steps 20, statistical outlier filter 20 / 2.0, no down-sampling),
applied after the normalization of the original LBC (Cao et al. 2010, cloudcontr's
GS.normalize): largest bounding-box side 1.6. pc-skeletor leaves scaling to the caller,
and its contraction weight grows with sqrt(mean point area), so without it the result
depends on the length unit (mm vs m). The box is centred at (1, 1, 1), not the origin:
pc-skeletor's topology step deletes contracted points within 0.01 of the origin as
solver artefacts, which would cut a root passing through the centre. ``--down-sample``
is a voxel size in units of the normalized box (LBC's ``down_sample``; 0 = none).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import time

import numpy as np

BOX = 1.6  # cloudcontr: largest side of the normalized bounding box
CENTRE = 1.0  # see the module docstring


def load_points(path: str) -> np.ndarray:
    if path.endswith(".npy"):
        pts = np.load(path)
    else:
        pts = np.loadtxt(path)
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 3 or len(pts) == 0:
        raise SystemExit(f"run_pcskeletor: {path} holds no (N, 3) points")
    return pts[:, :3]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("points")
    ap.add_argument("out")
    ap.add_argument(
        "--down-sample",
        type=float,
        default=0.0,
        help="voxel size in normalized units (box side 1.6); 0 = LBC default (none)",
    )
    ap.add_argument("--max-iterations", type=int, default=20)
    ap.add_argument("--termination-ratio", type=float, default=0.003)
    args = ap.parse_args(argv)

    pts = load_points(args.points)
    lo, hi = pts.min(0), pts.max(0)
    centre = 0.5 * (lo + hi)
    side = float((hi - lo).max())
    if side <= 0:
        raise SystemExit("run_pcskeletor: all points coincide")
    scale = BOX / side

    def back(q):
        return (np.asarray(q, dtype=np.float64) - CENTRE) / scale + centre

    t_import = time.perf_counter()
    import open3d as o3d
    from pc_skeletor import LBC

    try:
        from importlib.metadata import version

        ver = version("pc-skeletor")
    except Exception:  # pragma: no cover
        ver = "unknown"
    t_import = time.perf_counter() - t_import

    params = dict(
        init_contraction=1.0,
        init_attraction=0.5,
        max_contraction=2048,
        max_attraction=1024,
        step_wise_contraction_amplification="auto",
        termination_ratio=args.termination_ratio,
        max_iteration_steps=args.max_iterations,
        down_sample=args.down_sample if args.down_sample > 0 else -1,
        filter_nb_neighbors=20,
        filter_std_ratio=2.0,
    )
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector((pts - centre) * scale + CENTRE))
    log = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(log):  # progress lines; keep stdout for the summary
        lbc = LBC(point_cloud=pcd, **params)
        n_filtered = len(lbc.pcd.points)
        lbc.extract_skeleton()
        t_con = time.perf_counter() - t0
        topo = lbc.extract_topology()
    secs = time.perf_counter() - t0

    nodes = back(np.asarray(topo.points))
    edges = np.asarray(topo.lines, dtype=np.int64).reshape(-1, 2)
    g = lbc.skeleton_graph
    ids = sorted(g.nodes)
    index = {n: i for i, n in enumerate(ids)}
    sk_nodes = back(np.array([g.nodes[n]["pos"] for n in ids]).reshape(-1, 3))
    sk_edges = np.array([(index[a], index[b]) for a, b in g.edges], dtype=np.int64).reshape(-1, 2)
    out = {
        "peer": "pc-skeletor",
        "version": ver,
        "method": "LBC",
        "params": params,
        "normalization": {"centre": centre.tolist(), "scale": scale, "box": BOX, "offset": CENTRE},
        "n_points": int(len(pts)),
        "n_filtered": int(n_filtered),
        "n_contracted": int(len(lbc.contracted_point_cloud.points)),
        "seconds": secs,
        "seconds_contraction": t_con,
        "seconds_import": t_import,
        "nodes": np.round(nodes, 6).tolist(),
        "edges": edges.tolist(),
        "skeleton_nodes": np.round(sk_nodes, 6).tolist(),
        "skeleton_edges": sk_edges.tolist(),
    }
    with open(args.out, "w") as f:
        json.dump(out, f)
    print(json.dumps({"seconds": secs, "nodes": len(nodes), "edges": len(edges), "skeleton_nodes": len(sk_nodes)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
