"""The benchmark data set: simulated plants, their scans and exact ground truth.

The folder layout, the manifest, the split and the truth files are the data-set format of
``rootscope.dataset``; this module grows the plants (CPlantBox), scans them (cm) and
writes them in that format.

Determinism: every plant's seed is derived from the global seed and its plant id
(``plant_seed``), and everything random about the plant (its age, parameter jitter,
CPlantBox's own generator, the scanner) comes from that seed, so the result does not
depend on the order or the process in which plants are made.

"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..dataset import (
    FORMAT_VERSION,
    SPLITS,
    bucket,
    finished_meta,
    read_manifest,
    row_from_meta,
    truth_visibility,
    write_manifest,
)
from ..errors import RootscopeError
from ..io import write_point_cloud_ply, write_rsml, write_traits_json
from ..io.writers import atomic_write
from ..skeleton.threads import cores
from ..skeleton.traits import compute_traits, visible_tree
from .conditions import CONDITIONS, apply_condition, get_condition, parse_conditions
from .containers import CONTAINERS, get_container
from .engine import grow, require_plantbox
from .scanner import get_scanner, scan
from .species import (
    PLANT_JITTER,
    SPECIES,
    VARIATION_CV,
    add_variation,
    get_species,
    parse_species,
)


@dataclass(frozen=True)
class Preset:
    """A data set composition: plants per (species, condition) cell, and where in each
    species' age range the ages are drawn (``age_window`` as fractions of the range).

    The container slice: ``container_cells`` plants per (species, container) for each of
    ``containers`` (``simulation.containers``), their conditions taken in turn from
    ``conditions``; the plants of the cells above grow without a container."""

    name: str
    description: str
    cells: dict  # species key -> plants per condition
    conditions: tuple
    age_window: tuple = (0.0, 1.0)
    containers: tuple = ()
    container_cells: int = 0


_ALL = tuple(CONDITIONS)
_CONTAINED = tuple(k for k in CONTAINERS if k != "none")
PRESETS: dict = {
    p.name: p
    for p in [
        Preset(
            "small",
            "24 modest plants (2 tap-rooted, 2 fibrous species; control, drought, P deficit; "
            "2 per cell), younger half of each age range: tests and the demo (< 60 s on 2 cores)",
            {"daucus_carota": 2, "pisum_sativum": 2, "hordeum_vulgare": 2, "triticum_aestivum": 2},
            ("control", "drought", "phosphorus_deficit"),
            age_window=(0.0, 0.5),
        ),
        Preset(
            "benchmark",
            "780 plants: all 12 species x 5 conditions x 10 without a container, balanced for "
            "per-species figures, and a container slice of 180 (23 %): 12 species x pot, column, "
            "rhizotron x 5, one per condition",
            {k: 10 for k in SPECIES},
            _ALL,
            containers=_CONTAINED,
            container_cells=5,
        ),
        Preset(
            "containers",
            "180 plants: the benchmark preset's container slice alone, the same plants (ids, "
            "seeds, ages, splits), so it can be made and evaluated without the other 600",
            {k: 0 for k in SPECIES},
            _ALL,
            containers=_CONTAINED,
            container_cells=5,
        ),
        Preset(
            "full",
            "1,500 plants in the paper's composition: two primary species with many samples "
            "(Daucus carota, < 100 roots: 900; Zea mays, 100-500 roots: 500) and ten "
            "complementary species with 10 each (2 per condition)",
            {k: (180 if k == "daucus_carota" else 100 if k == "zea_mays" else 2) for k in SPECIES},
            _ALL,
        ),
    ]
}


def get_preset(name) -> Preset:
    if isinstance(name, Preset):
        return name
    k = str(name).strip().lower()
    if k in PRESETS:
        return PRESETS[k]
    raise RootscopeError(f"unknown preset {name!r}; valid presets: {', '.join(PRESETS)}")


@dataclass(frozen=True)
class PlantSpec:
    """One plant of the plan."""

    plant_id: str
    species: str
    condition: str
    index: int
    age: float
    seed: int
    global_seed: int
    container: str = "none"

    def to_dict(self) -> dict:
        return asdict(self)


def plant_seed(global_seed: int, plant_id: str) -> int:
    """The plant's seed: 31 bits of sha256(global seed, plant id)."""
    h = hashlib.sha256(f"rootscope-sim:{int(global_seed)}:{plant_id}".encode()).digest()
    return int.from_bytes(h[:4], "little") & 0x7FFFFFFF


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), int(stream)])


def plant_age(species: str, seed: int, age_window=(0.0, 1.0)) -> float:
    """Days after sowing, uniform in the window of the species' age range, 0.1 d steps."""
    lo, hi = get_species(species).ages
    a, b = lo + (hi - lo) * age_window[0], lo + (hi - lo) * age_window[1]
    return round(float(_rng(seed, 0).uniform(a, b)), 1)


def plan_dataset(
    preset="small",
    species=None,
    conditions=None,
    n_per_cell: int | None = None,
    seed: int = 0,
    containers=None,
) -> list:
    """Return the PlantSpecs of a data set, in a fixed order: the plants without a
    container (ids ``species-condition-index``), then the container slice
    (``species-container-condition-index``).

    ``species``/``conditions`` restrict (or, for species outside the preset, extend) the
    preset; ``n_per_cell`` replaces every (species, condition) cell's count;
    ``containers`` restricts the container slice (``["none"]`` drops it).
    """
    p = get_preset(preset)
    conds = parse_conditions(conditions) if conditions is not None else list(p.conditions)
    if species is not None:
        keys = parse_species(species)
        default_n = max(p.cells.values())
        cells = {k: p.cells.get(k, default_n) for k in keys}
    else:
        cells = dict(p.cells)
    if n_per_cell is not None:
        if int(n_per_cell) < 1:
            raise RootscopeError(f"--n-per-cell must be at least 1 (got {n_per_cell})")
        cells = {k: int(n_per_cell) for k in cells}
    out = []
    for sp in cells:
        for c in conds:
            for i in range(cells[sp]):
                pid = f"{sp}-{c}-{i:04d}"
                s = plant_seed(seed, pid)
                out.append(PlantSpec(pid, sp, c, i, plant_age(sp, s, p.age_window), s, int(seed)))
    if containers is None:
        boxes = list(p.containers)
    else:
        names = [containers] if isinstance(containers, str) else list(containers)
        boxes = [get_container(part).key for n in names for part in str(n).split(",") if part.strip()]
        boxes = [b for b in dict.fromkeys(boxes) if b != "none"]
    n_box = p.container_cells if boxes and p.container_cells else (1 if boxes else 0)
    for si, sp in enumerate(cells):
        for j, box in enumerate(boxes):
            for i in range(n_box):
                c = conds[(i + j + si) % len(conds)]  # every condition in turn
                pid = f"{sp}-{box}-{c}-{i:04d}"
                s = plant_seed(seed, pid)
                out.append(PlantSpec(pid, sp, c, i, plant_age(sp, s, p.age_window), s, int(seed), box))
    return out


# --------------------------------------------------------------------------- one plant


def simulate_tree(
    species: str, condition: str = "control", age: float | None = None, seed: int = 0, container: str = "none"
):
    """Grow one plant; return (RootTree in cm, details dict). No files are written.

    ``age`` defaults to one drawn from the species' range with ``seed``; ``container``
    names the growth domain (``simulation.containers``; ``none``: the species' box).
    """
    sp = get_species(species)
    box = get_container(container)
    cond = get_condition(condition)
    seed = int(seed) & 0x7FFFFFFF
    age = plant_age(sp.key, seed) if age is None else float(age)
    rng = _rng(seed, 1)
    details: dict = {}

    def modify(plant):
        details["plant_factors"] = add_variation(plant, rng)
        details["root_classes"] = {str(k): v for k, v in apply_condition(plant, cond).items()}

    g = grow(
        sp.parameter_file,
        age,
        seed,
        modify=modify,
        box=sp.box,
        source=sp.parameter_file,
        container=None if box.kind == "open" else box,
    )
    tree = g.tree
    tree.metadata.update(
        {"species": sp.key, "condition": cond.key, "age_days": age, "seed": seed, "container": box.key}
    )
    details.update(n_organs=g.n_organs, n_roots=len(tree), parameter_file=g.parameter_file)
    return tree, details


def generate_plant(spec: PlantSpec, out_dir, scanner="realistic") -> dict:
    """Simulate, scan and write one plant folder; return its manifest row (minus split)."""
    t0 = time.perf_counter()
    s = get_scanner(scanner)
    sp = get_species(spec.species)
    cond = get_condition(spec.condition)
    folder = Path(out_dir) / spec.plant_id
    folder.mkdir(parents=True, exist_ok=True)
    box = get_container(spec.container)
    tree, details = simulate_tree(sp.key, cond.key, spec.age, spec.seed, box.key)
    t_sim = time.perf_counter() - t0
    pts, info = scan(tree, s, rng=_rng(spec.seed, 2))
    t_scan = time.perf_counter() - t0 - t_sim
    vis = visible_tree(tree, resolution=s.resolution)
    traits = compute_traits(vis)
    rule = truth_visibility(s.resolution)
    write_point_cloud_ply(pts, folder / "scan.ply", units="cm", binary=True)
    write_rsml(
        tree,
        folder / "truth.rsml",
        plant_label=spec.plant_id,
        extra_metadata={
            "species": sp.key,
            "condition": cond.key,
            "age_days": spec.age,
            "seed": spec.seed,
            "parameter_file": sp.parameter_file,
            "simulator": "CPlantBox",
            "container": box.key,
        },
    )
    write_traits_json(
        traits,
        folder / "truth.json",
        extra={"visibility": rule, "n_roots_simulated": len(tree), "plant_id": spec.plant_id},
    )
    n = int(traits.root_count)
    meta = {
        "format_version": FORMAT_VERSION,
        "plant_id": spec.plant_id,
        "species": sp.key,
        "species_name": sp.name,
        "common_name": sp.common_name,
        "system": sp.system,
        "group": sp.group,
        "parameter_file": sp.parameter_file,
        "parameter_reference": sp.reference,
        "condition": cond.key,
        "condition_summary": cond.summary,
        "age_days": spec.age,
        "seed": spec.seed,
        "global_seed": spec.global_seed,
        "index": spec.index,
        "units": "cm",
        "up": [0.0, 0.0, 1.0],
        "container_cm": list(sp.box),
        "container": box.key,
        "container_settings": box.to_dict(),
        "perturbations": {
            "within_plant_cv": VARIATION_CV,
            "plant_jitter_sd_log": PLANT_JITTER,
            "plant_factors": details["plant_factors"],
            "condition_factors": {"axial": dict(cond.axial), "lateral": dict(cond.lateral)},
            "root_classes": details["root_classes"],
        },
        "scanner": info,
        "n_points": len(pts),
        "root_count": n,
        "n_roots_simulated": len(tree),
        "bucket": bucket(n),
        "files": {"scan": "scan.ply", "truth_rsml": "truth.rsml", "truth_json": "truth.json"},
        "timing_s": {
            "simulate": round(t_sim, 3),
            "scan": round(t_scan, 3),
            "total": round(time.perf_counter() - t0, 3),
        },
    }
    text = json.dumps(_jsonable(meta), indent=2, allow_nan=False) + "\n"
    atomic_write(folder / "meta.json", lambda f: f.write(text))  # last: marks the plant finished
    return row_from_meta(meta)


def _jsonable(value):
    """Plain JSON data: numpy scalars/arrays to Python, non-finite floats to None."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _work(args):
    spec_dict, out_dir, scanner = args
    spec = PlantSpec(**spec_dict)
    try:
        return spec.plant_id, generate_plant(spec, out_dir, scanner), None
    except Exception as e:  # noqa: BLE001 - one failed plant never stops the batch
        return spec.plant_id, None, f"{type(e).__name__}: {' '.join(str(e).split())}"


# --------------------------------------------------------------------------- the data set


@dataclass
class DatasetResult:
    out_dir: Path
    n_planned: int
    n_generated: int
    n_skipped: int
    failures: dict = field(default_factory=dict)
    manifest: Path | None = None
    elapsed_s: float = 0.0


def _prepare_out(out_dir: Path, config: dict) -> None:
    """Create the folder and write dataset.json, or fail before anything is simulated."""
    if out_dir.exists() and not out_dir.is_dir():
        raise RootscopeError("output path exists and is not a folder", out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RootscopeError(f"cannot create the output folder ({e.strerror or e})", out_dir) from None
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise RootscopeError("output folder is not writable", out_dir)
    cfg_path = out_dir / "dataset.json"
    if cfg_path.is_file():
        try:
            old = json.loads(cfg_path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = {}
        for key in ("seed", "scanner"):
            if key in old and old[key] != config[key]:
                raise RootscopeError(
                    f"output folder holds a data set made with {key}={old[key]!r}, not "
                    f"{config[key]!r}; use another folder (plants would not match)",
                    out_dir,
                )
    text = json.dumps(config, indent=2) + "\n"
    atomic_write(cfg_path, lambda f: f.write(text))  # also proves the folder is writable


def default_workers() -> int:
    """Return the number of worker processes to use: the cores this process may run on."""
    return cores()


def generate_dataset(
    out_dir,
    preset="small",
    species=None,
    conditions=None,
    n_per_cell: int | None = None,
    seed: int = 0,
    scanner="realistic",
    workers: int | None = None,
    progress: Callable | None = None,
    containers=None,
) -> DatasetResult:
    """Make (or finish) a simulated data set in ``out_dir``; return what was done.

    Finished plants (meta.json present) are skipped, so an interrupted run resumes.
    ``progress(done, total, plant_id, error)`` is called in this process after each plant
    (skipped ones included, first). ``workers`` processes (default: all usable CPUs) make
    the plants in parallel; 1 makes them in this process.
    """
    t0 = time.perf_counter()
    require_plantbox()
    p = get_preset(preset)
    s = get_scanner(scanner)
    plan = plan_dataset(p, species, conditions, n_per_cell, seed, containers)
    out_dir = Path(out_dir)
    config = {
        "format_version": FORMAT_VERSION,
        "generator": "rootscope.simulation",
        "preset": p.name,
        "seed": int(seed),
        "scanner": s.name,
        "scanner_settings": s.to_dict(),
        "species": sorted({ps.species for ps in plan}),
        "conditions": sorted({ps.condition for ps in plan}),
        "containers": sorted({ps.container for ps in plan}),
        "n_planned": len(plan),
        "units": "cm",
    }
    _prepare_out(out_dir, config)
    workers = default_workers() if workers is None else max(1, int(workers))

    rows: dict = {}
    todo = []
    for ps in plan:
        meta = finished_meta(out_dir, ps.plant_id)
        if meta is not None:
            rows[ps.plant_id] = row_from_meta(meta)
        else:
            todo.append(ps)
    n_skipped = len(rows)
    total = len(plan)
    done = n_skipped
    if progress is not None and n_skipped:
        progress(done, total, None, None)
    failures: dict = {}

    def record(pid, row, err):
        nonlocal done
        done += 1
        if row is not None:
            rows[pid] = row
        else:
            failures[pid] = err
        if progress is not None:
            progress(done, total, pid, err)

    jobs = [(ps.to_dict(), str(out_dir), s) for ps in todo]
    try:
        if workers == 1 or len(jobs) <= 1:
            for j in jobs:
                record(*_work(j))
        elif jobs:
            # spawn: fresh interpreters, no C++ state of CPlantBox inherited by fork
            ex = ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=mp.get_context("spawn"))
            try:
                futs = {ex.submit(_work, j): j[0]["plant_id"] for j in jobs}
                for fut in as_completed(futs):
                    try:
                        record(*fut.result())
                    except Exception as e:  # noqa: BLE001 - a worker died (e.g. crashed in CPlantBox)
                        record(futs[fut], None, f"{type(e).__name__}: {e}")
            except BaseException:
                ex.shutdown(wait=False, cancel_futures=True)
                raise
            ex.shutdown()
    finally:
        # also after an interruption: the manifest lists what is finished so far
        manifest = write_manifest(out_dir, plan, rows, seed)
    return DatasetResult(
        out_dir=out_dir,
        n_planned=total,
        n_generated=len(rows) - n_skipped,
        n_skipped=n_skipped,
        failures=failures,
        manifest=manifest,
        elapsed_s=time.perf_counter() - t0,
    )


# --------------------------------------------------------------------------- description


def _rng_txt(v) -> str:
    v = list(v)
    if not v:
        return "-"
    lo, hi = min(v), max(v)
    return f"{lo:g}-{hi:g}" if lo != hi else f"{lo:g}"


def dataset_table(out_dir) -> str:
    """A markdown description of a data set: plants per species and condition, visible
    root-count range, age range and points per scan; then totals per bucket and split."""
    rows = read_manifest(out_dir)
    if not rows:
        return "_empty data set: no finished plants_\n"
    conds = [c for c in CONDITIONS if any(r["condition"] == c for r in rows)]
    conds += sorted({r["condition"] for r in rows} - set(conds))
    species = [k for k in SPECIES if any(r["species"] == k for r in rows)]
    species += sorted({r["species"] for r in rows} - set(species))
    head = ["species", "system"] + conds + ["plants", "age (d)", "roots (visible)", "points per scan"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
    for sp in species:
        rs = [r for r in rows if r["species"] == sp]
        name = SPECIES[sp].name if sp in SPECIES else sp
        system = rs[0]["system"]
        counts = [str(sum(r["condition"] == c for r in rs)) for c in conds]
        pts = [r["n_points"] for r in rs]
        lines.append(
            "| "
            + " | ".join(
                [f"*{name}*", system]
                + counts
                + [
                    str(len(rs)),
                    _rng_txt(r["age_days"] for r in rs),
                    _rng_txt(r["root_count"] for r in rs),
                    f"{min(pts) / 1000:.0f}k-{max(pts) / 1000:.0f}k",
                ]
            )
            + " |"
        )
    pts = [r["n_points"] for r in rows]
    total = (
        ["**total**", ""]
        + [str(sum(r["condition"] == c for r in rows)) for c in conds]
        + [
            str(len(rows)),
            _rng_txt(r["age_days"] for r in rows),
            _rng_txt(r["root_count"] for r in rows),
            f"{min(pts) / 1000:.0f}k-{max(pts) / 1000:.0f}k",
        ]
    )
    lines.append("| " + " | ".join(total) + " |")
    buckets = {b: sum(r["bucket"] == b for r in rows) for b in ("lt100", "100to500", "ge500")}
    splits = {s: sum(r["split"] == s for r in rows) for s, _ in SPLITS}
    lines += [
        "",
        "Visible-root buckets: "
        + ", ".join(f"{k} {v}" for k, v in buckets.items())
        + ". Splits: "
        + ", ".join(f"{k} {v}" for k, v in splits.items())
        + f". Median points per scan: {int(np.median(pts)):,}.",
    ]
    return "\n".join(lines) + "\n"
