"""Writers for every output file, all through ``atomic_open`` so no reader ever sees half a file."""

from __future__ import annotations

import csv
import json
import math
import os
import re
import uuid
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from plyfile import PlyData, PlyElement

from ..errors import RootscopeError, shown
from ..skeleton.traits import Traits, per_root_table
from ..types import PointCloud, Root, RootTree, SkeletonGraph

# --------------------------------------------------------------------------- atomic writes


@contextmanager
def atomic_open(path, mode: str = "w", encoding: str | None = "utf-8", newline: str | None = None):
    """Yield a file object on a temporary file next to ``path``; on success it replaces ``path``.

    The temporary file lives in the same directory so ``os.replace`` is atomic; when the
    body raises, the temporary file is removed and ``path`` is left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError("atomic_open mode must be 'w' or 'wb'")
    path = Path(path)
    if path.is_dir():
        raise RootscopeError("cannot write: is a directory", path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
    binary = mode == "wb"
    try:
        # "x" creates the file with the usual permissions (umask), unlike mkstemp's 0600
        f = open(tmp, "xb") if binary else open(tmp, "x", encoding=encoding, newline=newline)
    except FileNotFoundError:
        raise RootscopeError("cannot write: directory does not exist", path) from None
    except PermissionError:
        raise RootscopeError("cannot write: permission denied", path) from None
    except OSError as e:
        raise RootscopeError(f"cannot write: {e.strerror or e}", path) from None
    try:
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(e, OSError):
            raise RootscopeError(f"cannot write: {e.strerror or e}", path) from None
        raise


def atomic_write(path, write_fn: Callable, mode: str = "w", **open_kwargs) -> Path:
    """Return ``path`` after ``write_fn(file)`` wrote it atomically (see ``atomic_open``)."""
    with atomic_open(path, mode, **open_kwargs) as f:
        write_fn(f)
    return Path(path)


# --------------------------------------------------------------------------- PLY


def write_point_cloud_ply(points, path, units: str = "unknown", binary: bool = True) -> Path:
    """Return ``path`` after writing the points as a PLY ``vertex`` element x, y, z (float64).

    ``points`` is an (N, 3) array or a PointCloud; the unit goes into a ``units`` comment,
    which ``read_point_cloud`` reads back.
    """

    if isinstance(points, PointCloud):
        points = points.points
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    vertex = np.empty(len(pts), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8")])
    vertex["x"], vertex["y"], vertex["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    ply = PlyData(
        [PlyElement.describe(vertex, "vertex")],
        text=not binary,
        byte_order="<",
        comments=[f"units {units}", "written by rootscope"],
    )
    return atomic_write(path, ply.write, mode="wb")


def write_skeleton_ply(graph: SkeletonGraph, path, units: str = "unknown") -> Path:
    """Return ``path`` after writing the skeleton as binary little-endian PLY.

    ``vertex`` holds x, y, z, radius (float64) and ``edge`` holds vertex1, vertex2 (int32);
    comments carry the units, the base node index and the resolution, for ``read_skeleton_ply``.
    """

    nodes = np.asarray(graph.nodes, dtype=np.float64).reshape(-1, 3)
    radii = np.asarray(graph.radii, dtype=np.float64).reshape(-1)
    edges = np.asarray(graph.edges, dtype=np.int64).reshape(-1, 2)
    if len(radii) != len(nodes):
        raise ValueError("SkeletonGraph.radii must have one value per node")
    vertex = np.empty(len(nodes), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("radius", "<f8")])
    vertex["x"], vertex["y"], vertex["z"] = nodes[:, 0], nodes[:, 1], nodes[:, 2]
    vertex["radius"] = radii
    edge = np.empty(len(edges), dtype=[("vertex1", "<i4"), ("vertex2", "<i4")])
    edge["vertex1"], edge["vertex2"] = edges[:, 0], edges[:, 1]
    ply = PlyData(
        [PlyElement.describe(vertex, "vertex"), PlyElement.describe(edge, "edge")],
        text=False,
        byte_order="<",
        comments=[
            f"units {units}",
            f"base {int(graph.base)}",
            f"resolution {float(graph.resolution)!r}",
            "rootscope skeleton",
        ],
    )
    return atomic_write(path, ply.write, mode="wb")


def read_skeleton_ply(path) -> SkeletonGraph:
    """Return the SkeletonGraph stored by ``write_skeleton_ply`` (units are in the comments)."""

    path = Path(path)
    if not path.is_file():
        raise RootscopeError("file does not exist" if not path.exists() else "is not a file", path)
    try:
        with open(path, "rb") as f:
            ply = PlyData.read(f, mmap=False)
        v = ply["vertex"].data
        nodes = np.column_stack([np.asarray(v[c], dtype=np.float64) for c in "xyz"]).reshape(-1, 3)
        names = v.dtype.names
        radii = np.asarray(v["radius"], dtype=np.float64) if "radius" in names else np.zeros(len(nodes))
        if "edge" in [el.name for el in ply.elements]:
            e = ply["edge"].data
            edges = np.column_stack([np.asarray(e["vertex1"]), np.asarray(e["vertex2"])]).astype(np.int64)
        else:
            edges = np.zeros((0, 2), dtype=np.int64)
    except RootscopeError:
        raise
    except Exception as e:
        raise RootscopeError(f"not a readable skeleton PLY ({' '.join(str(e).split())})", path) from None
    edges = edges.reshape(-1, 2)
    if len(edges) and (edges.min() < 0 or edges.max() >= len(nodes)):
        raise RootscopeError("skeleton PLY has an edge to a vertex that does not exist", path)
    base, resolution = 0, 0.0
    for line in ply.comments:
        m = re.match(r"\s*base\s+(-?\d+)\s*$", line)
        if m:
            base = int(m.group(1))
        m = re.match(r"\s*resolution\s+(\S+)\s*$", line)
        if m:
            try:
                resolution = float(m.group(1))
            except ValueError:
                raise RootscopeError(
                    f"skeleton PLY's resolution comment is not a number: {m.group(1)!r}", path
                ) from None
    return SkeletonGraph(nodes=nodes, edges=edges, radii=radii, base=base, resolution=resolution)


# --------------------------------------------------------------------------- JSON / CSV


def _plain(value):
    """Return ``value`` as JSON-ready Python data: NaN/inf become None, numpy becomes lists."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def write_traits_json(traits: Traits, path, extra: dict | None = None) -> Path:
    """Return ``path`` after writing the traits (plus ``extra`` keys) as indented JSON.

    NaN and infinite values are written as null, so the file is strict JSON.
    """
    out = traits.to_dict() if isinstance(traits, Traits) else dict(traits)
    for key, value in (extra or {}).items():
        if key in out:
            raise ValueError(f"extra key {key!r} collides with a trait name")
        out[key] = value
    text = json.dumps(_plain(out), indent=2, allow_nan=False) + "\n"
    return atomic_write(path, lambda f: f.write(text))


def _cell(value):
    if value is None:
        return ""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    if isinstance(value, str):
        return shown(value)  # a file name that is not UTF-8 must not fail the whole CSV
    return value


def _write_csv(path, header: list, rows: list) -> Path:
    def write(f):
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow([_cell(row.get(k)) for k in header])

    return atomic_write(path, write, newline="")


def _root_columns() -> list:
    # the columns of per_root_table, taken from traits.py so an empty tree gets the same header
    probe = RootTree(roots=[Root(0, np.zeros((2, 3)), np.zeros(2))])
    return list(per_root_table(probe)[0])


def write_roots_csv(tree: RootTree, path) -> Path:
    """Return ``path`` after writing one CSV row per root (``traits.per_root_table``).

    Missing values (NaN, e.g. the branching angle of a first-order root) are empty cells.
    """
    rows = per_root_table(tree)
    header = list(rows[0]) if rows else _root_columns()
    return _write_csv(path, header, rows)


def write_table_csv(rows: list, path, header: list) -> Path:
    """Return ``path`` after writing ``rows`` (dicts) under ``header``, atomically; a key a
    row lacks, and NaN, are empty cells; floats as ``repr`` (every digit)."""
    return _write_csv(path, header, rows)


def write_traits_csv(rows: list, path) -> Path:
    """Return ``path`` after writing one CSV row per dict in ``rows`` (e.g. one per input file).

    The header is the union of the keys in first-seen order with ``file`` first; a key a
    row lacks, and NaN, are written as empty cells.
    """
    header: list = []
    seen = set()
    for row in rows:
        for k in row:
            if k not in seen:
                seen.add(k)
                header.append(k)
    if "file" in seen:
        header.remove("file")
        header.insert(0, "file")
    return _write_csv(path, header, rows)


def check_writable_dir(path) -> Path:
    """Return the folder, created if needed; RootscopeError when it cannot be written."""
    return make_output_dir(path)[0]


def make_output_dir(path) -> tuple:
    """Return (the folder, the folders this call created, outermost first).

    RootscopeError when it cannot be created or written. A caller that ends up writing
    nothing removes the created folders again (``remove_if_empty``), so a failed input
    leaves no empty output folder behind.
    """
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise RootscopeError("cannot write: exists and is not a folder", d)
    missing = []
    p = d
    while not p.exists():
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RootscopeError(f"cannot create output folder ({e.strerror})", d) from None
    if not os.access(d, os.W_OK):
        raise RootscopeError("output folder is not writable", d)
    return d, list(reversed(missing))


def remove_if_empty(folders) -> None:
    """Remove the folders (innermost first) that are empty; leave the others."""
    for f in reversed(list(folders)):
        try:
            Path(f).rmdir()
        except OSError:
            return


def check_writable_file(path) -> Path:
    """Return ``path`` when a file can be written there (its folder exists and is writable,
    it is not a folder), else raise RootscopeError; checked before a long run, not after."""
    p = Path(path)
    if p.is_dir():
        raise RootscopeError("cannot write: is a folder", p)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise RootscopeError("cannot write: folder does not exist", p)
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise RootscopeError("cannot write: permission denied", p)
    return p


def check_creatable_dir(path) -> Path:
    """Return ``path`` when it is a writable folder or one can be created there (its nearest
    existing ancestor is a writable folder); RootscopeError otherwise. Creates nothing."""
    d = Path(path)
    if d.exists():
        if not d.is_dir():
            raise RootscopeError("cannot write: exists and is not a folder", d)
        if not os.access(d, os.W_OK):
            raise RootscopeError("output folder is not writable", d)
        return d
    p = d.parent
    while not p.exists() and p.parent != p:
        p = p.parent
    if not p.is_dir() or not os.access(p, os.W_OK):
        raise RootscopeError(f"cannot create output folder ({shown(p)} is not a writable folder)", d)
    return d


# --------------------------------------------------------------------------- locks and units


LOCK_NAME = ".rootscope.lock"


def lock_path(target) -> Path:
    """Return the lock file of an output: ``DIR/.rootscope.lock`` for a folder, else
    ``.NAME.lock`` beside the file."""
    t = Path(target)
    return t / LOCK_NAME if t.is_dir() else t.with_name(f".{t.name}.lock")


@contextmanager
def output_lock(target):
    """Hold an exclusive lock on an output folder or file while the block runs.

    A second rootscope process that writes the same output refuses with a RootscopeError
    naming the holder's pid, instead of interleaving its files with the first one's. The
    lock is ``fcntl.flock`` on ``lock_path(target)``: the system drops it when its holder
    dies (even by SIGKILL), so a lock is never stale; the file is removed on exit.
    """
    try:
        import fcntl
    except ImportError:  # not on a POSIX system: no lock
        yield
        return
    lock = lock_path(target)
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise RootscopeError(f"cannot create the lock file {lock.name} ({e.strerror or e})", target) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                holder = os.read(fd, 32).decode("ascii", "replace").strip()
            finally:
                os.close(fd)
            who = f" (pid {holder})" if holder.isdigit() else ""
            raise RootscopeError(
                f"another rootscope process{who} is writing this output; wait for it to finish or choose another --out",
                target,
            ) from None
        try:  # the holder may have removed the file between our open and our lock: retry
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode("ascii"))
        yield
    finally:
        try:
            os.unlink(lock)
        except OSError:
            pass
        os.close(fd)


@contextmanager
def signals_deferred():
    """Hold SIGINT, SIGTERM and SIGALRM (a --timeout) back while the block runs (the main
    thread, POSIX).

    For the few renames that publish a scan's outputs: an interrupt that arrives then is
    delivered right after, so the outputs are either all published or none.
    """
    import signal
    import threading

    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM, signal.SIGALRM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def publish(pairs) -> list:
    """Move each (temporary file, final path) into place as one unit; return the paths.

    The renames run with interrupts held back (``signals_deferred``); when one fails, the
    files already moved are removed, so the final paths hold the whole set or none of it.
    """
    done: list = []
    with signals_deferred():
        try:
            for src, dst in pairs:
                os.replace(src, dst)
                done.append(Path(dst))
        except OSError as e:
            for d in done:
                try:
                    d.unlink()
                except OSError:
                    pass
            raise RootscopeError(f"cannot write: {e.strerror or e}", e.filename or "") from None
    return done
