"""The `rootscope` command: a thin layer that parses, calls the library, shows progress."""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import shutil
import sys
import time
from collections import Counter
from pathlib import Path

from tqdm import tqdm

from .api import load
from .argtypes import nonnegative_int, positive_float, positive_int, vector
from .dataset import read_manifest
from .drawer import Drawer
from .errors import RootscopeError, collected_warnings, shown
from .failures import failure_message, time_limit
from .inputs import dedupe, expand_inputs, output_stems
from .io import atomic_open, write_traits_csv
from .io.writers import (
    check_creatable_dir,
    check_writable_file,
    make_output_dir,
    output_lock,
    remove_if_empty,
)
from .outputs import plural, stale_partials, write_skeleton_outputs
from .skeleton import skeletonize
from .skeleton.config import MIN_POINTS, CleanConfig, SkeletonConfig, with_settings
from .skeleton.traits import row_in_units
from .units import Units
from .version import __version__

#: a scan this big gets a message before its (long) cleaning and downsampling
LARGE_SCAN_POINTS = 1_000_000
#: a file this big gets a message before it is read
LARGE_FILE_BYTES = 64 * 1024 * 1024

UNITS_HELP = "length unit of the coordinates (default: as the file says, else 'unknown')"


class _Parser(argparse.ArgumentParser):
    """argparse with rootscope's one-line errors: ``rootscope: error: <problem>``, exit 2."""

    def error(self, message):
        self.exit(2, f"rootscope: error: {message} (see `{self.prog} --help`)\n")


def _add_skeleton_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--units", choices=["mm", "cm", "m"], help=UNITS_HELP)
    p.add_argument(
        "--up",
        type=vector,
        default=(0.0, 0.0, 1.0),
        metavar="X,Y,Z",
        help="direction from the soil to the shoot; the base is the highest point along it (default: 0,0,1)",
    )
    p.add_argument(
        "--base-point", type=vector, metavar="X,Y,Z", help="use the skeleton node nearest to this point as the base"
    )
    p.add_argument(
        "--method",
        choices=["wlbc", "lbc"],
        default="wlbc",
        help="wlbc: direction/density-weighted contraction (default); "
        "lbc: plain Laplacian contraction (Cao et al. 2010), for comparison",
    )
    p.add_argument(
        "--directions",
        default="geometric",
        metavar="{geometric,learned,learned:MODEL_DIR}",
        help="source of the per-point direction and density of W-LBC: geometric (local PCA, kNN density; "
        "default), learned (the network shipped with rootscope, needs torch) or learned:DIR (a "
        "`rootscope train-directions` run folder)",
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
        type=positive_float,
        metavar="R",
        help="scanner resolution in scan units, > 0 (default: the downsampling voxel size)",
    )
    p.add_argument("--keep-largest", action="store_true", help="keep only the largest connected piece of the scan")
    p.add_argument(
        "--timeout",
        type=positive_float,
        metavar="S",
        help="give up on a file after S seconds and go on with the others (default: no limit)",
    )


def _config(args) -> SkeletonConfig:
    if args.target_points < MIN_POINTS:
        raise RootscopeError(f"--target-points must be at least {MIN_POINTS}, got {args.target_points}")
    if args.min_root_length < 0:
        raise RootscopeError("--min-root-length must not be negative")
    if args.directions not in ("geometric", "learned") and not args.directions.startswith("learned:"):
        raise RootscopeError(f"--directions must be geometric, learned or learned:MODEL_DIR, got {args.directions!r}")
    return with_settings(
        SkeletonConfig(up=args.up, base_point=args.base_point, method=args.method, provider=args.directions),
        target_points=args.target_points,
        keep_largest=args.keep_largest,
        min_root_length=args.min_root_length,
        resolution=args.resolution,
    )


def _bar(total: int, desc: str):
    # a scan takes seconds: show every one (tqdm's default skips updates that come fast)
    return tqdm(total=total, desc=desc, unit="scan", file=sys.stderr, disable=total < 2, miniters=1, mininterval=0)


def _report_failures(failures, n_files: int) -> None:
    if n_files == 1 and failures:
        print(f"rootscope: error: {failures[0][1]}", file=sys.stderr)
    elif failures:
        print(f"rootscope: {len(failures)} of {n_files} files failed:", file=sys.stderr)
        for _, msg in failures:
            print(f"  {msg}", file=sys.stderr)


def _say(text: str, bar=None) -> None:
    """Print a ``rootscope: ...`` line on stderr (through the bar, so it is not torn)."""
    line = f"rootscope: {text}"
    if bar is not None:
        bar.write(line, file=sys.stderr)
    else:
        print(line, file=sys.stderr)


def _dedupe(files: list) -> tuple:
    """Return (the files without repeats of the same file, notes)."""
    return dedupe(files, key=lambda f: os.path.realpath(f) if os.path.exists(f) else f)


def _size_note(path: str) -> str | None:
    try:
        size = os.path.getsize(path)
    except OSError:
        return None
    return f"reading {shown(path)} ({size / 2**20:,.0f} MB)..." if size >= LARGE_FILE_BYTES else None


def _skeleton_one(scan: str, stem: str, out: Path, cfg: SkeletonConfig, args, bar, drawer=None) -> str:
    """Skeletonize one scan and write its outputs; return the summary line. ``--timeout``
    limits the reading and the skeleton, not the writing (a scan is written whole)."""
    t0 = time.perf_counter()
    note = _size_note(scan)
    if note:
        _say(note, bar)
    with time_limit(args.timeout):
        cloud = load(scan, units=args.units)
        t_read = time.perf_counter() - t0
        if drawer is not None and len(cloud) >= cfg.clean.target_points:
            drawer.start()  # its ~0.7 s start runs beside a skeleton that takes longer
        if len(cloud) >= LARGE_SCAN_POINTS:
            _say(
                f"{shown(scan)}: {len(cloud):,} points; cleaning and downsampling them to about "
                f"{cfg.clean.target_points:,} before the contraction (a large scan: this takes a while)...",
                bar,
            )
        sk = skeletonize(cloud, cfg, debug=args.debug)
    sk.seconds = {"read": t_read, **sk.seconds}
    write_skeleton_outputs(sk, out, stem, debug=args.debug, drawer=drawer)
    t = sk.traits
    return (
        f"{shown(scan)}: {plural(t.root_count, 'root')}, total length {t.total_length:.2f} {t.units}, "
        f"longest {t.longest_root_length:.2f} {t.units} ({time.perf_counter() - t0:.2f} s, reading included) "
        f"-> {shown(out)}/{shown(stem)}.*"
    )


def cmd_skeleton(args) -> int:
    cfg = _config(args)
    scans, notes = _dedupe(expand_inputs(args.scans))
    stems, more = output_stems(scans)
    for n in notes + more:
        _say(n)
    out, created = make_output_dir(args.out)
    failures: list = []
    written = 0
    try:
        with output_lock(out):
            for stale in stale_partials(out):  # left by a killed run; we hold the lock
                shutil.rmtree(stale, ignore_errors=True)
            bar = _bar(len(scans), "skeleton")
            # matplotlib imports and the pictures draw in a second process beside the skeletons
            with Drawer() as drawer:
                try:
                    for scan, stem in zip(scans, stems, strict=True):
                        line, problem = None, None
                        with collected_warnings() as found:
                            try:
                                line = _skeleton_one(scan, stem, out, cfg, args, bar, drawer)
                                written += 1
                            except Exception as e:  # noqa: BLE001 - every failure becomes the scan's message
                                problem = failure_message(shown(scan), e, args.timeout)
                        for w in found:
                            _say(f"warning: {w}", bar)
                        if problem:
                            failures.append((scan, problem))
                        if line:
                            bar.write(line, file=sys.stdout)
                        bar.update(1)
                except KeyboardInterrupt:
                    bar.close()
                    _say(
                        f"interrupted: {plural(written, 'scan')} of {len(scans)} written (each complete), "
                        f"{len(scans) - written - len(failures)} not written"
                    )
                    _report_failures(failures, len(scans))
                    return 130
            bar.close()
    finally:
        if written == 0:
            remove_if_empty(created)
    _report_failures(failures, len(scans))
    return 2 if failures else 0


def one_unit(rows: list, units_out: str | None) -> tuple:
    """Return (the rows in one length unit, failures, notes) for ``rootscope traits``.

    Rows in different known units are converted to ``units_out``, by default the first
    row's known unit; a row whose unit is unknown cannot be converted among known ones
    and becomes a failure, so a column never mixes mm and cm.
    """
    units = [Units.parse(r.get("units")) for r in rows]
    if units_out is None and len(set(units)) <= 1:
        return rows, [], []
    target = Units.parse(units_out) if units_out else next((u for u in units if u.known), None)
    if target is None:
        return rows, [], []
    out, failures = [], []
    converted: Counter = Counter()
    for r, u in zip(rows, units, strict=True):
        if u == target:
            out.append(r)
        elif u.known:
            out.append(row_in_units(r, target))
            converted[str(u)] += 1
        else:
            failures.append(
                (
                    r["file"],
                    f"{shown(r['file'])}: its length unit is unknown and the table is in {target}: give --units "
                    "to say what it is; left out of the table",
                )
            )
    notes = []
    if converted:
        how = ", ".join(f"{plural(n, 'row')} from {u}" for u, n in sorted(converted.items()))
        notes.append(f"the files are in different units: every length is in {target} ({how} converted; --units-out)")
    return out, failures, notes


def cmd_traits(args) -> int:
    cfg = _config(args)
    files = expand_inputs(args.scans, rsml=True)
    out = check_writable_file(args.out)
    from .batch import batch_traits  # the process pool's modules: only the commands that use them

    with output_lock(out):
        bar = _bar(len(files), "traits")
        res = batch_traits(
            files,
            units=args.units,
            config=cfg,
            workers=args.workers,
            progress=lambda p, ok: bar.update(1),
            timeout=args.timeout,
        )
        bar.close()
        for _, w in res.warnings:
            _say(f"warning: {w}")
        rows, unit_failures, notes = one_unit(res.rows, args.units_out)
        for n in notes:
            _say(n)
        failures = res.failures + unit_failures
        if rows:
            write_traits_csv(rows, out)
            print(f"wrote {plural(len(rows), 'row')} to {shown(out)}")
        if res.interrupted:
            kept = f"the finished rows are in {shown(out)}" if rows else "nothing was written"
            _say(f"interrupted: {len(res.unfinished)} of {len(files)} files were not finished; {kept}")
            _report_failures(failures, len(files))
            return 130
    _report_failures(failures, len(files))
    return 2 if failures else 0


def cmd_evaluate_skeleton(args) -> int:
    from .evaluation.skeleton import evaluate_skeleton, failure_plots, markdown_report, speed_test

    # checked before the run, which can take hours, not after it
    check_writable_file(args.json)
    if args.markdown:
        check_writable_file(args.markdown)
    if args.plots:
        check_creatable_dir(args.plots)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    manifest = read_manifest(args.dataset)
    boxes = [b.strip() for b in args.container.split(",") if b.strip()] if args.container else None
    n_rows = len(
        [
            r
            for r in manifest
            if (args.split == "all" or r["split"] == args.split) and (boxes is None or r["container"] in boxes)
        ]
    )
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
        containers=boxes,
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


# --------------------------------------------------------------------------- rootscope batch


def cmd_batch(args) -> int:
    from .batch import run as run_batch  # the Dask and Parquet parts import only when used

    cfg = _config(args)
    executor = "pool" if not args.dask else "dask" if args.dask == "local" else args.dask
    bar = None

    def progress(done: int, total: int, rec) -> None:
        nonlocal bar
        if rec is None:
            if not args.quiet:
                bar = tqdm(total=total, initial=done, desc="batch", unit="scan", file=sys.stderr, smoothing=0.05)
            return
        if rec["error"]:
            _say(f"failed: {rec['error']}", bar)
        elif not args.quiet:
            for w in rec["warnings"]:
                _say(f"warning: {w}", bar)
        if bar is not None:
            bar.update(1)

    try:
        s = run_batch(
            args.inputs,
            args.out,
            executor=executor,
            workers=args.workers,
            units=args.units,
            config=cfg,
            outputs=args.outputs or args.png,
            png=args.png,
            force=args.force,
            retry_failed=args.retry_failed,
            timeout=args.timeout,
            progress=progress,
        )
    finally:
        if bar is not None:
            bar.close()
    for n in s.notes:
        _say(n)
    rate = f", {s.scans_per_hour:,.0f} scans/h" if s.computed else ""
    print(
        f"batch: {plural(s.total, 'scan')}: {plural(s.rows, 'row')}, {s.failures} failed, "
        f"{s.skipped} already done; {s.computed} computed in {s.seconds:.1f} s{rate} "
        f"-> {shown(s.out)}/traits.parquet, traits.csv, roots.parquet, failures.csv"
    )
    if s.interrupted:
        _say(f"interrupted: {len(s.unfinished)} scans not finished; run the same command again to go on")
        return 130
    return 2 if s.failures else 0


def _register_batch(sub) -> None:
    p = sub.add_parser(
        "batch",
        help="resumable batch over thousands of scans: Parquet/CSV tables, process pool or Dask",
        description="Skeletonize every scan of INPUT (files, folders searched recursively, or manifest "
        "CSVs with a 'path' column whose other columns are carried into the rows) and write "
        "DIR/traits.parquet and traits.csv (one row per scan, the manifest's columns first), "
        "roots.parquet (one row per root, with its scan_id) and failures.csv (file, error). "
        "Each finished scan is committed to DIR/.rootscope-batch/journal.jsonl: running the same "
        "command again skips the scans already done (a kill loses only the scans in flight).",
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="scan files, folders of them, or manifest CSVs")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    p.add_argument(
        "--workers", type=positive_int, metavar="N", help="worker processes (default: one per available core)"
    )
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run on the Dask scheduler at ADDRESS (tcp://host:8786), or 'local' for a LocalCluster of --workers",
    )
    p.add_argument("--outputs", action="store_true", help="also write each scan's `rootscope skeleton` files (no PNG)")
    p.add_argument("--png", action="store_true", help="with --outputs, the PNG too (slower: ~0.3 s a scan)")
    p.add_argument("--force", action="store_true", help="forget the results in DIR and compute every scan again")
    p.add_argument("--retry-failed", action="store_true", help="run the scans that failed before again")
    p.add_argument(
        "--quiet", action="store_true", help="no progress bar or warnings (for logs): failures and a summary"
    )
    _add_skeleton_options(p)
    p.set_defaults(func=cmd_batch)


def cmd_evaluate_ablation(args) -> int:
    from .evaluation.ablation import ablation_markdown, evaluate_ablation
    from .skeleton.learned.config import TrainConfig

    check_writable_file(args.json)
    if args.markdown:
        check_writable_file(args.markdown)
    train = TrainConfig(
        budget_minutes=args.budget_minutes,
        max_scans=args.max_scans,
        patch_points=args.patch_points,
    )
    report = evaluate_ablation(
        args.dataset,
        args.runs,
        split=args.split,
        train=train,
        workers=args.workers,
        limit=args.limit,
        train_progress=lambda row: print(f"train epoch {row['epoch']}: {row['seconds']:.0f} s", file=sys.stderr),
    )
    report["command"] = shlex.join(["rootscope"] + sys.argv[1:])
    report["date"] = time.strftime("%Y-%m-%d")
    with atomic_open(args.json) as f:
        json.dump(report, f, indent=2, default=float)
    md = ablation_markdown(report, command=report["command"])
    if args.markdown:
        with atomic_open(args.markdown) as f:
            f.write(md)
    print(md)
    return 0


#: the commands of the skeleton path: their parser is built without the other commands,
#: whose modules import the corpus, the language model and the simulator (~0.3 s)
_CORE_COMMANDS = ("skeleton", "traits", "batch")


def build_parser(core_only: bool = False) -> argparse.ArgumentParser:
    """Return the ``rootscope`` parser; ``core_only``: only skeleton, traits and batch."""
    parser = _Parser(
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
    p.add_argument("scans", nargs="+", metavar="SCAN", help="point cloud file(s) or folder(s) of them")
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
    p.add_argument("scans", nargs="+", metavar="SCAN", help="point cloud or RSML file(s), or folder(s) of them")
    p.add_argument("--out", required=True, metavar="CSV", help="output CSV file")
    p.add_argument(
        "--workers", type=positive_int, metavar="N", help="worker processes (default: one per available core)"
    )
    p.add_argument(
        "--units-out",
        choices=["mm", "cm", "m"],
        help="length unit of the table; files in other units are converted "
        "(default: the first file's unit, when the files differ)",
    )
    _add_skeleton_options(p)
    p.set_defaults(func=cmd_traits)
    _register_batch(sub)
    if core_only:
        return parser
    from .corpus.cli import register as register_qa
    from .lm.cli import register as register_lm
    from .lm.cli import register_evaluate as register_evaluate_vqa
    from .simulation.cli import register as register_simulate
    from .skeleton.learned.cli import register as register_train_directions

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
        "--methods",
        default="wlbc,lbc",
        help="comma-separated: wlbc, lbc, wlbc-learned (W-LBC with the learned directions), "
        "pc-skeletor, pytlidar (default: wlbc,lbc)",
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
        "--workers", type=positive_int, default=1, help="parallel scans (default 1, so per-scan times are not shared)"
    )
    e.add_argument("--limit", type=positive_int, help="only the first N scans of the split")
    e.add_argument(
        "--container",
        metavar="NAME[,NAME...]",
        help="only plants grown in these containers (none: without one, as in Table I; default: all)",
    )
    e.add_argument("--timeout", type=positive_float, default=900.0, help="seconds before a peer run is abandoned")
    e.set_defaults(func=cmd_evaluate_skeleton)
    a = esub.add_parser(
        "ablation",
        help="Table IV: the learned directions trained without each loss term in turn",
        description="Train the learned direction network four times with the same settings and budget "
        "(full L_total; plain LBC instead of L_W-LBC; without L_smooth; without L_conn) into RUNS/<variant>, "
        "then score W-LBC with each on a split, as `evaluate skeleton --methods wlbc-learned`. "
        "Finished runs in RUNS are reused; interrupted ones resume.",
    )
    a.add_argument("dataset", metavar="DATASET", help="folder made by `rootscope simulate`")
    a.add_argument("--split", default="test", help="train, val, test or all (default: test)")
    a.add_argument("--runs", required=True, metavar="DIR", help="one training run folder per variant")
    a.add_argument("--json", required=True, metavar="OUT.json", help="write the full report here")
    a.add_argument("--markdown", metavar="OUT.md", help="also write Table IV as markdown")
    a.add_argument("--budget-minutes", type=positive_float, default=5.0, help="training budget per variant")
    a.add_argument("--max-scans", type=positive_int, default=60, help="training scans per variant (default 60)")
    a.add_argument("--patch-points", type=positive_int, default=512, help="points per training patch")
    a.add_argument("--workers", type=positive_int, default=1, help="parallel scans of the evaluation")
    a.add_argument("--limit", type=positive_int, help="only the first N scans of the split")
    a.set_defaults(func=cmd_evaluate_ablation)
    register_evaluate_vqa(esub)
    register_simulate(sub)
    register_qa(sub)
    register_lm(sub)
    _register_serve(sub)
    register_train_directions(sub)
    return parser


# ---------------------------------------------------------------------------- serve (rootscope.web)
def _register_serve(sub) -> None:
    p = sub.add_parser(
        "serve",
        help="the web app (upload, 3D view, traits, chat) and an OpenAI-compatible endpoint",
        description="Serve the web app and /v1/chat/completions from one process. Jobs, plants and "
        "traits are kept in DIR/rootscope.sqlite, the outputs beside it; a restart re-queues "
        "unfinished jobs. The analyst loads on the first question.",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: 127.0.0.1, loopback only)")
    p.add_argument("--port", type=positive_int, default=8000, help="port (default: 8000)")
    p.add_argument("--data", default="rootscope-data", metavar="DIR", help="data folder (default: ./rootscope-data)")
    p.add_argument("--token", help="bearer token every route needs (default: $ROOTSCOPE_TOKEN; none: open)")
    p.add_argument("--model", metavar="DIR", help="the analyst's model directory (default: the shipped analyst)")
    p.add_argument("--max-upload-mb", type=positive_float, default=500.0, help="largest upload (default: 500)")
    p.add_argument("--workers", type=positive_int, default=1, help="pipeline worker threads (default: 1)")
    p.add_argument("--max-queue", type=positive_int, default=64, help="jobs waiting before 503 (default: 64)")
    p.add_argument("--max-generations", type=positive_int, default=2, help="answers at once (default: 2)")
    p.add_argument("--max-waiting", type=nonnegative_int, default=8, help="chats waiting before 503 (default: 8)")
    p.set_defaults(func=cmd_serve)


def cmd_serve(args) -> int:
    from contextlib import ExitStack

    try:
        import uvicorn

        from .web.app import create_app
        from .web.config import ServeConfig
    except ImportError as e:
        raise RootscopeError(f"rootscope serve needs the [web] extra: pip install 'rootscope[web]' ({e})") from None
    cfg = ServeConfig(
        data_dir=Path(args.data),
        token=args.token or os.environ.get("ROOTSCOPE_TOKEN") or None,
        model=args.model,
        max_upload=int(args.max_upload_mb * 2**20),
        workers=args.workers,
        max_queue=args.max_queue,
        max_generations=args.max_generations,
        max_waiting=args.max_waiting,
    )
    app = create_app(cfg)  # creates the data folder; its jobs are re-queued when the server starts
    with ExitStack() as held:
        try:
            held.enter_context(output_lock(cfg.data_dir))
        except RootscopeError:  # two servers on one folder would both run its queued jobs
            raise RootscopeError(
                "another rootscope serve uses this data folder; stop it or give another --data", cfg.data_dir
            ) from None
        _say(f"serving {shown(cfg.data_dir)} on http://{args.host}:{args.port}/ (OpenAI API at /v1)")
        uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    return 0


def _tolerant_streams() -> None:
    # a file name that is not UTF-8 (or a terminal that is not) must not fail a print
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            try:
                reconfigure(errors="backslashreplace")
            except (ValueError, OSError):
                pass


def _quiet_broken_pipe() -> int:
    """``rootscope qa stats DIR | head``: the reader left; exit quietly, as Unix tools do."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so the flush at exit does not fail again
    except (OSError, ValueError, AttributeError):
        pass
    return 141  # 128 + SIGPIPE, what the shell reports for a tool the pipe ended


def main(argv=None) -> int:
    _tolerant_streams()
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(core_only=command in _CORE_COMMANDS)
    args = parser.parse_args(argv)
    try:
        status = int(args.func(args) or 0)
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except RootscopeError as e:
        print(f"rootscope: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rootscope: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
