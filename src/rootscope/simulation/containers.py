"""Containers that phenotyping grows plants in: pots, columns, rhizotrons (CPlantBox SDFs).

A container is a scenario beside the growth condition: the condition changes the root
parameters, the container the growth domain. CPlantBox confines growth with a signed
distance function (negative inside): a root tip that would leave the domain is turned
back in (``Organ::getIncrement`` retries the random deflection, then follows the wall),
so roots reach the floor and the walls, turn, and run along them, as in a real pot.

Facts about CPlantBox 2.1.1 relied on (checked in the venv, ``import plantbox``):

- ``SDF_PlantContainer(r_top, r_bottom, height, square)``: a (truncated) cylinder, or a
  square box of half-widths ``r`` when ``square``, from z = 0 down to z = -height.
- ``SDF_PlantBox(x, y, depth)``: a box centred on the z axis, x by y wide, from z = 0
  down to -depth (a rhizotron is thin in x).
- The seed sits at ``seedPos`` (z = -3 cm in most files), inside every container here.

``open`` is the species' own large box (``Species.box``): the growth of the benchmark's
first 600 plants, where almost no root reaches a wall.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import RootscopeError
from .engine import require_plantbox


@dataclass(frozen=True)
class Container:
    """A growth domain: ``kind`` ``open`` (the species' box), ``pot``, ``column`` or
    ``rhizotron``, with its dimensions in cm."""

    key: str
    kind: str
    summary: str
    top_radius: float = 0.0  # pot / column: radius at the top (half-width if square)
    bottom_radius: float = 0.0
    width: float = 0.0  # rhizotron: width (y) and thickness (x)
    thickness: float = 0.0
    depth: float = 0.0

    def to_dict(self) -> dict:
        return {
            "key": self.key,
            "kind": self.kind,
            "summary": self.summary,
            "top_radius": self.top_radius,
            "bottom_radius": self.bottom_radius,
            "width": self.width,
            "thickness": self.thickness,
            "depth": self.depth,
        }

    def sdf(self, box: tuple = (60.0, 60.0, 120.0)):
        """Return the CPlantBox signed distance function of the container (``box`` = the
        species' (x, y, depth) for ``open``). Keep it alive as long as the plant."""
        pb = require_plantbox()
        if self.kind == "open":
            return pb.SDF_PlantBox(float(box[0]), float(box[1]), float(box[2]))
        if self.kind in ("pot", "column"):
            return pb.SDF_PlantContainer(float(self.top_radius), float(self.bottom_radius), float(self.depth), False)
        if self.kind == "rhizotron":
            return pb.SDF_PlantBox(float(self.thickness), float(self.width), float(self.depth))
        raise RootscopeError(f"unknown container kind {self.kind!r}")


OPEN = Container("none", "open", "no container: the species' own large box (roots rarely reach a wall)")
POT = Container(
    "pot",
    "pot",
    "tapered round pot, 14 cm across at the top, 11 cm at the floor, 12 cm deep (about 1.5 L)",
    top_radius=7.0,
    bottom_radius=5.5,
    depth=12.0,
)
COLUMN = Container(
    "column",
    "column",
    "narrow soil column, 5 cm across and 25 cm deep (the tube of a column scanner)",
    top_radius=2.5,
    bottom_radius=2.5,
    depth=25.0,
)
RHIZOTRON = Container(
    "rhizotron",
    "rhizotron",
    "flat rhizotron, 1.5 cm thick, 20 cm wide, 25 cm deep (roots run along the glass)",
    width=20.0,
    thickness=1.5,
    depth=25.0,
)

CONTAINERS: dict = {c.key: c for c in [OPEN, POT, COLUMN, RHIZOTRON]}


def container_names() -> list:
    return list(CONTAINERS)


def get_container(key) -> Container:
    if isinstance(key, Container):
        return key
    k = str(key or "none").strip().lower().replace("-", "_").replace(" ", "_")
    if k in ("", "open"):
        k = "none"
    if k in CONTAINERS:
        return CONTAINERS[k]
    raise RootscopeError(f"unknown container {key!r}; valid containers: {', '.join(CONTAINERS)}")
