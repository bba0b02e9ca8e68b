"""Which files a command works on: folders expanded into their scans, one output name per scan.

``rootscope skeleton``, ``traits`` and ``batch`` share these, so a folder means the same
files to each of them and two scans never write over each other's outputs.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

from .dataset import read_manifest
from .errors import RootscopeError, shown
from .io import SUPPORTED_EXTENSIONS

#: rootscope's own tables, never taken for point clouds when a folder is given
_OWN_OUTPUTS = (".skeleton.ply", ".roots.csv")


def _is_own_table(path: Path) -> bool:
    """True for a CSV/TXT that rootscope wrote as a table (traits or roots), not a cloud."""
    if path.suffix.lower() not in (".csv", ".txt"):
        return False
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            head = f.readline()
    except OSError:
        return False
    return "root_count" in head or "root_id" in head


def expand_inputs(items, rsml: bool = False) -> list:
    """Return the files to process: each item as given, a folder replaced by its files.

    A folder made by ``rootscope simulate`` gives the scans of its manifest; any other
    folder the point clouds in it and below (``rsml``: .rsml files too), sorted, without
    rootscope's own tables and hidden files. A folder with none is an error.
    """
    out: list = []
    for item in items:
        d = Path(item)
        if not d.is_dir():
            out.append(str(item))
            continue
        if (d / "manifest.csv").is_file():
            try:
                found = [d / r["scan"] for r in read_manifest(d)]
            except (RootscopeError, KeyError, ValueError):
                found = []
            if found:
                out += [str(f) for f in found]
                continue
        exts = set(SUPPORTED_EXTENSIONS) | ({".rsml"} if rsml else set())
        found = sorted(
            f
            for f in d.rglob("*")
            if f.suffix.lower() in exts
            and f.is_file()
            and not any(part.startswith(".") for part in f.relative_to(d).parts)
            and not f.name.endswith(_OWN_OUTPUTS)
            and not _is_own_table(f)
        )
        if not found:
            what = "point cloud or RSML" if rsml else "point cloud"
            raise RootscopeError(f"no {what} files in this folder (supported: {', '.join(sorted(exts))})", d)
        out += [str(f) for f in found]
    return out


def output_stems(scans: list) -> tuple:
    """Return (one output stem per scan, notes): the file's stem, and where stems collide
    (``a/scan.ply b/scan.ply``) the stem prefixed with the folder names that tell them
    apart (``a_scan``, ``b_scan``), so no scan's outputs overwrite another's."""
    stems = [Path(p).stem for p in scans]
    counts = Counter(stems)
    names = list(stems)
    notes = []
    for stem, n in counts.items():
        if n < 2:
            continue
        group = [i for i, s in enumerate(stems) if s == stem]
        parents = [Path(os.path.abspath(scans[i])).parent.parts for i in group]
        for depth in range(1, max(len(p) for p in parents) + 1):
            cand = ["_".join([*p[-depth:], stem]) for p in parents]
            if len(set(cand)) == len(cand):
                break
        for i, c in zip(group, cand, strict=True):
            names[i] = c
        shown_names = ", ".join(f"{shown(names[i])}.*" for i in group[:4]) + (", ..." if len(group) > 4 else "")
        notes.append(
            f"{n} scans are named {shown(stem)!r}: their outputs are named after their folders ({shown_names})"
        )
    taken: Counter = Counter()
    for i, name in enumerate(names):  # the same file twice, or a prefix that meets a stem
        taken[name] += 1
        if taken[name] > 1:
            names[i] = f"{name}_{taken[name]}"
    return names, notes


def dedupe(items: list, path=lambda item: item, key=os.path.realpath) -> tuple:
    """Return (``items`` without repeats of the same file, the notes saying so): the first
    of each is kept; ``path`` gives an item's file, ``key`` what makes two files the same."""
    seen: set = set()
    out, notes = [], []
    for item in items:
        k = key(path(item))
        if k in seen:
            notes.append(f"{shown(path(item))} is given more than once; it is processed once")
            continue
        seen.add(k)
        out.append(item)
    return out, notes
