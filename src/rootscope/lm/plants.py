"""The plants of a chat session, read from the files a user gives (``read_plants``).

- a scan in any format ``rootscope.io`` reads: skeletonized with the settings of
  ``rootscope skeleton`` (``skeleton_config``), then traits and shape features as the
  corpus extractor computes them, and the rule-based Observation;
- an RSML file: one plant per ``<plant>``;
- a ``NAME.traits.json`` written by ``rootscope skeleton``: read from the ``NAME.rsml``
  beside it when there is one, for the full evidence;
- a traits CSV written by ``rootscope traits``: one plant per row.

A traits file alone has no skeleton, so its shape fields are not measured: they show as
``n/a`` (nothing is made up) and its Observation says that it is not available
(``NO_OBSERVATION``). Every reader returns ``ChatPlant``s; a file that cannot be read
raises a RootscopeError that names it.
"""

from __future__ import annotations

import csv
import json
import re
from dataclasses import dataclass
from pathlib import Path

from .. import load
from ..corpus.evidence import extracted_values, traits_values
from ..corpus.extract import traits_record
from ..corpus.fields import FIELDS
from ..corpus.observation import RuleObserver
from ..errors import RootscopeError
from ..io import SUPPORTED_EXTENSIONS, read_rsml_plants
from ..skeleton import SkeletonConfig, skeletonize

#: the Observation of a plant loaded from a traits file (it has no skeleton to describe)
NO_OBSERVATION = "Not available: the plant was loaded from a traits file, without its skeleton."


@dataclass
class ChatPlant:
    """One plant of a session: its evidence values and Observation."""

    name: str
    source: str  # the file it came from
    units: str
    values: dict  # field -> value; None (or absent) when not measured
    observation: str
    read_extra: dict | None = None  # the tree's distribution features for the reads (its units)
    converted_from: str | None = None  # the unit the file was in, when the session converted it


#: file stems that say nothing about the plant: such a file is named after its folder
GENERIC_STEMS = re.compile(
    r"(scan|cloud|points?|point_?cloud|pc|roots?|plant|truth|extracted|data|sample|traits|tree|skeleton|out|output)"
    r"([_\-. ]?\d+)?",
    re.IGNORECASE,
)


def plant_name(path) -> str:
    """Return the name of the plant in a file: its stem (``maize_12.ply`` -> ``maize_12``),
    or its folder's name when the stem is generic (``plant_0007/scan.ply`` -> ``plant_0007``,
    ``a/scan_2.ply`` -> ``a``), which is how simulated data sets and many scanners name files."""
    p = Path(str(path))
    stem = p.name[: -len(".traits.json")] if p.name.endswith(".traits.json") else p.stem
    parent = p.parent.name if str(p.parent) not in ("", ".") else Path.cwd().name
    if GENERIC_STEMS.fullmatch(stem) and parent:
        return parent
    return stem


def needs_skeleton(path) -> bool:
    """True when ``read_plants`` will skeletonize the file (a scan, not a traits file)."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext in (".json", ".rsml") or ext not in SUPPORTED_EXTENSIONS:
        return False
    return not (ext == ".csv" and p.is_file() and "root_count" in _csv_header(p))


def skeleton_config() -> SkeletonConfig:
    """Return the settings of ``rootscope skeleton`` without options (its defaults)."""
    return SkeletonConfig()


def _tree_plant(name: str, source: Path, tree) -> ChatPlant:
    """A plant measured on a root tree like the corpus extractor: traits, shape, Observation."""
    rec = traits_record(tree)
    return ChatPlant(
        name,
        str(source),
        tree.units or "unknown",
        extracted_values(rec),
        RuleObserver().observe(rec),
        rec.get("read_features"),
    )


def _traits_plant(name: str, source: Path, traits: dict) -> ChatPlant:
    """A plant of a Traits.to_dict()-like dict: traits fields only."""
    try:
        values = traits_values(traits)
    except (TypeError, ValueError) as e:
        raise RootscopeError(f"a trait is not a number ({e})", source) from None
    return ChatPlant(name, str(source), str(traits.get("units") or "unknown"), values, NO_OBSERVATION)


def _read_scan(path: Path, units: str | None) -> list:
    cloud = load(path, units=units)
    try:
        sk = skeletonize(cloud, skeleton_config())
    except RootscopeError as e:
        if e.path:
            raise
        raise RootscopeError(str(e), path) from None
    except Exception as e:  # noqa: BLE001 - a bug must not end the session; report it as such
        raise RootscopeError(f"internal error while skeletonizing ({type(e).__name__}: {e})", path) from None
    return [_tree_plant(plant_name(path), path, sk.tree)]


def _read_rsml(path: Path, units: str | None) -> list:
    trees = [t for t in read_rsml_plants(path) if len(t)]
    plants = []
    for k, tree in enumerate(trees):
        if units:
            tree.units = units
        base = plant_name(path)
        label = tree.metadata.get("plant_label") or f"{base}_{k + 1}"
        plants.append(_tree_plant(base if len(trees) == 1 else str(label), path, tree))
    return plants


def _read_traits_json(path: Path) -> list:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise RootscopeError(f"cannot read file ({e})", path) from None
    except ValueError as e:
        raise RootscopeError(f"not valid JSON ({e})", path) from None
    if not isinstance(data, dict) or "root_count" not in data:
        raise RootscopeError("not a traits file written by `rootscope skeleton` (no root_count)", path)
    stem = path.name[: -len(".traits.json")] if path.name.endswith(".traits.json") else path.stem
    name = plant_name(data["file"]) if data.get("file") and GENERIC_STEMS.fullmatch(stem) else plant_name(path)
    rsml = path.with_name(f"{stem}.rsml")
    if path.name.endswith(".traits.json") and rsml.is_file():
        # `rootscope skeleton` wrote the tree beside it: the full evidence, shape included
        plants = _read_rsml(rsml, str(data.get("units")) if data.get("units") else None)
        if len(plants) == 1:
            plants[0].name, plants[0].source = name, str(path)
            return plants
    return [_traits_plant(name, path, data)]


def _csv_header(path: Path) -> list:
    try:
        with open(path, newline="", encoding="utf-8") as f:
            return next(csv.reader(f), [])
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise RootscopeError(f"cannot read file ({e})", path) from None


#: the whole-plant trait columns of a traits CSV that are evidence fields
_TRAIT_COLUMNS = {f.name for f in FIELDS if f.source == "traits" and f.group == "traits"}


def _csv_traits(row: dict, line: int, path: Path) -> dict:
    """Return the Traits.to_dict()-like dict of one traits CSV row."""
    traits: dict = {"units": row.get("units") or "unknown", "count_per_order": {}}
    for key, cell in row.items():
        m = re.fullmatch(r"count_order_(\d+)", key or "")
        if not m and key not in _TRAIT_COLUMNS:
            continue
        cell = (cell or "").strip()
        try:
            value = float(cell) if cell else None
        except ValueError:
            raise RootscopeError(f"line {line}: {key} is not a number ({cell!r})", path) from None
        if m:  # an order column a row leaves empty: the plant has no root of that order
            traits["count_per_order"][m.group(1)] = int(value or 0)
        else:
            traits[key] = value
    return traits


def _read_traits_csv(path: Path) -> list:
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise RootscopeError(f"cannot read the traits CSV ({e})", path) from None
    if not rows:
        raise RootscopeError("the traits CSV has no rows", path)
    plants = []
    for i, row in enumerate(rows):
        name = plant_name(row["file"]) if row.get("file") else f"{path.stem}_{i + 1}"
        if row.get("plant"):  # a row of one plant of a multi-plant RSML file
            name = f"{name}_{row['plant']}"
        plants.append(_traits_plant(name, path, _csv_traits(row, i + 2, path)))
    return plants


def read_plants(path, units: str | None = None) -> list:
    """Return the plants in a file (see the module notes); RootscopeError names the file.

    ``units`` is the length unit of a scan's or RSML file's coordinates when given (as
    ``rootscope skeleton --units``); traits files state their own.
    """
    path = Path(path)
    if not path.is_file():
        raise RootscopeError("file does not exist" if not path.exists() else "is not a file", path)
    ext = path.suffix.lower()
    if ext == ".json":
        return _read_traits_json(path)
    if ext == ".rsml":
        return _read_rsml(path, units)
    if ext == ".csv" and "root_count" in _csv_header(path):
        return _read_traits_csv(path)
    if ext in SUPPORTED_EXTENSIONS:
        return _read_scan(path, units)
    raise RootscopeError(
        f"unknown file type {ext or '(none)'}: give a scan "
        f"({', '.join(SUPPORTED_EXTENSIONS)}), an .rsml file, a NAME.traits.json "
        "or a traits .csv",
        path,
    )
