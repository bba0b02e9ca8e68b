"""Length units: the one place that names them, parses them and converts between them.

A ``Units`` value is a ``str`` ("mm", "cm", "m" or "unknown"), so it compares, hashes,
prints and serialises as its name: traits tables, JSON and RSML carry it as before.
"""

from __future__ import annotations

import enum
import re


class Units(str, enum.Enum):
    """The length unit of a cloud, a tree or a trait ("unknown" when nobody said)."""

    MM = "mm"
    CM = "cm"
    M = "m"
    UNKNOWN = "unknown"

    # a str mix-in: print, format and hash as the plain name, so "mm" and Units.MM are
    # interchangeable as dict keys, in f-strings and in files
    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    def __hash__(self) -> int:
        return hash(self.value)

    def __eq__(self, other: object) -> bool:
        return str.__eq__(self, other)

    @classmethod
    def parse(cls, text: str | None) -> Units:
        """Return the unit a name says ("mm", "millimetres", "Meter" ...); None or "" is
        UNKNOWN; anything else raises ValueError."""
        if text is None or (isinstance(text, str) and not text.strip()):
            return cls.UNKNOWN
        if isinstance(text, Units):
            return text
        key = str(text).strip().lower()
        if key in _WORDS:
            return _WORDS[key]
        raise ValueError(f"unknown length unit {text!r}; valid: mm, cm, m")

    @property
    def known(self) -> bool:
        return self is not Units.UNKNOWN

    @property
    def metres(self) -> float | None:
        """Return one unit in metres (None for UNKNOWN)."""
        return _METRES.get(self)

    def factor(self, to: Units | str, power: int = 1) -> float:
        """Return what a quantity of dimension length**power in this unit is multiplied by to
        be in ``to``; 1 when either unit is unknown."""
        target = Units.parse(to)
        if not (self.known and target.known):
            return 1.0
        return (_METRES[self] / _METRES[target]) ** power


KNOWN = (Units.MM, Units.CM, Units.M)
_METRES = {Units.MM: 1e-3, Units.CM: 1e-2, Units.M: 1.0}
_WORDS = {"unknown": Units.UNKNOWN}
for _u, _names in (
    (Units.MM, ("mm", "millimeter", "millimetre", "millimeters", "millimetres")),
    (Units.CM, ("cm", "centimeter", "centimetre", "centimeters", "centimetres")),
    (Units.M, ("m", "meter", "metre", "meters", "metres")),
):
    for _n in _names:
        _WORDS[_n] = _u

#: a "units mm" / "unit: centimetres" comment in a file header
UNIT_COMMENT = re.compile(
    r"\bunits?\b\s*[:=]?\s*(" + "|".join(sorted(set(_WORDS) - {"unknown"}, key=len, reverse=True)) + r")\b",
    re.IGNORECASE,
)


def unit_word(text: str) -> Units | None:
    """Return the known unit a word names, or None (for "unknown" and anything else)."""
    u = _WORDS.get(str(text).strip().lower())
    return u if u is not None and u.known else None
