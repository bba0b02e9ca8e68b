"""Field references and their rendering: ``[[field]]`` -> "23.4 cm".

Syntax (regular on purpose: the next issue's tokenizer makes every reference one token):

- ``[[name]]``          a field of the only plant in the prompt
- ``[[plant_k.name]]``  a field of plant k (1-based) when the prompt has several plants
- ``[[threshold]]``     the threshold of a judgment question
- ``[[species_read]]`` (and the other names of ``reads.READ_NAMES``) a calibrated read
  of the item (``item["reads"]``); it renders as its likeliest entry and probability

``name`` is a field of ``fields.FIELDS``. Answers contain numbers only through
references; the renderer substitutes the measured value and its unit.

Number format: counts as integers; other values with three significant digits below
100 and as whole numbers from 100 on (rounding 18263 to 18300 could make two different
values of a comparison look equal), never scientific notation, trailing zeros dropped
(18263 cm^3, 312 cm, 23.4 cm, 1.5 cm, 0.0555 cm, 42 cm), percentages as "48 %", ratios
and indices bare (0.44), angles in "deg".
"""

from __future__ import annotations

import math
import re

from .fields import FIELD_BY_NAME
from .reads import READ_NAMES, entry_text

REF_RE = re.compile(r"\[\[(?:plant_(\d+)\.)?([a-z][a-z0-9_]*)\]\]")
THRESHOLD = "threshold"


def unit_of(kind: str, units: str) -> str:
    """Return the unit text of a field kind in the data's length unit (e.g. "cm")."""
    u = units if units and units != "unknown" else "units"
    return {
        "count": "",
        "length": u,
        "angle": "deg",
        "density": f"{u}^-2",
        "volume": f"{u}^3",
        "ratio": "",
        "percent": "%",
        "per_length": f"per {u}",
        "index": "",
    }[kind]


def _number(v: float, kind: str) -> str:
    if kind == "count":
        return str(round(v))
    if v == 0 or not math.isfinite(v):
        return "0" if v == 0 else "n/a"
    a = abs(v)
    if kind == "percent":
        return f"{v:.0f}" if a >= 10 else f"{v:.1f}"
    digits = 3 - math.floor(math.log10(a)) - 1
    digits = max(0, digits)
    s = f"{v:.{digits}f}"
    if "." in s:  # 42.0 -> 42, 0.0500 -> 0.05: no digits that were never measured
        s = s.rstrip("0").rstrip(".")
    return s


def format_value(name: str, value: float | None, units: str, kind: str | None = None) -> str:
    """Return a field value as text with its unit ("23.4 cm", "54.2 deg", "312")."""
    if value is None:
        return "n/a"
    kind = kind or FIELD_BY_NAME[name].kind
    num = _number(float(value), kind)
    unit = unit_of(kind, units)
    return f"{num} {unit}" if unit else num


def parse_ref(match) -> tuple:
    """Return (plant index or None, name) of a REF_RE match."""
    k, name = match.group(1), match.group(2)
    return (int(k) if k is not None else None), name


def lookup(item: dict, plant: int | None, name: str):
    """Return the evidence entry {"value", "level", "kind"} a reference points to, or None.

    ``[[name]]`` resolves only when the item has one plant; ``[[plant_k.name]]`` when
    plant k exists (for one plant, ``plant_1`` is accepted too).
    """
    if name == THRESHOLD and plant is None:
        t = item.get("threshold")
        return None if t is None else {"value": t["value"], "level": None, "kind": t["kind"]}
    if name in READ_NAMES:
        read = (item.get("reads") or {}).get(name) if plant is None else None
        if read is None:
            return None
        if read["what"] == "value":  # a value: rendered, compared and scored like the field
            return {"value": read["value"], "level": None, "kind": FIELD_BY_NAME[read["field"]].kind, "read": read}
        return {"value": None, "level": None, "kind": "read", "read": read}
    plants = item["plants"]
    if plant is None:
        if len(plants) != 1:
            return None
        p = plants[0]
    else:
        if not 1 <= plant <= len(plants):
            return None
        p = plants[plant - 1]
    e = p["fields"].get(name)
    if e is None or e.get("value") is None:
        return None
    return {"value": e["value"], "level": e.get("level"), "kind": FIELD_BY_NAME[name].kind}


def render(text: str, item: dict) -> str:
    """Return ``text`` with every reference replaced by its value and unit.

    A reference that does not resolve is left visible as ``[[?name]]`` (the verifier
    rejects such answers; rendering never hides a bad citation).
    """
    units = item.get("units", "unknown")

    def sub(m):
        plant, name = parse_ref(m)
        e = lookup(item, plant, name)
        if e is None:
            return f"[[?{m.group(0)[2:-2]}]]"
        if e["kind"] == "read":
            top = e["read"]["ranked"][0]
            return entry_text({**top, "label": f"{top['label']} (p ="}) + ")"
        return format_value(name, e["value"], units, kind=e["kind"])

    return REF_RE.sub(sub, text)
