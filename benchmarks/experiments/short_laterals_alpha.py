"""When the contraction loses short laterals, and what a smaller alpha_max does (issue 16).

    python benchmarks/experiments/short_laterals_alpha.py trace CACHE.pkl DATASET SPECIES N ['SETTINGS']
    python benchmarks/experiments/short_laterals_alpha.py score DATASET PER_SPECIES 'SETTINGS' ...

``trace`` contracts again the first N plants of SPECIES in CACHE.pkl (``graph_sweep.py
cache``; its ``original`` is what the contraction got) and prints, after every iteration,
the share of the true laterals of 3-7 parent radii (their part beyond 1.5 parent radii
from the parent's centre line) that has a contracted point within max(their radius, the
resolution).

``score`` runs the whole skeleton on the first PER_SPECIES val plants of every species of
DATASET under each setting (``with_settings`` names as a Python dict, ``{}`` the default)
and prints RCA and LRA by bucket, TLA, and the median predicted / true count per species.
"""

import ast
import pickle
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import rootscope.skeleton.contract as C
from rootscope import load
from rootscope.dataset import bucket, load_truth, read_manifest
from rootscope.evaluation.skeleton import accuracy, own_config
from rootscope.skeleton import compute_traits, skeletonize
from rootscope.skeleton.config import with_settings
from spur_features import dense


def short_laterals(truth, res):
    by = truth.by_id()
    out = []
    for r in truth.roots:
        if r.parent < 0:
            continue
        pr = float(np.median(by[r.parent].radii))
        if not 3 * pr <= r.length <= 7 * pr:
            continue
        q = dense(r.points, 0.005)
        o = q[cKDTree(dense(by[r.parent].points, 0.005)).query(q)[0] > 1.5 * pr]
        if len(o) >= 3:
            out.append((o, max(float(np.median(r.radii)), res)))
    return out


def trace(cache, dataset, species, n, settings="{}"):
    with open(cache, "rb") as f:
        items = [it for it in pickle.load(f) if it["plant_id"].startswith(species)][: int(n)]
    kw = ast.literal_eval(settings)
    finals = []
    for it in items:
        _, truth, res = load_truth(Path(dataset) / it["plant_id"])
        cfg = with_settings(own_config("wlbc", it["resolution"]), **kw).resolved()
        steps = []
        frame = C.pca_frame

        def record(x, nbrs, init=None, _steps=steps, _frame=frame):
            _steps.append(x.copy())  # called once per iteration with the new positions
            return _frame(x, nbrs, init=init)

        C.pca_frame = record
        try:
            C.contract(it["contraction"].original, cfg.contraction)
        finally:
            C.pca_frame = frame
        lats = short_laterals(truth, res)
        cov = [float(np.mean([np.mean(cKDTree(x).query(o)[0] <= t) for o, t in lats])) for x in steps]
        finals.append(cov[-1])
        print(f"{it['plant_id']}: {len(lats)} short laterals; covered after each iteration {np.round(cov, 2)}")
    print(f"mean after the last iteration {np.mean(finals):.3f}")


def _one(args):
    dataset, row, kw = args
    truth, _, res = load_truth(Path(dataset) / row["plant_id"])
    cfg = with_settings(own_config("wlbc", res), **kw)
    sk = skeletonize(load(Path(dataset) / row["scan"]), cfg)
    p = compute_traits(sk.tree, cfg.resolved().traits).to_dict()
    return (
        row["species"],
        bucket(int(truth["root_count"])),
        accuracy(p["root_count"], truth["root_count"]),
        accuracy(p["longest_root_length"], truth["longest_root_length"]),
        accuracy(p["total_length"], truth["total_length"]),
        p["root_count"] / truth["root_count"],
    )


def score(dataset, per_species, *settings):
    seen: dict = {}
    rows = []
    for r in read_manifest(Path(dataset)):
        if r["split"] == "val" and seen.get(r["species"], 0) < int(per_species):
            rows.append(r)
            seen[r["species"]] = seen.get(r["species"], 0) + 1
    for text in settings:
        kw = ast.literal_eval(text)
        with ProcessPoolExecutor(2) as ex:
            got = list(ex.map(_one, [(dataset, r, kw) for r in rows]))

        def m(i, b=None, got=got):
            v = [g[i] for g in got if b is None or g[1] == b]
            return f"{np.mean(v):.3f}" if v else "-"

        sp: dict = {}
        for g in got:
            sp.setdefault(g[0], []).append(g[5])
        print(
            f"{text}: RCA {m(2, 'lt100')} / {m(2, '100to500')} LRA {m(3, 'lt100')} / {m(3, '100to500')} TLA {m(4)} "
            f"n={len(got)} | count " + " ".join(f"{k[:8]} {np.median(v):.2f}" for k, v in sorted(sp.items())),
            flush=True,
        )


if __name__ == "__main__":
    {"trace": trace, "score": score}[sys.argv[1]](*sys.argv[2:])
