"""RSML 1.0 (Root System Markup Language) writer and a reader for several dialects.

Writer: one ``<plant>``, laterals nested inside their parent ``<root>``, a ``diameter``
function per root (2 x radius at each polyline point) and a ``parent-node`` property per
lateral (the index of its branching node in the parent's polyline), so ``read_rsml``
restores the tree exactly. The tree's ``up`` vector is written as ``<up>x y z</up>`` in
the metadata (RSML has no field for it, and traits such as max_depth depend on it).
``<resolution>`` is 1: in RSML it is the number of coordinate units per ``<unit>`` (pixels
per inch for a scanned image), and our coordinates are already in ``<unit>``; the
scanner resolution a skeleton was made with goes into ``<scanner-resolution>`` instead
(``rootscope skeleton`` writes it as extra metadata).

Reader: accepts SmartRoot (2D ``<point x y>``, samples as text), RootSystemTracker
(``<Point coord_x coord_y coord_t ...>`` with per-point ``diameter``), CPlantBox (3D,
``radius`` or ``diameter`` as function or property, unknown functions ignored) and our
own files. Laterals may be nested in their parent or be top-level roots naming their
parent's id in a ``parent`` / ``parent-id`` property or attribute.

Conventions of the returned RootTree:

- A lateral's ``points[0]`` is its branching node on the parent. The node is the
  ``parent-node`` index when the file gives a valid one (``parent-node``, ``parent_node``,
  ``parentNode``, as property or attribute), else the point of the parent's polyline
  nearest to the lateral's first point: on a segment, not merely the nearest stored
  point (a 30 cm primary drawn with 2 points would otherwise send a lateral from its
  middle to one of its ends); when it falls between two stored points it is inserted
  into the parent's polyline as a new node, radius interpolated, which changes neither
  the parent's length nor its shape. When the lateral's first point is farther than
  ``ATTACH_TOLERANCE`` from that node (CPlantBox and SmartRoot store laterals without it),
  the node is prepended, with the lateral's first radius, so the lateral's length includes
  the segment from the parent's axis.
- Every coordinate and radius must be a finite number, and parent ids must not form a
  cycle (a root that is its own ancestor): either is an error naming the root.
- ``order`` is the nesting depth, 1 for roots directly under the plant.
- ids are 0..n-1 with parents first: the file's own ids when they are exactly such a
  numbering (as our writer produces), else document order. ``label`` keeps the RSML id.
- Radii come from a ``radius``/``diameter`` function, else per-point attributes, else a
  per-root property; 0 when the file has none.
- 2D files (no z anywhere) get z = 0 and ``up = (0, -1, 0)``, since image y grows
  downwards; 3D files get ``up = (0, 0, 1)``; the ``up`` argument overrides both.
- ``units`` is the metadata ``<unit>`` when it is mm, cm or m and ``<resolution>`` is 1
  or absent. Otherwise the coordinates are pixels (or a unit we do not know) and units
  is "unknown"; ``metadata["rsml_unit"]`` and ``metadata["rsml_resolution"]`` keep the
  file's values for a caller that wants to convert.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..errors import RootscopeError
from ..types import Root, RootTree
from ..units import Units, unit_word
from .writers import atomic_write

ATTACH_TOLERANCE = 1e-9

_RADIUS_NAMES = ("radius", "radii")
_DIAMETER_NAMES = ("diameter", "diameters", "diam", "rootdiameter")
_PARENT_NODE_NAMES = ("parentnode",)
_PARENT_ID_NAMES = ("parent", "parentid", "parentroot", "parentrootid")
_XML_NAME = re.compile(r"^[A-Za-z_][\w.\-]*$")


# --------------------------------------------------------------------------- writer


def _num(x) -> str:
    """Return the shortest text that reads back as exactly the same float."""
    return repr(float(x))


def _add_metadata(parent: ET.Element, data: dict) -> None:
    for key, value in data.items():
        key = str(key)
        if not _XML_NAME.match(key) or key.lower().startswith("xml"):
            raise ValueError(f"extra_metadata key {key!r} is not a valid XML element name")
        el = ET.SubElement(parent, key)
        if isinstance(value, dict):
            _add_metadata(el, value)
        elif isinstance(value, (list, tuple, np.ndarray)):
            el.text = " ".join(str(v) for v in np.asarray(value).ravel().tolist())
        else:
            el.text = "" if value is None else str(value)


def _attr(text: str) -> str:
    """Return ``text`` escaped for a double-quoted XML attribute, as ElementTree does."""
    for raw, entity in (("&", "&amp;"), ("<", "&lt;"), (">", "&gt;"), ('"', "&quot;")):
        text = text.replace(raw, entity)
    return text.replace("\r", "&#13;").replace("\n", "&#10;").replace("\t", "&#09;")


def _elements(pad: str, open_tag: str, children: list, out: list) -> None:
    """Append an element whose children are one line each, or its empty form."""
    if not children:
        out.append(f"{pad}{open_tag} />")
        return
    name = open_tag[1:].split(" ", 1)[0]
    out.append(f"{pad}{open_tag}>")
    out.extend(f"{pad}  {c}" for c in children)
    out.append(f"{pad}</{name}>")


def _root_lines(r: Root, kids: dict, ids: set, depth: int, out: list) -> None:
    """Append the lines of ``<root>`` ``r`` and its laterals at ``depth`` (2 spaces a level).

    Written as text rather than one ElementTree element per point: a scan's 9,000 points
    and samples took ElementTree 0.04-0.07 s to build and serialize, this 0.013 s; the
    bytes are the same as ``ET.indent`` + ``ET.tostring`` gave (``test_io_rsml``)."""
    pad = "  " * depth
    out.append(f'{pad}<root id="{r.id}" label="{_attr(r.label or f"root_{r.id}")}">')
    if r.parent in ids:
        out.append(f'{pad}  <properties>\n{pad}    <parent-node value="{int(r.parent_node)}" />\n{pad}  </properties>')
    points = np.asarray(r.points, dtype=float).reshape(-1, 3).tolist()
    radii = np.asarray(r.radii, dtype=float).ravel().tolist()
    out.append(f"{pad}  <geometry>")
    _elements(f"{pad}    ", "<polyline", [f'<point x="{x!r}" y="{y!r}" z="{z!r}" />' for x, y, z in points], out)
    out.append(f"{pad}  </geometry>\n{pad}  <functions>")
    samples = [f'<sample value="{2.0 * rad!r}" />' for rad in radii]
    _elements(f"{pad}    ", '<function name="diameter" domain="polyline"', samples, out)
    out.append(f"{pad}  </functions>")
    for child in sorted(kids.get(r.id, []), key=lambda c: c.id):
        _root_lines(child, kids, ids, depth + 1, out)
    out.append(f"{pad}</root>")


def write_rsml(
    tree: RootTree, path, *, plant_label: str = "plant", software: str = "rootscope", extra_metadata: dict | None = None
) -> Path:
    """Return ``path`` after writing ``tree`` as an RSML 1.0 file (one plant, nested roots)."""
    units = tree.units or "unknown"
    meta = ET.Element("metadata")
    ET.SubElement(meta, "version").text = "1"
    ET.SubElement(meta, "unit").text = units
    ET.SubElement(meta, "resolution").text = "1"
    ET.SubElement(meta, "last-modified").text = datetime.now(timezone.utc).isoformat(timespec="seconds")
    ET.SubElement(meta, "software").text = software
    ET.SubElement(meta, "up").text = " ".join(_num(v) for v in np.asarray(tree.up, dtype=float))
    if extra_metadata:
        _add_metadata(meta, extra_metadata)
    defs = ET.SubElement(meta, "property-definitions")
    for label, typ, unit in (("diameter", "float", units), ("parent-node", "integer", "none")):
        d = ET.SubElement(defs, "property-definition")
        ET.SubElement(d, "label").text = label
        ET.SubElement(d, "type").text = typ
        ET.SubElement(d, "unit").text = unit
    ET.indent(meta, space="  ", level=1)
    meta.tail = None

    ids = {r.id for r in tree.roots}
    kids: dict = {}
    for r in tree.roots:
        kids.setdefault(r.parent if r.parent in ids else None, []).append(r)
    head = "  " + ET.tostring(meta, encoding="unicode")
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", "<rsml>", head, "  <scene>"]
    roots = sorted(kids.get(None, []), key=lambda c: c.id)
    plant = f'    <plant id="1" label="{_attr(plant_label)}"'
    if not roots:
        lines.append(plant + " />")
    else:
        lines.append(plant + ">")
        for r in roots:
            _root_lines(r, kids, ids, 3, lines)
        lines.append("    </plant>")
    lines += ["  </scene>", "</rsml>", ""]
    data = "\n".join(lines).encode("utf-8")
    return atomic_write(path, lambda f: f.write(data), mode="wb")


# --------------------------------------------------------------------------- reader


def _local(tag) -> str:
    """Return the tag without namespace, lower-cased (dialects differ in capitalisation)."""
    return tag.rsplit("}", 1)[-1].lower() if isinstance(tag, str) else ""


def _key(name: str) -> str:
    return re.sub(r"[-_\s]", "", _local(name))


def _kids(el: ET.Element, name: str) -> list:
    return [c for c in el if _local(c.tag) == name]


@dataclass
class _Raw:
    el: ET.Element
    rsml_id: str
    pts: np.ndarray  # (M, 3) as stored in the file
    per_point_radius: np.ndarray | None
    props: dict  # normalised property/attribute name -> text
    parent: int | None  # index into the raw list
    doc_index: int
    children: list = field(default_factory=list)


def _float(text, what: str, path, finite: bool = True) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise RootscopeError(f"{what}: {text!r} is not a number", path) from None
    if finite and not math.isfinite(value):
        raise RootscopeError(f"{what}: {str(text).strip()!r} is not a finite number", path)
    return value


def _resample(values: np.ndarray, m: int) -> np.ndarray:
    if len(values) == m:
        return values
    if len(values) == 1:
        return np.full(m, values[0])
    # sample count differs from the point count: spread the samples along the polyline
    return np.interp(np.linspace(0.0, 1.0, m), np.linspace(0.0, 1.0, len(values)), values)


def _parse_root(el: ET.Element, parent: int | None, raws: list, path, flags: dict) -> None:
    attrs = {_key(k): v for k, v in el.attrib.items()}
    rsml_id = attrs.get("id", "")
    what = f"root {rsml_id!r}" if rsml_id else "a root"
    props = dict(attrs)
    for pe in _kids(el, "properties"):
        for p in pe:
            value = p.attrib.get("value", p.text)
            if value is not None:
                props[_key(p.tag)] = value.strip()

    coords: list[tuple[float, float, float]] = []
    point_attrs: list[dict] = []
    for geo in _kids(el, "geometry"):
        for poly in _kids(geo, "polyline")[:1]:
            for pt in poly:
                if _local(pt.tag) != "point":
                    continue
                a = {_key(k): v for k, v in pt.attrib.items()}
                x = a.get("x", a.get("coordx"))
                y = a.get("y", a.get("coordy"))
                z = a.get("z", a.get("coordz"))
                if x is None or y is None:
                    raise RootscopeError(f"{what}: a polyline point has no x/y coordinates", path)
                if z is not None:
                    flags["has_z"] = True
                coords.append(
                    (_float(x, what, path), _float(y, what, path), 0.0 if z is None else _float(z, what, path))
                )
                point_attrs.append(a)
        break
    pts = np.asarray(coords, dtype=np.float64).reshape(-1, 3)

    functions: dict[str, np.ndarray] = {}
    fn_els = [f for fs in _kids(el, "functions") for f in fs if _local(f.tag) == "function"]
    fn_els += _kids(el, "function")  # some writers put functions straight under <root>
    for f in fn_els:
        name = _key(f.attrib.get("name", ""))
        samples = []
        for s in f:
            if _local(s.tag) == "sample":
                # an unknown function may hold NaN; a radius or diameter is checked when used
                samples.append(_float(s.attrib.get("value", s.text), f"{what}, function {name}", path, False))
        if samples:
            functions.setdefault(name, np.asarray(samples))

    radius = None
    m = len(pts)
    if m:
        for names, scale in ((_RADIUS_NAMES, 1.0), (_DIAMETER_NAMES, 0.5)):
            for n in names:
                if radius is None and n in functions:
                    if not np.isfinite(functions[n]).all():
                        raise RootscopeError(f"{what}, function {n}: a sample is not a finite number", path)
                    radius = scale * _resample(functions[n], m)
        for names, scale in ((_RADIUS_NAMES, 1.0), (_DIAMETER_NAMES, 0.5)):
            for n in names:
                if radius is None and all(n in a for a in point_attrs):
                    radius = scale * np.array([_float(a[n], what, path) for a in point_attrs])
        for names, scale in ((_RADIUS_NAMES, 1.0), (_DIAMETER_NAMES, 0.5)):
            for n in names:
                if radius is None and n in props:
                    radius = np.full(m, scale * _float(props[n], f"{what}, {n}", path))

    me = len(raws)
    raws.append(_Raw(el, rsml_id, pts, radius, props, parent, me))
    if parent is not None:
        raws[parent].children.append(me)
    for child in _kids(el, "root"):
        _parse_root(child, me, raws, path, flags)


def _attach_by_reference(raws: list, path) -> None:
    """Give top-level roots that name their parent's id (flat files) that parent."""
    by_id = {r.rsml_id: i for i, r in enumerate(raws) if r.rsml_id}
    for i, r in enumerate(raws):
        if r.parent is not None:
            continue
        ref = next((r.props[n] for n in _PARENT_ID_NAMES if n in r.props), None)
        p = by_id.get(ref) if ref not in (None, "", "-1") else None
        if p is None:
            continue
        if p == i:
            raise RootscopeError(f"root {r.rsml_id!r} names itself as its parent", path)
        chain = [r.rsml_id]
        a = p  # a reference that would close a loop is an error, not a guess
        while a is not None and a != i:
            chain.append(raws[a].rsml_id)
            a = raws[a].parent
        if a is not None:
            cycle = " -> ".join(repr(c) for c in chain + [r.rsml_id])
            raise RootscopeError(f"the parent ids form a cycle ({cycle}): no root of it starts at the plant", path)
        r.parent = p
        raws[p].children.append(i)
    for r in raws:
        r.children.sort()


def _numbering(raws: list, order: list) -> dict:
    """Map raw index -> root id: the file's ids when they number 0..n-1 parents first."""
    try:
        ids = {i: int(raws[i].rsml_id) for i in order}
    except ValueError:
        ids = None
    if (
        ids is not None
        and sorted(ids.values()) == list(range(len(order)))
        and all(raws[i].parent is None or ids[raws[i].parent] < ids[i] for i in order)
    ):
        return ids
    return {i: k for k, i in enumerate(order)}


def _build_tree(plant: ET.Element, meta: dict, path, up) -> RootTree:
    raws: list = []
    flags = {"has_z": False}
    for el in _kids(plant, "root"):
        _parse_root(el, None, raws, path, flags)
    _attach_by_reference(raws, path)

    order = []  # parents first, children in document order
    stack = [i for i, r in reversed(list(enumerate(raws))) if r.parent is None]
    while stack:
        i = stack.pop()
        if not len(raws[i].pts):
            continue  # a root without points carries no geometry; its laterals go with it
        order.append(i)
        stack.extend(reversed(raws[i].children))
    skipped = len(raws) - len(order)
    ids = _numbering(raws, order)

    # per raw root, mutable while its laterals attach: points, radii, the current index of
    # each stored point (a node inserted for a lateral shifts the later ones), order
    geo: dict = {}
    attached: dict = {}  # raw index -> [(lateral raw index)], to shift their nodes on an insert
    node_of: dict = {}
    for i in order:
        r = raws[i]
        pts = r.pts
        rad = r.per_point_radius if r.per_point_radius is not None else np.zeros(len(pts))
        node, depth, shift = -1, 1, 0
        if r.parent is not None:
            pg = geo[r.parent]
            depth = pg["depth"] + 1
            stated: int | None = None
            for n in _PARENT_NODE_NAMES:
                if n in r.props:
                    try:
                        k = int(round(float(r.props[n])))
                    except ValueError:
                        continue
                    # the file's index counts the parent's stored points, not a node added since
                    if 0 <= k < len(raws[r.parent].pts):
                        stated = pg["index"][k]
            node = stated if stated is not None else _attach_node(r.parent, pts[0], geo, attached, node_of)
            anchor = geo[r.parent]["pts"][node]
            if float(np.linalg.norm(pts[0] - anchor)) > ATTACH_TOLERANCE:
                pts = np.vstack([anchor, pts])
                rad = np.concatenate([rad[:1], rad])
                shift = 1
            attached.setdefault(r.parent, []).append(i)
        node_of[i] = node
        geo[i] = {"pts": pts, "rad": rad, "index": list(range(shift, shift + len(r.pts))), "depth": depth}
    roots = [
        Root(
            id=ids[i],
            points=geo[i]["pts"],
            radii=geo[i]["rad"],
            parent=-1 if raws[i].parent is None else ids[raws[i].parent],
            parent_node=node_of[i],
            order=geo[i]["depth"],
            label=raws[i].rsml_id,
        )
        for i in order
    ]
    roots.sort(key=lambda root: root.id)

    unit_text = (meta.get("unit") or "").strip()
    res_text = (meta.get("resolution") or "").strip()
    try:
        resolution = float(res_text) if res_text else None
    except ValueError:
        resolution = None
    unit = unit_word(unit_text)
    units = unit if unit and (resolution is None or resolution == 1.0) else Units.UNKNOWN

    if up is None:
        up = _parse_up(meta.get("up"))
    if up is None:
        up = (0.0, 0.0, 1.0) if flags["has_z"] else (0.0, -1.0, 0.0)
    metadata = {
        "rsml": meta,
        "rsml_unit": unit_text,
        "rsml_resolution": resolution,
        "plant_id": plant.attrib.get("id", plant.attrib.get("ID", "")),
        "plant_label": plant.attrib.get("label", ""),
        "dimensions": 3 if flags["has_z"] else 2,
    }
    if skipped:
        metadata["rsml_roots_without_points"] = skipped
    return RootTree(roots=roots, units=units, up=np.asarray(up, dtype=float), source=str(path), metadata=metadata)


def _attach_node(parent: int, start: np.ndarray, geo: dict, attached: dict, node_of: dict) -> int:
    """Return the index of the parent's polyline point where a lateral starting at ``start``
    branches: the nearest point *on the polyline* (not merely the nearest vertex). When it
    falls inside a segment it is inserted there as a new node (radius interpolated), and the
    parent's later nodes, and the laterals already attached to them, shift by one."""
    g = geo[parent]
    ppts, prad = g["pts"], g["rad"]
    if len(ppts) < 2:
        return 0
    a, b = ppts[:-1], ppts[1:]
    ab = b - a
    den = (ab * ab).sum(1)
    t = np.clip(((start - a) * ab).sum(1) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    t[den == 0] = 0.0
    q = a + t[:, None] * ab
    s = int(np.argmin(((q - start) ** 2).sum(1)))
    p = q[s]
    if float(np.linalg.norm(p - ppts[s])) <= ATTACH_TOLERANCE:
        return s
    if float(np.linalg.norm(p - ppts[s + 1])) <= ATTACH_TOLERANCE:
        return s + 1
    k = s + 1  # the new node's index
    g["pts"] = np.insert(ppts, k, p, axis=0)
    g["rad"] = np.insert(prad, k, prad[s] + t[s] * (prad[s + 1] - prad[s]))
    g["index"] = [j + 1 if j >= k else j for j in g["index"]]
    for lat in attached.get(parent, []):
        if node_of[lat] >= k:
            node_of[lat] += 1
    return k


def _parse_up(text) -> tuple | None:
    if not text:
        return None
    try:
        v = [float(t) for t in text.split()]
    except ValueError:
        return None
    return tuple(v) if len(v) == 3 and np.linalg.norm(v) > 0 else None


def _load(path):
    path = Path(path)
    if not path.exists():
        raise RootscopeError("file does not exist", path)
    if path.is_dir():
        raise RootscopeError("is a directory, not an RSML file", path)
    if not path.is_file():  # a FIFO or a device: parsing it could wait forever
        raise RootscopeError("is not a regular file", path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise RootscopeError(f"malformed XML ({e})", path) from None
    except PermissionError:
        raise RootscopeError("permission denied: cannot read file", path) from None
    except OSError as e:
        raise RootscopeError(f"cannot read file: {e.strerror or e}", path) from None
    if _local(root.tag) != "rsml":
        raise RootscopeError(f"not an RSML file (top element is <{_local(root.tag)}>, not <rsml>)", path)
    meta = {}
    for m in _kids(root, "metadata"):
        for c in m:
            if len(c) == 0:
                meta[_local(c.tag)] = (c.text or "").strip()
    plants = [p for sc in _kids(root, "scene") for p in _kids(sc, "plant")]
    if not plants:
        raise RootscopeError("RSML file has no <plant> in its <scene>", path)
    return path, meta, plants


def read_rsml_plants(path, up=None) -> list:
    """Return one RootTree per ``<plant>`` of the RSML file (see the module notes)."""
    path, meta, plants = _load(path)
    trees = [_build_tree(p, meta, path, up) for p in plants]
    if not any(len(t) for t in trees):
        raise RootscopeError("RSML file has no roots with points", path)
    for k, t in enumerate(trees):
        t.metadata["plant_index"] = k
        t.metadata["plant_count"] = len(trees)
    return trees


def read_rsml(path, up=None) -> RootTree:
    """Return the RootTree of the first ``<plant>`` in the RSML file (see the module notes)."""
    path, meta, plants = _load(path)
    tree = _build_tree(plants[0], meta, path, up)
    if not len(tree):
        label = plants[0].attrib.get("label") or plants[0].attrib.get("id") or "1"
        raise RootscopeError(f"RSML plant {label!r} has no roots with points", path)
    tree.metadata["plant_index"] = 0
    tree.metadata["plant_count"] = len(plants)
    return tree
