"""How an answer names what it cites: every ``[[field]]`` of an Evidence line follows its label.

The corpus writes each citation of an Evidence line after the field's own label
(``maximum depth [[max_depth]] (low)``, ``species read [[species_read]]``, for several
plants ``hierarchical depth of plant 1 [[plant_1.depth]] (high), plant 2 [[plant_2.depth]]``).
A model that writes one field's name before another's number says something false however
right the number is (``maximum root radius 22.5 cm`` for the maximum depth), so the
verifier rejects it (``label_mismatch``) and grounded decoding cannot write it:

- in the Evidence line each citation is ``LABEL [[name]]``, ``LABEL of plant k
  [[plant_k.name]]``, ``LABEL [[plant_k.name]]``, or ``plant k [[plant_k.name]]`` right
  after a citation of the same field, optionally after "and ";
- anywhere, a citation right after another field's label or one of its synonyms (``the
  root count [[total_length]]``, ``the root radii [[max_depth]]``) is a mismatch.
"""

from __future__ import annotations

import re

from .fields import FIELD_BY_NAME
from .render import THRESHOLD
from .templates import READ_LABELS

#: field or read name -> the words an answer writes before citing it
LABELS: dict = {**{n: f.label for n, f in FIELD_BY_NAME.items()}, **READ_LABELS, THRESHOLD: "threshold"}
#: other words that name one field only (a citation right after them is that field's);
#: the Evidence line still takes the label itself
SYNONYMS: dict = {
    "root_count": ("number of roots", "root number"),
    "total_length": ("total length",),
    "longest_root_length": ("longest root",),
    "max_depth": ("maximum root depth", "rooting depth", "max depth"),
    "width": ("root width", "horizontal extent"),
    "mean_branching_angle_deg": ("branching angle",),
    "mean_radius": ("root radius", "root radii", "mean radius"),
    "convex_hull_volume": ("hull volume",),
    "root_density": ("root length density",),
}
_BY_LENGTH = sorted(
    [*LABELS.items(), *((n, w) for n, words in SYNONYMS.items() for w in words)], key=lambda kv: -len(kv[1])
)
_PLANT = re.compile(r"\Aplant_(\d+)\.")
#: any ``[[...]]`` on one line; group 1: the name inside
ANY_REF = re.compile(r"\[\[([^\[\]\n]*)\]\]")
_LEVEL_TAIL = re.compile(r"\s*\([^()]*\)\s*\Z")


def base_name(name: str) -> tuple:
    """Return (plant k or None, field name) of a reference name: ``plant_2.depth`` -> (2, "depth")."""
    m = _PLANT.match(name)
    return (int(m.group(1)), name[m.end() :]) if m else (None, name)


def forms(name: str, level: str | None = None, after: str | None = None, plain: bool = True) -> list:
    """The ways an Evidence line may cite ``name`` (with its level, if it has one);
    ``after``: the field the part before cited (``plant k [[plant_k.f]]`` goes on with f);
    ``plain``: a plant's field may be named without "of plant k", as the corpus's value
    answers do (``hierarchical depth [[plant_2.depth]]``; grounded decoding does not)."""
    plant, base = base_name(name)
    label = LABELS.get(base)
    tail = f"[[{name}]]" + (f" ({level})" if level else "")
    if label is None:
        return []
    if plant is None:
        return [f"{label} {tail}"]
    own = [f"{label} of plant {plant} {tail}"] + ([f"{label} {tail}"] if plain else [])
    return [*own, f"plant {plant} {tail}"] if after == base else own


def named_before(text: str) -> str | None:
    """The field whose label (or one of its ``SYNONYMS``) ``text`` ends with, then a space
    or " of plant k ", else None."""
    t = re.sub(r" of plant \d+ \Z", " ", text)
    if not t.endswith(" "):
        return None
    t = t[:-1]
    for name, label in _BY_LENGTH:
        if t.endswith(label) and (len(t) == len(label) or not t[-len(label) - 1].isalnum()):
            return name
    return None


_SEPARATOR = re.compile(r", |(?<=\]\]) and |(?<=\)) and ")


def evidence_segments(line: str) -> list:
    """The citations of an Evidence line's text (after "Evidence:"), split at ", " and at
    " and " after a citation (a label may hold "and": ``fourth-order roots and higher``)."""
    return [s for s in (p.strip() for p in _SEPARATOR.split(line.strip().rstrip("."))) if s]


def mismatched(answer: str, known) -> bool:
    """Does ``answer`` cite a field after a label that is not the field's own, or write an
    Evidence line whose parts are not each one citation after its label?

    ``known`` holds the names the item defines (a reference to any other name is not this
    check's to judge: it is an ``unknown_reference``)."""
    for m in ANY_REF.finditer(answer):
        said = named_before(answer[: m.start()])
        if said is not None and said != base_name(m.group(1))[1]:
            return True
    ev = re.match(r"\s*evidence\s*:([^\n]*)", answer, re.IGNORECASE)
    if not ev:
        return False
    prev = None
    for seg in evidence_segments(ev.group(1)):
        names = [m.group(1) for m in ANY_REF.finditer(seg)]
        if len(names) != 1:
            return True  # prose, or two citations in one part
        base = base_name(names[0])[1]
        if names[0] in known:
            bare = _LEVEL_TAIL.sub("", seg[4:] if seg.startswith("and ") else seg)
            if bare not in forms(names[0], after=prev):
                return True
        prev = base
    return False
