"""CPlantBox behind a small interface: grow one plant, return it as a RootTree.

CPlantBox (PyPI ``cplantbox``, module ``plantbox``) is GPL-3 and optional: it is
imported here only, lazily, and a missing install raises a RootscopeError that says
``pip install rootscope[sim]``.

Facts about CPlantBox 2.1 this module relies on (checked by introspection):

- ``Plant.setSeed`` must be called before ``Plant.initialize`` for a reproducible run.
- The growth domain is a signed distance function (``SDF_PlantBox``); CPlantBox keeps a
  raw pointer, so the Python object must outlive the plant (we keep it on the result).
- Roots grow downwards, towards -z; the seed sits at ``seedPos`` (z = -3 cm in most
  files, a few at 0 or -1), so ``RootTree.up = (0, 0, 1)``. Units are cm.
- ``getParameter("order")`` is 0 for roots that start at the seed (tap, seminal, basal,
  shoot-borne) and +1 per branching level; ``subType`` is a parameter-set id, not the
  order. rootscope's ``Root.order`` is that value + 1.
- A lateral's node list already starts at its branching node on the parent
  (``getNodeIds()[0] == parent.getNodeIds()[parentNI]``), so CPlantBox's lengths count
  the segment from the parent's axis. We check this and prepend the node if a version
  ever stops doing it.
- Radius is one value per organ, ``getParameter("a")``.
- The library writes warnings to the C-level stdout (e.g. "unknown organ type name
  reference" for several files); we silence fd 1 during CPlantBox calls, because library
  code never prints.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import RootscopeError
from ..types import Root, RootTree

ROOT_ORGAN = 2  # CPlantBox organ type number of roots (pb.root)


def require_plantbox():
    """Return the ``plantbox`` module or raise a RootscopeError saying how to install it."""
    try:  # GPL-3 and optional (the [sim] extra): imported only when a plant grows
        import plantbox
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise RootscopeError(
            "root system simulation needs CPlantBox, which is not installed "
            f"({e}); install it with `pip install rootscope[sim]` (GPL-3 licensed)"
        ) from e
    return plantbox


def parameter_dir() -> str:
    """Folder of CPlantBox's root-system parameter files."""
    pb = require_plantbox()
    return os.path.join(pb.data_path(), "structural", "rootsystem")


@contextlib.contextmanager
def quiet_stdout():
    """Silence the C-level stdout (file descriptor 1) for the duration of the block."""
    try:
        sys.stdout.flush()
    except (OSError, ValueError, AttributeError):  # closed or replaced stdout
        pass
    try:
        saved = os.dup(1)
    except OSError:  # no fd 1 at all
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


@dataclass
class GrownPlant:
    """A simulated plant: the root tree plus what is needed to keep CPlantBox alive."""

    tree: RootTree
    n_organs: int
    sim_days: float
    parameter_file: str
    extra: dict = field(default_factory=dict)
    _keep: tuple = ()  # the Plant and its SDF: CPlantBox holds raw pointers to the SDF


def _nodes(organ) -> np.ndarray:
    return np.array([[v.x, v.y, v.z] for v in organ.getNodes()], dtype=np.float64).reshape(-1, 3)


def tree_from_plant(plant, units: str = "cm", source: str | None = None) -> RootTree:
    """Build a RootTree from a simulated CPlantBox plant's root organs.

    Each organ is one Root: its nodes (cm), its radius ``a`` at every node, parent and
    branching node index from ``getParent()``/``parentNI``, order from ``order`` + 1.
    Roots are listed parents first; organs with fewer than two nodes (laterals created
    but not yet grown) are kept out, and with them nothing is lost, since they carry no
    children. Root ids are CPlantBox organ ids.
    """
    organs = list(plant.getOrgans(ROOT_ORGAN))
    by_id = {o.getId(): o for o in organs}
    # parents first: sort by (depth in the hierarchy, id)
    depth_of: dict = {}

    def depth(o) -> int:
        oid = o.getId()
        if oid in depth_of:
            return depth_of[oid]
        par = o.getParent()
        d = 0 if (par is None or par.organType() != ROOT_ORGAN or par.getId() not in by_id) else depth(par) + 1
        depth_of[oid] = d
        return d

    organs.sort(key=lambda o: (depth(o), o.getId()))
    roots: list = []
    pts_of: dict = {}
    kept: set = set()
    for o in organs:
        pts = _nodes(o)
        oid = o.getId()
        par = o.getParent()
        is_lateral = par is not None and par.organType() == ROOT_ORGAN and par.getId() in by_id
        parent_id, pnode = -1, -1
        if is_lateral:
            if par.getId() not in kept:
                continue  # parent has no polyline: nothing can hang on it
            parent_id = par.getId()
            pp = pts_of[parent_id]
            pnode = int(min(max(int(o.parentNI), 0), len(pp) - 1))
            if len(pts) == 0 or np.linalg.norm(pts[0] - pp[pnode]) > 1e-9:
                pts = np.vstack([pp[pnode][None], pts])  # start at the branching node
        if len(pts) < 2:
            continue
        radius = float(o.getParameter("a"))
        order = round(o.getParameter("order")) + 1
        roots.append(
            Root(
                id=oid,
                points=pts,
                radii=np.full(len(pts), radius),
                parent=parent_id,
                parent_node=pnode,
                order=order,
                label=f"subType{round(o.getParameter('subType'))}",
            )
        )
        pts_of[oid] = pts
        kept.add(oid)
    base = None
    seeds = [r for r in roots if r.parent < 0]
    if seeds:
        base = seeds[0].points[0].copy()
    return RootTree(roots=roots, units=units, up=np.array([0.0, 0.0, 1.0]), base=base, source=source)


def grow(
    parameter_file: str,
    days: float,
    seed: int,
    *,
    modify: Callable | None = None,
    box: tuple = (60.0, 60.0, 120.0),
    source: str | None = None,
    container=None,
) -> GrownPlant:
    """Grow one plant from a CPlantBox parameter file for ``days`` days.

    ``parameter_file`` is a path or a file name in CPlantBox's root-system folder.
    ``modify(plant)`` is called after reading the parameters and before initialising
    (that is where species variation and growth conditions change the random
    parameters). ``box`` = (x, y, depth) of the SDF_PlantBox container in cm, top at z=0.
    ``container`` (a ``simulation.containers.Container``) replaces that box with its own
    signed distance function (``container.sdf(box)``): a pot, a column or a rhizotron.
    """
    pb = require_plantbox()
    path = parameter_file if os.path.isabs(parameter_file) else os.path.join(parameter_dir(), parameter_file)
    if not os.path.exists(path):
        raise RootscopeError(f"CPlantBox parameter file not found: {path}")
    plant = pb.Plant()
    with quiet_stdout():
        plant.readParameters(path)
        if modify is not None:
            modify(plant)
        if container is None:
            sdf = pb.SDF_PlantBox(float(box[0]), float(box[1]), float(box[2]))
        else:
            sdf = container.sdf(box)
        plant.setGeometry(sdf)
        plant.setSeed(int(seed) & 0x7FFFFFFF)
        plant.initialize(False)
        plant.simulate(float(days), False)
        tree = tree_from_plant(plant, source=source or os.path.basename(path))
        n_organs = len(plant.getOrgans(ROOT_ORGAN))
    return GrownPlant(
        tree=tree, n_organs=n_organs, sim_days=float(days), parameter_file=os.path.basename(path), _keep=(plant, sdf)
    )
