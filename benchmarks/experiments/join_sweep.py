"""A root broken by the skeleton, its second piece hung from a neighbour: join it back (issue 16).

``split_diagnosis.py`` shows the over-count of thin-rooted plants is mostly true roots split
in two: a stretch the skeleton lost, then a piece that hangs from another root. The rule
that joins them is now the roots stage's last step, ``rootscope.skeleton.roots.join_broken_roots``
(settings ``join_gap`` in node spacings, ``join_cos``, ``join_span``, ``join_radii`` in
scanner resolutions; ``join_gap=0`` is the skeleton before it). This script scores settings
of it on cached contractions, and applies it to the *true* trees too, which it should
leave alone (their count after the rule, per species, should stay 1).

    python benchmarks/experiments/join_sweep.py CONTRACTIONS.pkl DATASET 'join_gap=0' '' ... [--workers N]

A setting is any ``with_settings`` names; "" is the default skeleton. docs/benchmarks.md,
"Joining a root the skeleton broke", has the figures.
"""

import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import graph_sweep as GS
from rootscope.dataset import load_truth
from rootscope.evaluation.skeleton import within_tolerance
from rootscope.skeleton import compute_traits
from rootscope.skeleton.roots import join_broken_roots, node_spacing

DATASET = Path("data/benchmark")


def _score(args):
    i, kw = args
    it = GS._ITEMS[i]
    cfg, graph, tree = GS.item_tree(it, kw)
    spacing = node_spacing(graph)
    p, t = compute_traits(tree, cfg.traits).to_dict(), it["truth"]
    _, truth, _ = load_truth(DATASET / it["plant_id"])
    return (
        *GS.scores(it, p),
        it["plant_id"].rsplit("-", 2)[0],
        within_tolerance("root_count", p["root_count"], t["root_count"]),
        within_tolerance("total_length", p["total_length"], t["total_length"]),
        p["root_count"] / t["root_count"],
        len(join_broken_roots(truth, spacing, it["resolution"], cfg.roots).roots) / len(truth.roots),
    )


def _init(path, dataset):
    global DATASET
    DATASET = Path(dataset)
    GS._load(path)


def sweep(path, dataset, settings, workers=2):
    _init(path, dataset)
    with ProcessPoolExecutor(workers, initializer=_init, initargs=(path, dataset)) as ex:
        for text in settings:
            sc = list(ex.map(_score, [(i, GS.setting(text)) for i in range(len(GS._ITEMS))], chunksize=4))
            within = f"count {np.nanmean([s[6] for s in sc]):.3f}, total length {np.nanmean([s[7] for s in sc]):.3f}"
            print(f"[{text or 'default'}] {GS.score_line(sc)}  within 10 %: {within}")
            species = sorted({s[5] for s in sc})
            for col, name in ((8, "median count ratio"), (9, "true trees' count after the rule")):
                per = " ".join(f"{sp[:6]} {np.median([s[col] for s in sc if s[5] == sp]):.3f}" for sp in species)
                print(f"    {name}: {per}", flush=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    workers = GS.pop_workers(args)
    sweep(args[0], args[1], args[2:] or [""], workers)
