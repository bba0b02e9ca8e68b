"""`rootscope qa`: build the Evidence-First QA corpus of a data set, or summarise one.

The thin CLI layer: parses, calls ``rootscope.corpus``, shows a tqdm bar, prints.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from ..argtypes import nonnegative_int, positive_int
from ..batch import default_workers
from ..errors import RootscopeError
from .build import build_corpus
from .export import read_stats, stats_text
from .observation import VisionObserver


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``qa`` command (``qa build``, ``qa stats``) to the rootscope CLI's subparsers."""
    p = subparsers.add_parser(
        "qa",
        help="Evidence-First question-answer corpus: build, stats",
        description="Instruction-response pairs whose answers cite measured evidence "
        "(paper Section IV): build them from a simulated data set, or summarise a corpus.",
    )
    sub = p.add_subparsers(dest="qa_command", metavar="ACTION")
    sub.required = True

    b = sub.add_parser(
        "build",
        help="extract every scan, write train/val/test pairs and OpenAI / HF exports",
        description="Skeletonize every scan of a `rootscope simulate` data set (cached as "
        "DIR/<plant>/extracted.json, reused on the next run), build evidence blocks "
        "against train-split reference populations, generate value, judgment, "
        "mc_species, mc_system_type, mc_condition, compare and inference pairs, "
        "reject inconsistent ones, and write QA_DIR/train.jsonl, val.jsonl, test.jsonl, "
        "openai_*.jsonl, hf_*.jsonl, reference.json, stats.json and card.md.",
    )
    b.add_argument("dataset", metavar="DATASET", help="folder made by `rootscope simulate`")
    b.add_argument("--out", required=True, metavar="QA_DIR", help="output folder (created if missing)")
    b.add_argument("--n-train", type=positive_int, default=5000, metavar="N", help="training pairs (default: 5000)")
    b.add_argument("--n-val", type=nonnegative_int, metavar="N", help="validation pairs (default: n-train / 5)")
    b.add_argument("--seed", type=int, default=0, help="seed of every choice (default: 0)")
    b.add_argument(
        "--workers",
        type=positive_int,
        metavar="N",
        help="parallel skeleton extractions (default: one per available core)",
    )
    b.add_argument(
        "--observer",
        choices=["rules", "vision"],
        default="rules",
        help="rules: deterministic description from the skeleton's projections "
        "(default); vision: ask a vision model (OpenAI-compatible) about the PNG",
    )
    b.add_argument(
        "--vision-url",
        metavar="URL",
        default=os.environ.get("ROOTSCOPE_VISION_URL"),
        help="base URL of the vision endpoint, e.g. https://api.openai.com/v1 (default: $ROOTSCOPE_VISION_URL)",
    )
    b.add_argument(
        "--vision-model",
        metavar="NAME",
        default="gpt-4o",
        help="vision model name (default: gpt-4o); the API key is read from $OPENAI_API_KEY when set",
    )
    b.add_argument(
        "--reuse-stale",
        action="store_true",
        help="reuse cached extractions made by another version of the skeleton code "
        "(default: such plants are skeletonized again)",
    )
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=cmd_build)

    s = sub.add_parser(
        "stats",
        help="print kinds, parts, species, lengths, rejections, tokens",
        description="Print the summary of a corpus made by `rootscope qa build`.",
    )
    s.add_argument("qa_dir", metavar="QA_DIR")
    s.add_argument("--json", action="store_true", help="print stats.json instead")
    s.set_defaults(func=cmd_stats)
    return p


def cmd_build(args) -> int:
    observer = None
    if args.observer == "vision":
        if not args.vision_url:
            raise RootscopeError("--observer vision needs --vision-url (or $ROOTSCOPE_VISION_URL)")
        observer = VisionObserver(args.vision_url, args.vision_model, api_key=os.environ.get("OPENAI_API_KEY"))
    bar = None
    state = {}

    def progress(stage, done, total):
        nonlocal bar
        if args.quiet:
            return
        if stage == "extract":
            if bar is None:
                # tqdm takes 60 ms to import: only a build that shows its bar pays it
                from tqdm import tqdm

                bar = tqdm(total=total, unit="scan", desc="extract", file=sys.stderr)
            bar.update(done - bar.n)
        elif stage not in state:
            if bar is not None:
                bar.close()
                bar = None
            state[stage] = True
            print(f"rootscope qa: {stage}...", file=sys.stderr)

    try:
        res = build_corpus(
            args.dataset,
            args.out,
            n_train=args.n_train,
            n_val=args.n_val,
            seed=args.seed,
            workers=args.workers or default_workers(),
            observer=observer,
            progress=progress,
            reuse_stale=args.reuse_stale,
        )
    finally:
        if bar is not None:
            bar.close()
    print(stats_text(res.stats))
    failed = res.stats.get("failed_plants") or {}
    if failed:
        print(f"rootscope qa: {len(failed)} plant(s) could not be extracted and were left out:", file=sys.stderr)
        for pid, msg in sorted(failed.items()):
            print(f"  {pid}: {msg}", file=sys.stderr)
    stale = res.stats.get("stale_extractions") or []
    if stale:
        print(
            f"rootscope qa: {len(stale)} plant(s) use extractions of another skeleton code version (--reuse-stale)",
            file=sys.stderr,
        )
    counts = res.stats.get("counts", {})
    n_val = args.n_train // 5 if args.n_val is None else args.n_val
    for split, asked in (("train", args.n_train), ("val", n_val)):
        made = counts.get(split, {}).get("total", 0)
        if made < asked:
            n_plants = (res.stats.get("n_plants") or {}).get(split)
            plants = f"its {n_plants} {split} plants" if n_plants is not None else f"its {split} plants"
            print(
                f"rootscope qa: made {made} {split} pairs of the {asked} asked for: {plants} give no more distinct "
                "pairs that pass the consistency filter (simulate more plants for more)",
                file=sys.stderr,
            )
    print(f"wrote {res.out_dir}")
    return 0


def cmd_stats(args) -> int:
    stats = read_stats(args.qa_dir)
    print(json.dumps(stats, indent=1) if args.json else stats_text(stats))
    return 0
