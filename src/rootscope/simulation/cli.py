"""`rootscope simulate`: make a simulated benchmark data set, or describe one.

The thin CLI layer: parses, calls ``rootscope.simulation.dataset``, shows a tqdm bar.
"""

from __future__ import annotations

import argparse
import sys

from ..errors import RootscopeError
from .conditions import CONDITIONS
from .containers import CONTAINERS
from .dataset import PRESETS, dataset_table, generate_dataset, plan_dataset
from .scanner import SCANNERS
from .species import SPECIES


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``simulate`` command to the rootscope CLI's subparsers."""
    p = subparsers.add_parser(
        "simulate",
        help="make a simulated benchmark data set (CPlantBox root systems, virtual scans, exact truth)",
        description="Simulate root systems with CPlantBox (GPL-3, `pip install rootscope[sim]`), "
        "scan them with a virtual scanner and write scan.ply, truth.rsml, truth.json "
        "and meta.json per plant plus manifest.csv. Deterministic for a seed; "
        "an interrupted run resumes where it stopped.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="presets:\n"
        + "\n".join(f"  {k:10s} {v.description}" for k, v in PRESETS.items())
        + "\n\nspecies: "
        + ", ".join(SPECIES)
        + "\nconditions: "
        + ", ".join(CONDITIONS)
        + "\ncontainers: "
        + ", ".join(f"{k} ({c.summary})" for k, c in CONTAINERS.items()),
    )
    p.add_argument("--preset", default="small", choices=list(PRESETS), help="data set composition (default: small)")
    p.add_argument(
        "--species",
        action="append",
        metavar="NAME[,NAME...]",
        help="only these species (repeat or comma-separate; default: the preset's)",
    )
    p.add_argument(
        "--conditions",
        action="append",
        metavar="NAME[,NAME...]",
        help="only these growth conditions (default: the preset's)",
    )
    p.add_argument(
        "--n-per-cell", type=int, metavar="N", help="plants per (species, condition) cell, replacing the preset's"
    )
    p.add_argument(
        "--containers",
        action="append",
        metavar="NAME[,NAME...]",
        help="only these containers in the container slice (pot, column, rhizotron; none: no slice; "
        "default: the preset's)",
    )
    p.add_argument("--seed", type=int, default=0, help="global seed (default: 0)")
    p.add_argument(
        "--scanner", default="realistic", choices=list(SCANNERS), help="virtual scanner preset (default: realistic)"
    )
    p.add_argument("--workers", type=int, metavar="N", help="parallel processes (default: all usable CPUs)")
    p.add_argument("--out", metavar="DIR", help="output folder (created; resumed if it exists)")
    p.add_argument("--describe", metavar="DIR", help="print a markdown table describing the data set in DIR and exit")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    if args.describe:
        sys.stdout.write(dataset_table(args.describe))
        return 0
    if not args.out:
        raise RootscopeError("simulate needs --out DIR (or --describe DIR)")
    # validate names before touching the disk or starting CPlantBox
    plan = plan_dataset(args.preset, args.species, args.conditions, args.n_per_cell, args.seed, args.containers)
    bar = None
    if not args.quiet:
        # tqdm takes 60 ms to import: only a run that shows its bar pays it
        from tqdm import tqdm

        bar = tqdm(total=len(plan), unit="plant", desc="simulate", file=sys.stderr)

    def progress(done, total, plant_id, error):
        if bar is not None:
            bar.n = done
            if plant_id:
                bar.set_postfix_str(plant_id if error is None else f"{plant_id} FAILED", refresh=False)
            bar.refresh()

    try:
        res = generate_dataset(
            args.out,
            preset=args.preset,
            species=args.species,
            conditions=args.conditions,
            n_per_cell=args.n_per_cell,
            seed=args.seed,
            containers=args.containers,
            scanner=args.scanner,
            workers=args.workers,
            progress=progress,
        )
    finally:
        if bar is not None:
            bar.close()
    print(
        f"{res.n_generated} plants made, {res.n_skipped} already there, "
        f"{len(res.failures)} failed, in {res.elapsed_s:.1f} s; manifest: {res.manifest}"
    )
    for pid, err in sorted(res.failures.items()):
        print(f"rootscope: plant {pid} failed: {err}", file=sys.stderr)
    return 1 if res.failures else 0
