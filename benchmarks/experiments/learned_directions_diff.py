"""Picture where the learned directions and densities differ from the geometric ones.

    python benchmarks/experiments/learned_directions_diff.py [SCAN] [--model DIR] [--out PNG]

Runs both providers on the contraction input of SCAN (default: the demo scan) and draws
two side views: points coloured by the angle between the learned and the geometric t_i,
and by log(rho_learned / rho_geometric). Prints the angle's percentiles.
"""

from __future__ import annotations

import argparse
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rootscope.io import read_point_cloud  # noqa: E402
from rootscope.skeleton.clean import clean  # noqa: E402
from rootscope.skeleton.directions import GeometricProvider, get_provider, knn  # noqa: E402
from rootscope.skeleton.learned.provider import SHIPPED  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scan", nargs="?", default=str(SHIPPED.parent / "demo_root.ply"))
    ap.add_argument("--model", default=None, help="a train-directions run folder (default: the shipped weights)")
    ap.add_argument("--out", default="docs/images/learned_directions_demo.png")
    args = ap.parse_args(argv)
    pts = clean(read_point_cloud(args.scan)).points
    _, nb = knn(pts, 12)
    tg, rg = GeometricProvider().estimate(pts, nb)
    learned = get_provider(f"learned:{args.model}" if args.model else "learned")
    tl, rl = learned.estimate(pts, nb)
    ang = np.degrees(np.arccos(np.clip(np.abs((tg * tl).sum(1)), 0, 1)))
    lr = np.log(rl / rg)
    q = np.percentile(ang, [50, 90, 99])
    print(f"angle learned vs geometric t (deg): median {q[0]:.1f}, p90 {q[1]:.1f}, p99 {q[2]:.1f}")
    print(f"log(rho_learned / rho_geometric): mean {lr.mean():+.3f}, std {lr.std():.3f}")
    fig, ax = plt.subplots(1, 2, figsize=(11, 7))
    order = np.argsort(ang)
    s0 = ax[0].scatter(pts[order, 0], pts[order, 2], c=ang[order], s=1, cmap="magma", vmin=0, vmax=60)
    ax[0].set_title(f"angle between learned and geometric t_i (deg)\nmedian {q[0]:.1f}, p90 {q[1]:.1f}")
    fig.colorbar(s0, ax=ax[0], shrink=0.7)
    s1 = ax[1].scatter(pts[:, 0], pts[:, 2], c=lr, s=1, cmap="coolwarm", vmin=-1, vmax=1)
    ax[1].set_title("log(rho learned / rho geometric)")
    fig.colorbar(s1, ax=ax[1], shrink=0.7)
    for a in ax:
        a.set_aspect("equal")
        a.set_xlabel("x")
        a.set_ylabel("z")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
