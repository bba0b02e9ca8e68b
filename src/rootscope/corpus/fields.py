"""The evidence fields: the fixed vocabulary of every number a corpus shows.

A field (``FIELDS``) has a name that answers cite as ``[[name]]`` (one plant in the
prompt) or ``[[plant_k.name]]`` (several), a human label without digits, a unit kind
that ``render`` turns into the unit of the data (cm, cm^2, deg, ...), and a source:
``traits`` fields exist in both the extracted record and the simulator's truth.json
(so they can carry true labels), ``shape`` fields come from ``extract.tree_features``
and exist for extracted trees only.

A kind's dimension in length is ``LENGTH_POWER`` (length^1, volume^3, ...);
``unit_factor`` and ``in_units`` convert values between length units with it
(through ``rootscope.units.Units``; ``length_unit`` reads a unit name).

This module imports no other module of the corpus: ``evidence``, ``render``,
``templates`` and the analyst all read the vocabulary from here.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..units import Units

#: orders 1..MAX_ORDER get a count field; the last one counts that order and higher
MAX_ORDER = 4


@dataclass(frozen=True)
class Field:
    """One evidence field: ``name`` (cited as [[name]]), ``label`` (no digits), unit kind."""

    name: str
    label: str
    kind: str  # count, length, angle, density, volume, ratio, percent, per_length, index
    source: str  # "traits" (also in truth.json) or "shape" (extracted tree only)
    group: str  # "traits", "orders" or "shape": the evidence block's sections


_ORDER_WORDS = {1: "first", 2: "second", 3: "third", 4: "fourth"}

FIELDS: tuple = (
    Field("root_count", "root count", "count", "traits", "traits"),
    Field("total_length", "total root length", "length", "traits", "traits"),
    Field("longest_root_length", "longest root length", "length", "traits", "traits"),
    Field("depth", "hierarchical depth", "length", "traits", "traits"),
    Field("max_depth", "maximum depth", "length", "traits", "traits"),
    Field("width", "horizontal width", "length", "traits", "traits"),
    Field("mean_branching_angle_deg", "mean branching angle", "angle", "traits", "traits"),
    Field("root_density", "root density", "density", "traits", "traits"),
    Field("mean_radius", "mean root radius", "length", "traits", "traits"),
    Field("convex_hull_volume", "convex hull volume", "volume", "traits", "traits"),
    *(
        Field(
            f"count_order_{k}",
            f"{_ORDER_WORDS[k]}-order roots" + (" and higher" if k == MAX_ORDER else ""),
            "count",
            "traits",
            "orders",
        )
        for k in range(1, MAX_ORDER + 1)
    ),
    Field("spread_ratio", "width-to-depth ratio", "ratio", "shape", "shape"),
    Field("length_share_upper", "length share in the upper third", "percent", "shape", "shape"),
    Field("length_share_middle", "length share in the middle third", "percent", "shape", "shape"),
    Field("length_share_lower", "length share in the lower third", "percent", "shape", "shape"),
    Field("branching_density_upper", "branching density in the upper third", "per_length", "shape", "shape"),
    Field("branching_density_middle", "branching density in the middle third", "per_length", "shape", "shape"),
    Field("branching_density_lower", "branching density in the lower third", "per_length", "shape", "shape"),
    Field("asymmetry", "asymmetry index", "index", "shape", "shape"),
    Field("tortuosity", "tortuosity", "ratio", "shape", "shape"),
    Field("axial_angle_deg", "angle of first-order roots from vertical", "angle", "shape", "shape"),
    Field("lateral_length_share", "length share in laterals", "percent", "shape", "shape"),
)
FIELD_BY_NAME: dict = {f.name: f for f in FIELDS}
FIELD_NAMES: tuple = tuple(f.name for f in FIELDS)
TRUTH_FIELDS: tuple = tuple(f.name for f in FIELDS if f.source == "traits")

#: how a field kind's value scales with the length unit (length^power); the kinds not
#: named (count, angle, ratio, percent, index) do not depend on it
LENGTH_POWER = {"length": 1, "volume": 3, "density": -2, "per_length": -1}


def length_unit(text: str | None) -> Units:
    """Return the Units a name says; None, "" and a name that is not a length unit are
    UNKNOWN (a traits file may say anything)."""
    try:
        return Units.parse(text)
    except ValueError:
        return Units.UNKNOWN


def unit_factor(kind: str, units: str | None, to: str | None) -> float:
    """Return the factor that takes a value of field kind ``kind`` from length unit
    ``units`` to ``to`` (mm, cm, m); 1 when either unit is unknown or the kind has none."""
    power = LENGTH_POWER.get(kind)
    if power is None:
        return 1.0
    return length_unit(units).factor(length_unit(to), power)


def in_units(values: dict, units: str | None, to: str | None) -> dict:
    """Return field values converted from length unit ``units`` to ``to`` (see ``unit_factor``)."""
    return {
        name: v if v is None or name not in FIELD_BY_NAME else v * unit_factor(FIELD_BY_NAME[name].kind, units, to)
        for name, v in values.items()
    }
