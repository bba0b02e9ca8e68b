"""Shared harness of the graph experiments: run the skeleton with a config and replaced
stages on the known-answer shapes (``known``), on named plants (``one P1,P2``) or on a
split of the benchmark data set (``val``, ``test``).

An experiment is a ``SkeletonConfig`` plus ``Stages`` (``rootscope.skeleton.stages``):
nothing is patched. ``--set NAME=VALUE`` (repeatable, anywhere on the command line) sets
any skeleton setting by name on top of the script's own (``--set straightness_slack_deg=20``,
``--set target_points=30000``; see ``rootscope.skeleton.config.with_settings``).

The data set is ``ROOTSCOPE_BENCHMARK`` (default ``data/benchmark``). A split's scores are
printed as one JSON line and its report, which records the settings, is written to
``<tag>_<split>_<params>.json`` in the working folder.
"""

import ast
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from rootscope import load
from rootscope.dataset import load_truth
from rootscope.evaluation.skeleton import evaluate_skeleton, own_config
from rootscope.skeleton import GraphConfig, RootsConfig, SkeletonConfig, Stages, compute_traits, skeletonize
from rootscope.skeleton.config import with_settings

DATASET = os.environ.get("ROOTSCOPE_BENCHMARK", "data/benchmark")


def settings_from_argv(argv=None) -> tuple:
    """Return (the arguments without ``--set NAME=VALUE`` pairs, {NAME: VALUE})."""
    argv = list(sys.argv[1:] if argv is None else argv)
    rest, sets = [], {}
    while argv:
        a = argv.pop(0)
        if a == "--set" or a.startswith("--set="):
            item = a[len("--set=") :] if a.startswith("--set=") else argv.pop(0)
            name, value = item.split("=", 1)
            try:
                sets[name] = ast.literal_eval(value)
            except (ValueError, SyntaxError):
                sets[name] = value
        else:
            rest.append(a)
    return rest, sets


ARGS, SETTINGS = settings_from_argv()


def candidate_edges_with_support(nodes, labels, pi, pj, max_len):
    """``edges.candidate_edges`` plus each edge's support: the number of input-neighbour
    pairs that join its two nodes."""
    a, b = labels[pi], labels[pj]
    m = a != b
    a, b = np.minimum(a[m], b[m]), np.maximum(a[m], b[m])
    k = len(nodes)
    key, cnt = np.unique(a.astype(np.int64) * k + b, return_counts=True)
    e = np.stack([key // k, key % k], 1)
    ln = np.linalg.norm(nodes[e[:, 0]] - nodes[e[:, 1]], axis=1)
    ok = ln <= max_len
    return e[ok], ln[ok], cnt[ok]


def legacy(**graph) -> SkeletonConfig:
    """Settings of the experiments measured before the loop cut (2026-12-14): no loop cut,
    no crossings step, the decomposition's straightness slack at 20 degrees; ``graph``
    sets GraphConfig fields on top (``node_spacing=1.5``)."""
    g = GraphConfig(**graph)
    g.loops.enabled = False
    g.crossings.enabled = False
    return SkeletonConfig(graph=g, roots=RootsConfig(straightness_slack_deg=20.0))


def run(
    mode: str,
    tag: str,
    params: dict,
    only: str | None = None,
    config: SkeletonConfig | None = None,
    stages: Stages | None = None,
) -> None:
    """Run the skeleton with ``config`` (plus the ``--set`` settings) and ``stages`` in ``mode``."""
    cfg = with_settings(config, **SETTINGS)
    params = {**params, **SETTINGS}
    if mode == "known":
        sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "skeleton"))
        import test_known_answers as K

        for name, f in sorted(K.SHAPES.items()):
            tree = f()
            truth = compute_traits(tree)
            got = skeletonize(K.scan(tree), cfg, stages=stages).traits
            print(
                name,
                "roots",
                got.root_count,
                "of",
                truth.root_count,
                "total length ratio",
                round(got.total_length / truth.total_length, 3),
                "longest ratio",
                round(got.longest_root_length / truth.longest_root_length, 3),
                "angle error",
                round(got.mean_branching_angle_deg - truth.mean_branching_angle_deg, 1),
            )
        return
    if mode == "one":
        for plant in (only or "").split(","):
            d = Path(DATASET) / plant
            truth, _, res = load_truth(d)
            t = skeletonize(load(d / "scan.ply"), own_config("wlbc", res, cfg), stages=stages).traits
            print(
                plant,
                "longest",
                round(t.longest_root_length, 1),
                "true",
                round(truth["longest_root_length"], 1),
                "count",
                t.root_count,
                "true",
                truth["root_count"],
            )
        return
    t0 = time.perf_counter()
    rep = evaluate_skeleton(DATASET, split=mode, methods=("wlbc",), workers=1, config=cfg, stages=stages)
    m = rep["methods"]["wlbc"]
    print(
        json.dumps(
            {
                **params,
                "split": mode,
                "rca": m["rca"],
                "lra": m["lra"],
                "tla": m["tla"]["all"],
                "sec": m["seconds"]["all"],
                "wall": round(time.perf_counter() - t0),
            }
        )
    )
    with open(f"{tag}_{mode}_{'_'.join(str(v) for v in params.values())}.json", "w") as fh:
        json.dump(rep, fh)
