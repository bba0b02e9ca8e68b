"""Contraction and cleaning settings swept through the whole skeleton path (issue 16).

Each setting skeletonizes every plant of a split again (about 1.3 s a scan), so unlike
``graph_sweep.py`` it can change what the contraction does.

    python benchmarks/experiments/contraction_sweep.py DATASET SPLIT 'NAME=VALUE;...' ... [--workers N]

A setting names ``WLBCConfig`` fields (``k=8``, ``reach=0``, ``reach_linearity=0.6``) and,
prefixed ``c.``, ``CleanConfig`` fields (``c.target_points=30000``); "" is the default.
Prints RCA / LRA by bucket, TLA, the share of plants whose count and total length are
within 10 %, and per species the median count ratio, mean RCA, mean LRA and the median total-length ratio.
"""

import dataclasses
import sys
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from graph_sweep import pop_workers, setting
from rootscope import load
from rootscope.dataset import bucket, load_truth, read_manifest
from rootscope.evaluation.skeleton import accuracy, own_config
from rootscope.skeleton import skeletonize
from rootscope.skeleton.config import WLBCConfig


def configured(res, text):
    """The settings ``evaluate skeleton`` runs wlbc with, with ``text``'s fields replaced."""
    kw = setting(text)
    clean = {k[2:]: v for k, v in kw.items() if k.startswith("c.")}
    con = {k: v for k, v in kw.items() if not k.startswith("c.")}
    cfg = own_config("wlbc", res)
    if con:
        cfg = dataclasses.replace(cfg, contraction=dataclasses.replace(cfg.contraction or WLBCConfig(), **con))
    if clean:
        cfg = dataclasses.replace(cfg, clean=dataclasses.replace(cfg.clean, **clean))
    return cfg


def score(args):
    dataset, row, text = args
    truth, _, res = load_truth(Path(dataset) / row["plant_id"])
    t0 = time.perf_counter()
    sk = skeletonize(load(Path(dataset) / row["scan"]), configured(res, text))
    seconds = time.perf_counter() - t0
    p = sk.traits.to_dict()
    return {
        "plant": row["plant_id"],
        "bucket": bucket(int(truth["root_count"])),
        "rca": accuracy(p["root_count"], truth["root_count"]),
        "lra": accuracy(p["longest_root_length"], truth["longest_root_length"]),
        "tla": accuracy(p["total_length"], truth["total_length"]),
        "count_ratio": p["root_count"] / truth["root_count"],
        "length_ratio": p["total_length"] / truth["total_length"],
        "seconds": seconds,
    }


def report(name, rows):
    def mean(key, b=None):
        v = [r[key] for r in rows if b is None or r["bucket"] == b]
        return f"{np.mean(v):.3f}" if v else "  -  "

    within = {k: np.mean([abs(r[k] - 1) <= 0.1 for r in rows]) for k in ("count_ratio", "length_ratio")}
    print(
        f"[{name or 'default'}] RCA {mean('rca', 'lt100')} / {mean('rca', '100to500')}  "
        f"LRA {mean('lra', 'lt100')} / {mean('lra', '100to500')}  TLA {mean('tla')}  "
        f"count within 10 % {within['count_ratio']:.2f}, total length {within['length_ratio']:.2f}  "
        f"{np.mean([r['seconds'] for r in rows]):.2f} s / scan  n={len(rows)}",
        flush=True,
    )
    species = defaultdict(list)
    for r in rows:
        species[r["plant"].split("-")[0]].append(r)
    print(
        "   "
        + "  ".join(
            f"{s[:6]} {np.median([r['count_ratio'] for r in v]):.2f}/{np.mean([r['rca'] for r in v]):.2f}"
            f"/{np.mean([r['lra'] for r in v]):.2f}/{np.median([r['length_ratio'] for r in v]):.2f}"
            for s, v in sorted(species.items())
        ),
        flush=True,
    )


def main(args):
    workers = pop_workers(args)
    dataset, split, settings = args[0], args[1], args[2:] or [""]
    rows = [r for r in read_manifest(Path(dataset)) if split == "all" or r["split"] == split]
    with ProcessPoolExecutor(workers) as ex:
        for text in settings:
            report(text, list(ex.map(score, [(dataset, r, text) for r in rows], chunksize=2)))


if __name__ == "__main__":
    main(sys.argv[1:])
