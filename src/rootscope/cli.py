"""The `rootscope` command: a thin layer that parses, calls the library, shows progress."""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path

from tqdm import tqdm

from .api import load
from .batch import batch_traits
from .corpus.cli import register as register_qa
from .dataset import read_manifest
from .errors import RootscopeError
from .evaluation.skeleton import evaluate_skeleton, failure_plots, markdown_report, speed_test
from .io import atomic_open, write_traits_csv
from .io.writers import check_writable_dir
from .lm.cli import register as register_lm
from .lm.cli import register_evaluate as register_evaluate_vqa
from .outputs import write_skeleton_outputs
from .simulation.cli import register as register_simulate
from .skeleton import skeletonize
from .skeleton.config import MIN_POINTS, CleanConfig, SkeletonConfig, with_settings
from .version import __version__

UNITS_HELP = "length unit of the coordinates (default: as the file says, else 'unknown')"


def _vector(text: str):
    try:
        v = tuple(float(x) for x in text.replace(",", " ").split())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three numbers like 0,0,1, got {text!r}") from None
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers like 0,0,1, got {text!r}")
    return v


def _add_skeleton_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--units", choices=["mm", "cm", "m"], help=UNITS_HELP)
    p.add_argument(
        "--up",
        type=_vector,
        default=(0.0, 0.0, 1.0),
        metavar="X,Y,Z",
        help="direction from the soil to the shoot; the base is the highest point along it (default: 0,0,1)",
    )
    p.add_argument(
        "--base-point", type=_vector, metavar="X,Y,Z", help="use the skeleton node nearest to this point as the base"
    )
    p.add_argument(
        "--method",
        choices=["wlbc", "lbc"],
        default="wlbc",
        help="wlbc: direction/density-weighted contraction (default); "
        "lbc: plain Laplacian contraction (Cao et al. 2010), for comparison",
    )
    p.add_argument(
        "--target-points",
        type=int,
        default=CleanConfig.target_points,
        metavar="N",
        help=f"downsample the cleaned scan to about N points before contraction (default: {CleanConfig.target_points})",
    )
    p.add_argument(
        "--min-root-length",
        type=float,
        default=0.0,
        metavar="L",
        help="drop roots shorter than L (scan units) on top of the visibility rule "
        "(length >= 3x the parent's radius and >= 2x the resolution)",
    )
    p.add_argument(
        "--resolution",
        type=float,
        metavar="R",
        help="scanner resolution in scan units (default: the downsampling voxel size)",
    )
    p.add_argument("--keep-largest", action="store_true", help="keep only the largest connected piece of the scan")


def _config(args) -> SkeletonConfig:
    if args.target_points < MIN_POINTS:
        raise RootscopeError(f"--target-points must be at least {MIN_POINTS}, got {args.target_points}")
    if args.min_root_length < 0:
        raise RootscopeError("--min-root-length must not be negative")
    return with_settings(
        SkeletonConfig(up=args.up, base_point=args.base_point, method=args.method),
        target_points=args.target_points,
        keep_largest=args.keep_largest,
        min_root_length=args.min_root_length,
        resolution=args.resolution,
    )


def _bar(total: int, desc: str):
    return tqdm(total=total, desc=desc, unit="scan", file=sys.stderr, disable=total < 2)


def _report_failures(failures, n_files: int) -> None:
    if n_files == 1 and failures:
        print(f"rootscope: error: {failures[0][1]}", file=sys.stderr)
    elif failures:
        print(f"rootscope: {len(failures)} of {n_files} files failed:", file=sys.stderr)
        for _, msg in failures:
            print(f"  {msg}", file=sys.stderr)


def cmd_skeleton(args) -> int:
    cfg = _config(args)
    out = check_writable_dir(args.out)
    failures = []
    bar = _bar(len(args.scans), "skeleton")
    for scan in args.scans:
        try:
            sk = skeletonize(load(scan, units=args.units), cfg, debug=args.debug)
            paths = write_skeleton_outputs(sk, out, Path(scan).stem, debug=args.debug)
            t = sk.traits
            bar.write(
                f"{scan}: {t.root_count} roots, total length {t.total_length:.2f} {t.units}, "
                f"longest {t.longest_root_length:.2f} {t.units} "
                f"({sum(sk.seconds.values()):.2f} s) -> {paths['rsml'].parent}/{Path(scan).stem}.*",
                file=sys.stdout,
            )
        except RootscopeError as e:
            failures.append((scan, str(e)))
        bar.update(1)
    bar.close()
    _report_failures(failures, len(args.scans))
    return 2 if failures else 0


def cmd_traits(args) -> int:
    cfg = _config(args)
    bar = _bar(len(args.scans), "traits")
    res = batch_traits(
        args.scans, units=args.units, config=cfg, workers=args.workers, progress=lambda p, ok: bar.update(1)
    )
    bar.close()
    if res.rows:
        write_traits_csv(res.rows, args.out)
        print(f"wrote {len(res.rows)} row(s) to {args.out}")
    _report_failures(res.failures, len(args.scans))
    return 2 if res.failures else 0


def cmd_evaluate_skeleton(args) -> int:
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    manifest = read_manifest(args.dataset)
    n_rows = len([r for r in manifest if args.split == "all" or r["split"] == args.split])
    n_jobs = len(methods) * (min(n_rows, args.limit) if args.limit else n_rows)
    bar = _bar(n_jobs, "evaluate")
    report = evaluate_skeleton(
        args.dataset,
        split=args.split,
        methods=methods,
        workers=args.workers,
        limit=args.limit,
        progress=lambda s: bar.update(1),
        timeout=args.timeout,
    )
    bar.close()
    if args.speed:
        rows = [r for r in manifest if r["split"] == args.split] or manifest
        big = max(rows, key=lambda r: r["n_points"])
        sizes = tuple(int(x) for x in args.speed_sizes.split(","))
        report["speed"] = speed_test(
            Path(args.dataset) / big["scan"],
            methods,
            sizes=sizes,
            timeout=args.timeout,
            progress=lambda m, n, s: print(
                f"speed {m} {n:,}: {'failed' if s is None else f'{s:.2f} s'}", file=sys.stderr
            ),
        )
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    report["command"] = shlex.join(["rootscope"] + sys.argv[1:])
    report["machine"] = machine
    report["date"] = time.strftime("%Y-%m-%d")
    with atomic_open(args.json) as f:
        json.dump(report, f, indent=2, default=float)
    md = markdown_report(report, command=report["command"], machine=f"{machine}, {report['date']}")
    if args.markdown:
        with atomic_open(args.markdown) as f:
            f.write(md)
    print(md)
    if args.plots:
        for p in failure_plots(args.dataset, report, args.plots):
            print(f"wrote {p}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rootscope",
        description="3D plant root phenotyping: point cloud -> skeleton, root tree, traits, RSML.",
    )
    parser.add_argument("--version", action="version", version=f"rootscope {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser(
        "skeleton",
        help="skeletonize scans; write RSML, skeleton PLY, traits JSON, roots CSV, PNG",
        description="Skeletonize each SCAN (PLY, PCD, XYZ/TXT/CSV, LAS/LAZ, NPY) with W-LBC and write "
        "DIR/<stem>.rsml, <stem>.skeleton.ply, <stem>.traits.json, <stem>.roots.csv "
        "and <stem>.png (three orthographic views coloured by root order).",
    )
    p.add_argument("scans", nargs="+", metavar="SCAN", help="point cloud file(s)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    p.add_argument(
        "--debug",
        action="store_true",
        help="also write <stem>.debug.png: input, contracted points, graph before and after pruning",
    )
    _add_skeleton_options(p)
    p.set_defaults(func=cmd_skeleton)

    p = sub.add_parser(
        "traits",
        help="one row of traits per scan (or RSML file) into a CSV",
        description="Compute whole-plant traits for each SCAN (point cloud, or a traced .rsml) and "
        "write one row per file: file, root_count, total_length, longest_root_length, "
        "depth, max_depth, mean_branching_angle_deg, root_density, units, then extra "
        "columns. Files are processed in parallel; a bad file is reported at the end "
        "and does not stop the others.",
    )
    p.add_argument("scans", nargs="+", metavar="SCAN", help="point cloud or RSML file(s)")
    p.add_argument("--out", required=True, metavar="CSV", help="output CSV file")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: one per available core)")
    _add_skeleton_options(p)
    p.set_defaults(func=cmd_traits)

    p = sub.add_parser(
        "evaluate",
        help="benchmarks against ground truth",
        description="Benchmarks against the exact ground truth of a simulated data set.",
    )
    esub = p.add_subparsers(dest="what", metavar="WHAT")
    esub.required = True
    e = esub.add_parser(
        "skeleton",
        help="RCA, LRA, TLA, angle error, precision/recall, time per method",
        description="Run each method on every scan of a split of a `rootscope simulate` data set and "
        "score it against truth.json with the same trait code: RCA and LRA (the paper's "
        "Table I), total length accuracy, branching-angle error, skeleton precision and "
        "recall, seconds per scan, per bucket (lt100, 100to500, all).",
    )
    e.add_argument("dataset", metavar="DATASET", help="folder made by `rootscope simulate`")
    e.add_argument("--split", default="test", help="train, val, test or all (default: test)")
    e.add_argument(
        "--methods", default="wlbc,lbc", help="comma-separated: wlbc, lbc, pc-skeletor, pytlidar (default: wlbc,lbc)"
    )
    e.add_argument("--json", required=True, metavar="OUT.json", help="write the full report here")
    e.add_argument("--markdown", metavar="OUT.md", help="also write the tables as markdown")
    e.add_argument("--plots", metavar="DIR", help="write truth-vs-skeleton pictures of the worst scans")
    e.add_argument(
        "--speed",
        action="store_true",
        help="also time each method on the largest scan resampled to --speed-sizes points",
    )
    e.add_argument("--speed-sizes", default="10000,30000,100000,300000", metavar="N,N,...")
    e.add_argument(
        "--workers", type=int, default=1, help="parallel scans (default 1, so per-scan times are not shared)"
    )
    e.add_argument("--limit", type=int, help="only the first N scans of the split")
    e.add_argument("--timeout", type=float, default=900.0, help="seconds before a peer run is abandoned")
    e.set_defaults(func=cmd_evaluate_skeleton)
    register_evaluate_vqa(esub)
    register_simulate(sub)
    register_qa(sub)
    register_lm(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RootscopeError as e:
        print(f"rootscope: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rootscope: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
