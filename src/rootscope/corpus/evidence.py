"""The Evidence block: extracted traits as named fields with value, unit and level.

Every number a corpus shows is one of the *evidence fields* of ``fields.FIELDS``. This
module reads their values from an extracted record or a Traits.to_dict()
(``extracted_values``, ``traits_values``, ``shape_values``), holds the reference
populations that give them levels (``Reference``, ``ReferenceSet``,
``build_references``) and makes one plant's evidence block and its prompt text
(``evidence_block``, ``evidence_text``, with ``render.format_value``).

Levels
------
A value's level is the bin of its mid-rank percentile p in a reference population:
p < 10 % very low, 10-30 % low, 30-70 % typical, 70-90 % high, >= 90 % very high.
The mid-rank, p = (#smaller + #equal / 2) / n, keeps ties in the middle (every tap
root plant has one first-order root: that is "typical", not "very high").
Reference populations are the *extracted* values of the train split (like is compared
with like: the evidence is extracted too), per species when the prompt names the
species and the species has at least ``MIN_SPECIES_REFERENCE`` reference plants,
otherwise the whole train split. The prompt states which reference it used.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .fields import FIELD_NAMES, FIELDS, MAX_ORDER
from .render import format_value

LEVELS = ("very low", "low", "typical", "high", "very high")
LEVEL_CUTS = (0.10, 0.30, 0.70, 0.90)
MIN_SPECIES_REFERENCE = 8


def level_index(level: str) -> int:
    return LEVELS.index(level)


def traits_values(traits: dict) -> dict:
    """Return {field: value or None} of the ``traits`` fields from a Traits.to_dict()."""
    out = {}
    for f in FIELDS:
        if f.source != "traits" or f.group == "orders":
            continue
        v = traits.get(f.name)
        out[f.name] = None if v is None or not np.isfinite(float(v)) else float(v)
    cpo = {int(k): int(v) for k, v in (traits.get("count_per_order") or {}).items()}
    for k in range(1, MAX_ORDER + 1):
        n = cpo.get(k, 0) if k < MAX_ORDER else sum(v for o, v in cpo.items() if o >= MAX_ORDER)
        out[f"count_order_{k}"] = float(n)
    root_count = out.get("root_count")
    if root_count is not None:
        out["root_count"] = float(int(root_count))
    return out


def shape_values(features: dict) -> dict:
    """Return {field: value} of the ``shape`` fields from ``extract.tree_features``."""
    lf = features.get("length_fraction_by_third") or [0.0, 0.0, 0.0]
    bd = features.get("branching_density_by_third") or [0.0, 0.0, 0.0]
    return {
        "spread_ratio": float(features.get("spread_ratio", 0.0)),
        "length_share_upper": 100.0 * float(lf[0]),
        "length_share_middle": 100.0 * float(lf[1]),
        "length_share_lower": 100.0 * float(lf[2]),
        "branching_density_upper": float(bd[0]),
        "branching_density_middle": float(bd[1]),
        "branching_density_lower": float(bd[2]),
        "asymmetry": float(features.get("asymmetry", 0.0)),
        "tortuosity": float(features.get("tortuosity", 1.0)),
        "axial_angle_deg": float(features.get("axial_angle_from_vertical_deg", 0.0)),
        "lateral_length_share": 100.0 * float(features.get("lateral_length_fraction", 0.0)),
    }


def extracted_values(record: dict) -> dict:
    """Return {field: value or None} for every field of an extracted record."""
    return {**traits_values(record["traits"]), **shape_values(record.get("features") or {})}


# --------------------------------------------------------------------------- reference


@dataclass
class Reference:
    """Sorted reference values per field for one population (a species or all plants)."""

    name: str  # species key, or "all"
    label: str  # how the prompt names it
    n: int
    values: dict = field(default_factory=dict)  # field -> sorted np.ndarray

    @classmethod
    def from_values(cls, name: str, label: str, rows: list) -> Reference:
        vals = {}
        for f in FIELD_NAMES:
            a = np.array([r[f] for r in rows if r.get(f) is not None], dtype=float)
            vals[f] = np.sort(a[np.isfinite(a)])
        return cls(name, label, len(rows), vals)

    def percentile(self, name: str, value: float | None) -> float | None:
        a = self.values.get(name)
        if value is None or a is None or len(a) == 0:
            return None
        lo = np.searchsorted(a, value, side="left")
        hi = np.searchsorted(a, value, side="right")
        return float((lo + 0.5 * (hi - lo)) / len(a))

    def level(self, name: str, value: float | None) -> str | None:
        p = self.percentile(name, value)
        if p is None:
            return None
        return LEVELS[int(np.searchsorted(LEVEL_CUTS, p, side="right"))]

    def quantile(self, name: str, q: float) -> float | None:
        a = self.values.get(name)
        if a is None or len(a) == 0:
            return None
        return float(np.quantile(a, q))

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "label": self.label,
            "n": self.n,
            "values": {k: [float(x) for x in v] for k, v in self.values.items()},
        }

    @classmethod
    def from_dict(cls, d: dict) -> Reference:
        return cls(d["name"], d["label"], int(d["n"]), {k: np.asarray(v, dtype=float) for k, v in d["values"].items()})


@dataclass
class ReferenceSet:
    """The global reference and the per-species ones (species with enough plants)."""

    global_ref: Reference
    species: dict = field(default_factory=dict)  # species key -> Reference
    units: str | None = None  # length unit of the reference values ("cm"); None: not recorded

    def for_species(self, species: str | None) -> Reference:
        """Return the species' reference when there is one, else the global one."""
        if species is not None and species in self.species:
            return self.species[species]
        return self.global_ref

    def to_dict(self) -> dict:
        return {
            "global": self.global_ref.to_dict(),
            "units": self.units,
            "species": {k: v.to_dict() for k, v in self.species.items()},
        }

    @classmethod
    def from_dict(cls, d: dict) -> ReferenceSet:
        return cls(
            Reference.from_dict(d["global"]),
            {k: Reference.from_dict(v) for k, v in d["species"].items()},
            d.get("units"),
        )


def build_references(
    values_by_plant: dict,
    species_of: dict,
    species_names: dict,
    min_species: int = MIN_SPECIES_REFERENCE,
    units: str | None = None,
) -> ReferenceSet:
    """Return the ReferenceSet of the given plants' extracted values.

    ``values_by_plant`` maps plant id -> {field: value}; ``species_of`` plant id ->
    species key; ``species_names`` species key -> display name.
    """
    rows = list(values_by_plant.values())
    g = Reference.from_values("all", f"all reference plants ({len(rows)} train plants of every species)", rows)
    per: dict = {}
    for pid, v in values_by_plant.items():
        per.setdefault(species_of[pid], []).append(v)
    sp = {
        k: Reference.from_values(k, f"{species_names.get(k, k)} ({len(v)} train plants)", v)
        for k, v in sorted(per.items())
        if len(v) >= min_species
    }
    return ReferenceSet(g, sp, units)


# --------------------------------------------------------------------------- blocks


def evidence_block(values: dict, reference: Reference) -> dict:
    """Return {field: {"value", "level"}} of one plant against one reference."""
    return {f: {"value": values.get(f), "level": reference.level(f, values.get(f))} for f in FIELD_NAMES}


def evidence_text(plant: dict, units: str, multi: bool) -> str:
    """Return the prompt text of one plant's evidence (``plant`` is an item's plant entry).

    ``plant`` has ``index`` (1-based), ``species_label`` (None when not given),
    ``reference_label`` and ``fields`` ({field: {"value", "level"}}).
    """
    head = f"Plant {plant['index']}." if multi else "Plant."
    sp = plant.get("species_label")
    head += f" Species: {sp}." if sp else " Species: not given."
    head += f" Levels against {plant['reference_label']}."
    prefix = f"plant_{plant['index']}." if multi else ""
    lines = [head]
    groups = {"traits": "Traits", "orders": "Roots per order", "shape": "Shape"}
    for g, title in groups.items():
        lines.append(f"{title}:")
        for f in FIELDS:
            if f.group != g:
                continue
            e = plant["fields"][f.name]
            if e["value"] is None:
                lines.append(f"- {prefix}{f.name} = n/a")
            else:
                lines.append(f"- {prefix}{f.name} = {format_value(f.name, e['value'], units)} ({e['level']})")
    return "\n".join(lines)
