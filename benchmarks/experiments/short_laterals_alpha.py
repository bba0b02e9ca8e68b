"""When the contraction loses short laterals, and what a smaller alpha_max or alpha held per point does (issue 16).

    python benchmarks/experiments/short_laterals_alpha.py trace CACHE.pkl DATASET SPECIES N ['SETTINGS']
    python benchmarks/experiments/short_laterals_alpha.py score DATASET PER_SPECIES 'SETTINGS' ... \
        [--split test] [--per-plant OUT.json]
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


def score(dataset, per_species, *settings):
    settings = list(settings)
    split, per_plant = pop_option(settings, "--split", "val"), pop_option(settings, "--per-plant")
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
