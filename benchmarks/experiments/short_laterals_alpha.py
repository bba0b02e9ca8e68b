"""When the contraction loses short laterals, and what a smaller alpha_max or alpha held per point does (issue 16).

    python benchmarks/experiments/short_laterals_alpha.py trace CACHE.pkl DATASET SPECIES N ['SETTINGS']
    python benchmarks/experiments/short_laterals_alpha.py score DATASET PER_SPECIES 'SETTINGS' ... \
        [--split test] [--per-plant OUT.json] [--thin-kappa KAPPA:SPREAD]
    python benchmarks/experiments/short_laterals_alpha.py plant DATASET PLANT_ID 'SETTINGS' ... [--out DIR]

``trace`` contracts again the first N plants of SPECIES in CACHE.pkl (``graph_sweep.py
cache``; its ``original`` is what the contraction got) and prints, after every iteration,
the share of the true laterals of 3-7 parent radii (their part beyond 1.5 parent radii
from the parent's centre line) that has a contracted point within max(their radius, the
resolution).

``score`` runs the whole skeleton on the first PER_SPECIES val (or ``--split``) plants of
every species of DATASET under each setting (``with_settings`` names as a Python dict, ``{}`` the default)
and prints RCA and LRA by bucket, TLA, and the median predicted / true count per species;
``--per-plant`` also writes, per setting, each plant's (id, bucket, RCA, LRA, TLA, predicted /
true count).

``--thin-kappa KAPPA:SPREAD`` replaces eq. (3)'s direction term for the run: between two
points whose neighbourhoods are both thinner than SPREAD x h after the iteration before
(``pca_frame``'s spread across the axis), kappa is KAPPA instead of ``WLBCConfig.kappa``,
as exp(kappa + KAPPA (|t_i . t_j| - 1)), so an aligned pair weighs what it weighs at the
default and only the misaligned ones weigh less.

``plant`` runs one plant under each setting and prints its count against the truth, the
skeleton's roots per order, its longest root and total length against the truth and its five
shortest roots; ``--out DIR`` also writes each setting's outputs and pictures (those of
``rootscope skeleton --debug``) under DIR/1, DIR/2, ...
"""

import ast
import json
import pickle
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import rootscope.skeleton.contract as C
from diag_count import dense
from graph_sweep import pop_option, score_line, scores, skeleton_record
from rootscope.api import write_outputs
from rootscope.dataset import load_truth, read_manifest
from rootscope.evaluation.skeleton import own_config
from rootscope.skeleton.config import with_settings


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
    """(species, graph_sweep's scores, predicted / true count) of a manifest row's scan."""
    dataset, row, kw = args
    sk, _, rec = skeleton_record(dataset, row, **kw)
    p = sk.traits.to_dict()
    return row["species"], scores(rec, p), p["root_count"] / rec["truth"]["root_count"], row["plant_id"]


def _thin_kappa(text):
    """Install ``--thin-kappa KAPPA:SPREAD`` (see the module doc) in ``contract``'s module."""
    kappa_thin, spread_max = (float(v) for v in text.split(":"))
    state: dict = {"pattern": None, "spread": None}
    frame = C.pca_frame

    def pca_frame(points, neighbors, init=None):
        t, spread = frame(points, neighbors, init=init)
        if init is not None:  # the call after each iteration (the first one has no init)
            state["spread"] = spread
        return t, spread

    def weighted_laplacian(x, pattern, t, rho, h, cfg):
        if state["pattern"] is not pattern:  # a new contraction: no spread yet
            state["pattern"], state["spread"] = pattern, None
        i, j = pattern.i, pattern.j
        kappa = np.full(len(i), cfg.kappa)
        if state["spread"] is not None:
            thin = state["spread"] < spread_max * h
            kappa[thin[i] & thin[j]] = kappa_thin
        d2 = C._pair_dot(x, i, j, difference=True)
        dens = 0.5 * (rho[i] + rho[j])
        align = np.exp(cfg.kappa + kappa * (np.abs(C._pair_dot(t, i, j)) - 1))
        wa = np.exp(-d2 / (cfg.sigma_a * h) ** 2) * dens * align
        wc = np.exp(-d2 / (cfg.sigma_c * h) ** 2) * dens
        w = wa + cfg.mu * wc
        return pattern.laplacian(w * C._unit_degree_scale(pattern, w))

    C.pca_frame, C.weighted_laplacian = pca_frame, weighted_laplacian


def score(dataset, per_species, *settings):
    settings = list(settings)
    split, per_plant = pop_option(settings, "--split", "val"), pop_option(settings, "--per-plant")
    thin = pop_option(settings, "--thin-kappa")
    if thin:
        _thin_kappa(thin)  # the workers fork with it installed
    plants: dict = {}
    seen: dict = {}
    rows = []
    for r in read_manifest(Path(dataset)):
        if r["split"] == split and seen.get(r["species"], 0) < int(per_species):
            rows.append(r)
            seen[r["species"]] = seen.get(r["species"], 0) + 1
    for text in settings:
        kw = ast.literal_eval(text)
        with ProcessPoolExecutor(2) as ex:
            got = list(ex.map(_one, [(dataset, r, kw) for r in rows]))

        sp: dict = {}
        for species, _, ratio, _ in got:
            sp.setdefault(species, []).append(ratio)
        plants[text] = [(pid, sc[1], sc[2], sc[3], sc[4], ratio) for _, sc, ratio, pid in got]
        print(
            f"{text}: {score_line([g[1] for g in got])} | count "
            + " ".join(f"{k[:8]} {np.median(v):.2f}" for k, v in sorted(sp.items())),
            flush=True,
        )
    if per_plant:
        Path(per_plant).write_text(json.dumps(plants, indent=1))


def plant(dataset, plant_id, *settings):
    settings_list = list(settings)
    out = pop_option(settings_list, "--out")
    row = next(r for r in read_manifest(Path(dataset)) if r["plant_id"] == plant_id)
    for k, text in enumerate(settings_list, 1):
        sk, _, rec = skeleton_record(dataset, row, **ast.literal_eval(text))
        if out:
            write_outputs(sk, Path(out) / str(k), stem=plant_id, debug=True)
        p, t = sk.traits.to_dict(), rec["truth"]
        orders = np.bincount([r.order for r in sk.tree.roots]).tolist()
        shortest = np.round(sorted(r.length for r in sk.tree.roots)[:5], 2).tolist()
        print(
            f"{text}: count {p['root_count']} (true {t['root_count']}), roots per order {orders}, longest "
            f"{p['longest_root_length']:.1f} (true {t['longest_root_length']:.1f}), total "
            f"{p['total_length']:.1f} (true {t['total_length']:.1f}), shortest {shortest}"
        )


if __name__ == "__main__":
    {"trace": trace, "score": score, "plant": plant}[sys.argv[1]](*sys.argv[2:])
