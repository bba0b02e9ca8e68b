"""A point's neighbours kept only where they join it through short hops (issue 16).

The contraction's N(i) is the k = 12 nearest points of the cleaned cloud. On a root that
the voxel reduces to a string of single points, those 12 reach three spacings either way
and past them onto a neighbouring root, and the Laplacian averages the two
("Where the over-count comes from", docs/benchmarks.md). The contraction's ``reach``
removes such neighbours only where the nearest few lie on a line.

Here a neighbour j of i is kept only when a chain of points of i's own neighbourhood
joins i to j with every hop at most ``hop`` x h (h: the median nearest-neighbour
spacing). A tube's surface is one piece at any hop above its spacing, so it keeps all
of its neighbours; a string of points beside another root, with a gap wider than the
hop between them, keeps only its own. A removed neighbour is replaced by the point
itself, as the reach does.

    python benchmarks/experiments/connected_neighbours.py DATASET SPLIT SETTING ... [--workers N]

A setting is ``contraction_sweep.py``'s (``WLBCConfig`` fields, ``;``-separated) plus
``hop=H`` (0 or absent: the default neighbourhood), e.g. "" "hop=2.0" "hop=2.0;reach=0";
``hopl=F``: the same with each point's own hop, F x its nearest neighbour's distance;
``seed=S``: the chain starts from the point and its S nearest neighbours, always kept; and
``t0k=K``: the first tangents t_i, which weight and project the first step, read on the
K nearest input points instead of N(i) (on a tube's raw surface 12 points are a plane
patch, whose principal axis is arbitrary).

    python benchmarks/experiments/connected_neighbours.py --pairs DATASET PLANT ...

prints, for each plant's cleaned cloud, the share of neighbour pairs the cut removes and
the share of points it leaves with fewer than three neighbours, at H = 2, 3, 4 with and
without ``seed=2``, and the nearest-neighbour distance's quantiles over h.
"""

import sys
from pathlib import Path

import numpy as np

import contraction_sweep as CS
import rootscope.skeleton.contract as C
from graph_sweep import setting
from rootscope import load
from rootscope.dataset import load_truth
from rootscope.skeleton import skeletonize
from rootscope.skeleton.arrays import spacing

_STATE = {"hop": 0.0, "hopl": 0.0, "seed": 0, "t0k": 0}
_within = C._within_reach
_tangents = C.pca_tangents


def connected(x0, nbrs, hop_length, steps=6, seed=0):
    """Return ``nbrs`` with every neighbour not joined to its point through hops of at most
    ``hop_length`` (a number, or one per point) inside the point's own neighbourhood
    replaced by the point itself. The chain may also start from the point's ``seed``
    nearest neighbours, which are always kept."""
    n = len(nbrs)
    own = np.concatenate([np.arange(n)[:, None], nbrs], axis=1)  # column 0: the point itself
    p = x0[own]  # (n, k + 1, 3)
    d2 = ((p[:, :, None, :] - p[:, None, :, :]) ** 2).sum(-1)
    near = d2 <= (np.broadcast_to(np.asarray(hop_length, dtype=float), (n,)) ** 2)[:, None, None]
    joined = near[:, 0, :].copy()
    joined[:, : seed + 1] = True
    for _ in range(steps):
        grown = (joined[:, :, None] & near).any(axis=1)
        if (grown == joined).all():
            break
        joined = grown
    return np.where(joined[:, 1:], nbrs, own[:, :1])


def within_reach(x0, dist, nbrs, cfg):
    out = _within(x0, dist, nbrs, cfg)
    seed = _STATE["seed"]
    if _STATE["hop"] > 0:
        out = connected(x0, out, _STATE["hop"] * spacing(dist), seed=seed)
    if _STATE["hopl"] > 0:
        out = connected(x0, out, _STATE["hopl"] * np.maximum(dist[:, 0], 1e-12), seed=seed)
    return out


def pca_tangents(points, neighbors, init=None):
    """The first t_i: on the input cloud, from the ``t0k`` nearest points when set."""
    if _STATE["t0k"] > 0 and init is None:
        neighbors = C.knn(points, _STATE["t0k"])[1]
    return _tangents(points, neighbors, init)


C._within_reach = within_reach
C.pca_tangents = pca_tangents
_score = CS.score


def score(args):
    dataset, row, text = args
    kw = setting(text)
    _STATE["hop"], _STATE["hopl"] = float(kw.pop("hop", 0.0)), float(kw.pop("hopl", 0.0))
    _STATE["t0k"], _STATE["seed"] = int(kw.pop("t0k", 0)), int(kw.pop("seed", 0))
    return _score((dataset, row, ";".join(f"{k}={v!r}" for k, v in kw.items())))


CS.score = score


def pairs(dataset, plants):
    """Print what the cut removes on each plant's cleaned cloud (the default skeleton runs on)."""

    def report(x0, dist, nbrs, cfg):
        out = _within(x0, dist, nbrs, cfg)
        own = np.arange(len(x0))[:, None]
        h = spacing(dist)
        before = (out != own).sum(1)
        for hop in (2.0, 3.0, 4.0):
            for seed in (0, 2):
                kept = (connected(x0, out, hop * h, seed=seed) != own).sum(1)
                print(
                    f"  hop {hop} seed {seed}: pairs removed {1 - kept.sum() / before.sum():.3f}, "
                    f"points left with < 3 neighbours {(kept < 3).mean():.3f} (before {(before < 3).mean():.3f})"
                )
        q = np.quantile(dist[:, 0], [0.1, 0.5, 0.9, 0.99]) / h
        print(f"  h {h:.4g}, {len(x0)} points, nearest distance / h at 0.1 0.5 0.9 0.99: {np.round(q, 2)}")
        return out

    C._within_reach = report
    for plant in plants:
        _, _, res = load_truth(Path(dataset) / plant)
        print(plant, flush=True)
        skeletonize(load(Path(dataset) / plant / "scan.ply"), CS.configured(res, ""))


if __name__ == "__main__":
    if sys.argv[1:2] == ["--pairs"]:
        pairs(sys.argv[2], sys.argv[3:])
    else:
        CS.main(sys.argv[1:])
