"""Point cloud readers: one entry point, ``read_point_cloud``, for every supported format.

Every reader returns raw (N, 3) coordinates and the unit the file states (or None);
``read_point_cloud`` then validates the points once, at the boundary, so every later
stage can assume a finite, non-degenerate 3D cloud.
"""

from __future__ import annotations

import io
import logging
import re
import struct
import warnings
from pathlib import Path

import numpy as np
from plyfile import PlyData

from ..errors import RootscopeError, warn
from ..types import PointCloud
from ..units import UNIT_COMMENT, Units, unit_word

SUPPORTED_EXTENSIONS = (".ply", ".pcd", ".xyz", ".txt", ".csv", ".pts", ".las", ".laz", ".npy")

MIN_POINTS = 10
#: beyond this, squared distances overflow; a georeferenced LAS in metres is below 1e7
MAX_COORDINATE = 1e15
# Reject only truly degenerate clouds: a scan of one straight root is a thin tube, not a line.
COLLINEAR_TOLERANCE = 1e-9


def read_point_cloud(path, units: str | None = None) -> PointCloud:
    """Return the validated PointCloud (float64 points, units, source) stored in ``path``.

    The format follows the extension (case-insensitive), see ``SUPPORTED_EXTENSIONS``.
    ``units`` ("mm", "cm", "m") overrides what the file says; with None the file's own
    statement is used (a PLY/PCD/text comment such as ``units mm``, a LAS CRS in metres),
    else "unknown". Raises RootscopeError naming the file for every bad input.
    """
    path = Path(path)
    if units is not None:
        try:
            units = Units.parse(units)
        except ValueError:
            raise RootscopeError(f"unknown units {units!r}; use mm, cm or m", path) from None
    _check_file(path)
    ext = path.suffix.lower()
    reader = _READERS.get(ext)
    if reader is None:
        shown = ext or "(none)"
        raise RootscopeError(f"unknown file extension {shown}; supported: {', '.join(SUPPORTED_EXTENSIONS)}", path)
    try:
        points, file_units = reader(path)
    except RootscopeError:
        raise
    except MemoryError:
        raise RootscopeError("not enough memory to read the file", path) from None
    except OSError as e:
        raise RootscopeError(f"cannot read file: {e.strerror or e}", path) from None
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    validate_points(points, path)
    if units is not None and file_units is not None and Units.parse(file_units) != units:
        ratio = Units.parse(units).factor(file_units)
        warn(
            f"--units {units} overrides the file's own 'units {file_units}': every length is read as {units}, "
            f"{ratio:g} times what the file says",
            path,
        )
    return PointCloud(points=points, units=units or file_units or Units.UNKNOWN, source=str(path))


def validate_points(points: np.ndarray, path=None) -> None:
    """Return None when ``points`` is a usable cloud, else raise RootscopeError saying why."""
    n = len(points)
    if n == 0:
        raise RootscopeError("file contains no points", path)
    bad_nan = np.isnan(points).any(axis=1)
    bad_inf = np.isinf(points).any(axis=1) & ~bad_nan
    if bad_nan.any() or bad_inf.any():
        raise RootscopeError(
            f"{int(bad_nan.sum() + bad_inf.sum())} of {n} points have non-finite coordinates "
            f"({int(bad_nan.sum())} NaN, {int(bad_inf.sum())} inf)",
            path,
        )
    if n < MIN_POINTS:
        raise RootscopeError(f"only {n} points; at least {MIN_POINTS} are needed", path)
    big = float(np.abs(points).max())
    if big > MAX_COORDINATE:  # squared distances would overflow: no scan is that big
        raise RootscopeError(
            f"coordinates as large as {big:.3g} are not a scan (at most {MAX_COORDINATE:.0e} in any unit)", path
        )
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = float(np.linalg.norm(hi - lo))
    if extent == 0.0:
        raise RootscopeError(f"all {n} points are coincident (at {tuple(lo.tolist())})", path)
    # sqrt(s1^2 + s2^2) bounds every point's distance from the best-fit line, so this
    # rejects only clouds whose points all lie on one line to within the tolerance.
    s = np.linalg.svd((points - points.mean(axis=0)) / extent, compute_uv=False)
    if float(np.hypot(s[1], s[2])) <= COLLINEAR_TOLERANCE:
        raise RootscopeError(f"all {n} points are collinear (they lie on one straight line)", path)


# --------------------------------------------------------------------------- file checks


def _check_file(path: Path) -> None:
    if not path.exists():
        raise RootscopeError("file does not exist", path)
    if path.is_dir():
        raise RootscopeError("is a directory, not a point cloud file", path)
    if not path.is_file():  # a FIFO or a device: opening it could wait forever
        raise RootscopeError("is not a regular file", path)
    try:
        with open(path, "rb") as f:
            f.read(1)
    except PermissionError:
        raise RootscopeError("permission denied: cannot read file", path) from None
    except OSError as e:
        raise RootscopeError(f"cannot read file: {e.strerror or e}", path) from None
    if path.stat().st_size == 0:
        raise RootscopeError("file is empty (0 bytes)", path)


def units_from_text(text: str) -> str | None:
    """Return "mm"/"cm"/"m" when ``text`` says e.g. ``units mm`` or ``unit: cm``, else None."""
    m = UNIT_COMMENT.search(text)
    return unit_word(m.group(1)) if m else None


# --------------------------------------------------------------------------- PLY


_PLY_SIZES = {
    **dict.fromkeys(("char", "int8", "uchar", "uint8"), 1),
    **dict.fromkeys(("short", "int16", "ushort", "uint16"), 2),
    **dict.fromkeys(("int", "int32", "uint", "uint32", "float", "float32"), 4),
    **dict.fromkeys(("double", "float64"), 8),
}
_PLY_MAX_HEADER = 1 << 20


def check_ply_header(path: Path, size: int | None = None) -> None:
    """Return None when the PLY header can describe the file, else raise RootscopeError.

    plyfile trusts the header: an element of 10^12 rows and no properties is a loop of
    10^12 empty reads (it never returns), and a huge count allocates for points that are
    not there. So each element's rows are checked against the bytes after the header (at
    least the fixed-size properties per binary row, two characters per ascii value) before
    plyfile reads anything. A header it cannot parse is left to plyfile's own message.
    """
    size = path.stat().st_size if size is None else size
    with open(path, "rb") as f:
        head = f.read(min(size, _PLY_MAX_HEADER))
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return
    eol = head.find(b"\n", end)
    data = size - (eol + 1 if eol >= 0 else len(head))
    fmt = None
    elements: list = []  # [name, count, [min bytes per value]]
    for raw in head[:end].decode("ascii", "replace").splitlines():
        w = raw.split()
        if not w:
            continue
        if w[0] == "format" and len(w) > 1:
            fmt = w[1]
        elif w[0] == "element" and len(w) >= 3:
            try:
                elements.append([w[1], int(w[2]), []])
            except ValueError:
                return
        elif w[0] == "property" and elements:
            if len(w) >= 5 and w[1] == "list":
                elements[-1][2].append(_PLY_SIZES.get(w[2]))  # the length, at least (the list may be empty)
            elif len(w) >= 3:
                elements[-1][2].append(_PLY_SIZES.get(w[1]))
    if fmt is None or any(None in e[2] for e in elements) or any(e[1] < 0 for e in elements):
        return  # plyfile says what is wrong with it
    need = 0
    for name, count, sizes in elements:
        if count and not sizes:
            raise RootscopeError(f"corrupt PLY header: element '{name}' has {count} rows but no properties", path)
        per_row = sum(sizes) if fmt.startswith("binary") else 2 * len(sizes)
        need += count * per_row
    if fmt == "ascii":
        need -= 1  # the last line may have no newline
    if need > data:
        counts = ", ".join(f"{count:,} rows of '{name}'" for name, count, _ in elements if count)
        raise RootscopeError(
            f"truncated or corrupt PLY file: the header's {counts} need at least {need:,} bytes, "
            f"{data:,} follow the header",
            path,
        )


def _read_ply(path: Path):
    check_ply_header(path)
    try:
        with open(path, "rb") as f:
            # mmap="c": plyfile maps a binary element without list properties in one piece
            # (and checks the file is long enough: a short file fails here, not later); with
            # mmap=False it reads each property of each vertex in Python, ~0.5 s per 100k points.
            # x, y, z are copied out below, so nothing keeps the map once this returns.
            ply = PlyData.read(f, mmap="c")
    except (OSError, MemoryError):
        raise
    except Exception as e:
        raise RootscopeError(f"truncated or corrupt PLY file ({_one_line(e)})", path) from None
    names = [el.name for el in ply.elements]
    if "vertex" not in names:
        raise RootscopeError("PLY file has no 'vertex' element", path)
    vertex = ply["vertex"]
    props = {p.name.lower(): p.name for p in vertex.properties}
    missing = [c for c in "xyz" if c not in props]
    if missing:
        raise RootscopeError(
            f"PLY vertex element lacks propert{'y' if len(missing) == 1 else 'ies'} {', '.join(missing)}", path
        )
    data = vertex.data
    try:
        pts = np.column_stack([np.asarray(data[props[c]], dtype=np.float64) for c in "xyz"])
    except (TypeError, ValueError) as e:
        raise RootscopeError(f"PLY x, y, z are not numeric ({_one_line(e)})", path) from None
    units = None
    for line in list(ply.comments) + list(ply.obj_info):
        units = units or units_from_text(line)
    return pts.reshape(-1, 3), units


# --------------------------------------------------------------------------- PCD

_PCD_TYPES = {
    ("F", 4): "f4",
    ("F", 8): "f8",
    ("I", 1): "i1",
    ("I", 2): "i2",
    ("I", 4): "i4",
    ("I", 8): "i8",
    ("U", 1): "u1",
    ("U", 2): "u2",
    ("U", 4): "u4",
    ("U", 8): "u8",
}


def _read_pcd(path: Path):
    raw = path.read_bytes()
    header: dict = {}
    comments = []
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise RootscopeError("corrupt PCD file: header has no DATA line", path)
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line:
            continue
        if line.startswith("#"):
            comments.append(line)
            continue
        key, _, value = line.partition(" ")
        header[key.upper()] = value.split()
        if key.upper() == "DATA":
            break
    body = raw[pos:]
    try:
        fields = header["FIELDS"]
        sizes = [int(v) for v in header["SIZE"]]
        types = [v.upper() for v in header["TYPE"]]
        counts = [int(v) for v in header.get("COUNT", ["1"] * len(fields))]
        if "POINTS" in header:
            n = int(header["POINTS"][0])
        else:
            n = int(header["WIDTH"][0]) * int(header.get("HEIGHT", ["1"])[0])
        mode = header["DATA"][0].lower()
    except (KeyError, IndexError, ValueError) as e:
        raise RootscopeError(f"corrupt PCD header (bad or missing {_one_line(e)})", path) from None
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise RootscopeError("corrupt PCD header: FIELDS, SIZE, TYPE and COUNT differ in length", path)
    lower = [f.lower() for f in fields]
    if not all(c in lower for c in "xyz"):
        raise RootscopeError("PCD file has no x, y, z fields", path)
    units = None
    for line in comments:
        units = units or units_from_text(line)
    if n == 0:
        return np.zeros((0, 3)), units

    if mode == "ascii":
        offsets = np.concatenate([[0], np.cumsum(counts)])
        cols = [int(offsets[lower.index(c)]) for c in "xyz"]
        text = body.decode("ascii", errors="replace")
        try:
            with warnings.catch_warnings():  # "input contained no data": the count check says it
                warnings.simplefilter("ignore", UserWarning)
                pts = np.loadtxt(io.StringIO(text), usecols=cols, dtype=np.float64, ndmin=2)
        except ValueError as e:
            raise RootscopeError(f"corrupt PCD data ({_one_line(e)})", path) from None
        if len(pts) != n:
            raise RootscopeError(f"truncated or corrupt PCD file: header says {n} points, data has {len(pts)}", path)
        return pts, units

    dtypes = []
    for _name, size, typ, count in zip(fields, sizes, types, counts, strict=True):
        code = _PCD_TYPES.get((typ, size))
        if code is None:
            raise RootscopeError(f"corrupt PCD header: unsupported TYPE {typ} with SIZE {size}", path)
        dtypes.append(np.dtype("<" + code) if count == 1 else np.dtype(("<" + code, (count,))))
    names = [f"f{i}" for i in range(len(fields))]  # PCD allows repeated "_" padding fields
    xyz = [names[lower.index(c)] for c in "xyz"]

    if mode == "binary":
        dt = np.dtype(list(zip(names, dtypes, strict=True)))
        need = n * dt.itemsize
        if len(body) < need:
            raise RootscopeError(f"truncated PCD file: {len(body)} of {need} data bytes present", path)
        arr = np.frombuffer(body, dtype=dt, count=n)
        return np.column_stack([arr[c].astype(np.float64) for c in xyz]), units

    if mode == "binary_compressed":
        if len(body) < 8:
            raise RootscopeError("truncated PCD file: compressed data header missing", path)
        csize, usize = struct.unpack("<II", body[:8])
        if len(body) < 8 + csize:
            raise RootscopeError(f"truncated PCD file: {len(body) - 8} of {csize} compressed bytes present", path)
        try:
            data = lzf_decompress(body[8 : 8 + csize], usize)
        except ValueError as e:
            raise RootscopeError(f"corrupt PCD compressed data ({e})", path) from None
        # binary_compressed stores each field for all points, one field after another
        columns: dict[str, np.ndarray] = {}
        off = 0
        for name, dt in zip(names, dtypes, strict=True):
            nbytes = n * dt.itemsize
            if off + nbytes > len(data):
                raise RootscopeError("corrupt PCD compressed data: too few bytes", path)
            columns[name] = np.frombuffer(data, dtype=dt, count=n, offset=off)
            off += nbytes
        return np.column_stack([columns[c].astype(np.float64) for c in xyz]), units

    raise RootscopeError(f"unsupported PCD DATA mode {mode!r}; use ascii, binary or binary_compressed", path)


def lzf_decompress(data: bytes, expected_size: int) -> bytes:
    """Return the LZF-decompressed ``data`` (the codec of PCD binary_compressed).

    Pure Python: fine for scans of a few million points, slow beyond.
    """
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        ctrl = data[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            length = ctrl + 1
            if i + length > n:
                raise ValueError("literal run past the end of the data")
            out += data[i : i + length]
            i += length
            continue
        length = ctrl >> 5
        if length == 7:
            if i >= n:
                raise ValueError("back-reference past the end of the data")
            length += data[i]
            i += 1
        if i >= n:
            raise ValueError("back-reference past the end of the data")
        ref = len(out) - ((ctrl & 0x1F) << 8) - data[i] - 1
        i += 1
        length += 2
        if ref < 0:
            raise ValueError("back-reference before the start of the output")
        if ref + length <= len(out):
            out += out[ref : ref + length]
        else:  # overlapping copy repeats the referenced bytes
            for k in range(length):
                out.append(out[ref + k])
    if len(out) != expected_size:
        raise ValueError(f"decompressed to {len(out)} bytes, header says {expected_size}")
    return bytes(out)


# --------------------------------------------------------------------------- text

_SPLIT_ANY = re.compile(r"[,;\s]+")
_COLNAME = re.compile(r"^[/#\s\"']*([A-Za-z_]\w*?)\s*(?:[\[(]\s*(\w+)\s*[\])])?[\"']*$")


def _is_number(token: str) -> bool:
    try:
        float(token)
        return True
    except ValueError:
        return False


def _lines(text: str, start: int = 0):
    """Yield (line number from 1, offset, stripped line) lazily; big files stay one string."""
    n, pos = 0, start
    while pos < len(text):
        end = text.find("\n", pos)
        end = len(text) if end < 0 else end
        n += 1
        yield n, pos, text[pos:end].strip()
        pos = end + 1


def _tokens(s: str) -> list:
    return [t for t in _SPLIT_ANY.split(s) if t]


def _read_text(path: Path):
    text = path.read_bytes().decode("utf-8-sig", errors="replace")
    header = []  # non-numeric lines before the data, comments included
    first = None  # (line number, offset, line) of the first data line
    pending = None  # >= 3 numbers among words: data only if the next line looks alike
    for n, off, s in _lines(text):
        if not s:
            continue
        comment = s.startswith(("#", "//"))
        if pending is not None:
            if comment or len(_tokens(s)) == len(_tokens(pending[2])):
                first = pending
                break
            header.append(pending[2])  # e.g. "scan 1 of 2 at 300 dpi" above the data
            pending = None
        tokens = [] if comment else _tokens(s)
        numeric = sum(_is_number(t) for t in tokens)
        if numeric >= 3 and numeric == len(tokens):
            first = (n, off, s)
            break
        if numeric >= 3:
            pending = (n, off, s)
        else:
            header.append(s)
    first = first or pending
    units = None
    for line in header:
        units = units or units_from_text(line)
    if first is None:
        if any(_is_number(t) for line in header for t in _tokens(line)):
            raise RootscopeError("no line has three numeric columns (x, y, z)", path)
        raise RootscopeError("file contains no points", path)

    first_no, offset, sample = first
    delim = "," if "," in sample else (";" if ";" in sample else None)
    decimal_comma = False
    if delim == "," and sum(_is_number(t) for t in _splitter(",", False)(sample)) < 3:
        # "0,126;-0,132;0,640" or "0,126 -0,132 0,640": decimal commas, the columns
        # split by semicolons or blanks (a file the comma split reads is read as before)
        for d in ((";",) if ";" in sample else ()) + (None,):
            if sum(_is_number(t) for t in _splitter(d, True)(sample)) >= 3:
                delim, decimal_comma = d, True
                break
    split = _splitter(delim, decimal_comma)
    data_tokens = split(sample)
    cols = None
    if header:  # a header naming x, y, z picks those columns
        names: dict[str, tuple[int, str | None]] = {}
        for k, tok in enumerate(split(header[-1].lstrip("/#").strip())):
            m = _COLNAME.match(tok)
            if m:
                names.setdefault(m.group(1).lower(), (k, m.group(2)))
        if all(c in names for c in "xyz") and max(names[c][0] for c in "xyz") < len(data_tokens):
            cols = [names[c][0] for c in "xyz"]
            unit_tag = names["x"][1]
            units = units or (unit_word(unit_tag) if unit_tag else None)
    if cols is None:
        cols = [k for k, t in enumerate(data_tokens) if _is_number(t)][:3]
    if len(cols) < 3:
        shown = sample if len(sample) <= 60 else sample[:57] + "..."
        raise RootscopeError(f"line {first_no} has no three numeric columns (x, y, z): {shown!r}", path)
    body = text[offset:].replace(",", ".") if decimal_comma else text[offset:]
    try:
        pts = np.loadtxt(
            io.StringIO(body), delimiter=delim, usecols=cols, comments=("#", "//"), dtype=np.float64, ndmin=2
        )
    except ValueError as e:
        raise RootscopeError(
            _bad_text_line(text, offset, first_no, split, cols) or f"cannot parse numbers ({_one_line(e)})", path
        ) from None
    return pts, units


def _splitter(delim: str | None, decimal_comma: bool):
    """Return the function splitting a data line into its column tokens."""
    if delim is None:
        return (lambda s: s.replace(",", ".").split()) if decimal_comma else (lambda s: s.split())
    if decimal_comma:
        return lambda s: [t.strip().replace(",", ".") for t in s.split(delim)]
    return lambda s: [t.strip() for t in s.split(delim)]


def _bad_text_line(text, offset, first_no, split, cols) -> str | None:
    """Return a message naming the first data line without numbers in ``cols``, if any."""
    for n, _, s in _lines(text, offset):
        if not s or s.startswith(("#", "//")):
            continue
        tokens = split(s)
        if len(tokens) <= max(cols) or not all(_is_number(tokens[c]) for c in cols):
            shown = s if len(s) <= 60 else s[:57] + "..."
            return f"line {first_no + n - 1} has no numeric x, y, z in columns {[c + 1 for c in cols]}: {shown!r}"
    return None


# --------------------------------------------------------------------------- LAS / LAZ


# the smallest point record of each LAS point format (a record may carry extra bytes)
_LAS_POINT_SIZES = {0: 20, 1: 28, 2: 26, 3: 34, 4: 57, 5: 63, 6: 30, 7: 36, 8: 38, 9: 59, 10: 67}
# the public header block's size by minor version (1.0-1.2, 1.3, 1.4)
_LAS_HEADER_SIZES = {0: 227, 1: 227, 2: 227, 3: 235, 4: 375}
_VLR_HEADER, _EVLR_HEADER = 54, 60
# LAZ points are compressed: allow a generous ratio, so only an absurd count is refused
_LAZ_MAX_RATIO = 4096


def check_las_header(path: Path, size: int | None = None) -> None:
    """Return None when the LAS/LAZ header agrees with the file, else raise RootscopeError.

    laspy trusts the header: a corrupt one can make it read two billion VLRs (it never
    returns) or allocate for points that are not there. So the version, header size,
    VLR chain, point format, record length and point count are checked against the
    file's size here, reading only the header and the VLR headers.
    """
    size = path.stat().st_size if size is None else size

    def bad(problem: str) -> RootscopeError:
        return RootscopeError(f"corrupt LAS/LAZ header: {problem}", path)

    with open(path, "rb") as f:
        head = f.read(375)
        if len(head) < 227:
            raise RootscopeError(f"truncated or corrupt LAS/LAZ file: {len(head)} bytes, a header needs 227", path)
        if head[:4] != b"LASF":
            raise RootscopeError("corrupt LAS/LAZ file: it does not start with 'LASF'", path)
        major, minor = head[24], head[25]
        if major != 1 or minor not in _LAS_HEADER_SIZES:
            raise bad(f"version {major}.{minor} (LAS 1.0 to 1.4 are read)")
        header_size, offset, n_vlrs, fmt_id, rec_len, count = struct.unpack_from("<HIIBHI", head, 94)
        if header_size < _LAS_HEADER_SIZES[minor]:
            raise bad(f"header size {header_size} is below the {_LAS_HEADER_SIZES[minor]} bytes of LAS 1.{minor}")
        if not header_size <= offset <= size:
            raise bad(f"point data offset {offset} is outside {header_size}..{size} (header size..file size)")
        if n_vlrs * _VLR_HEADER > offset - header_size:
            raise bad(f"{n_vlrs} VLRs cannot fit in the {offset - header_size} bytes before the points")
        pos = header_size
        for k in range(n_vlrs):
            f.seek(pos)
            vh = f.read(_VLR_HEADER)
            if len(vh) < _VLR_HEADER:
                raise bad(f"VLR {k + 1} of {n_vlrs} is cut off")
            pos += _VLR_HEADER + struct.unpack_from("<H", vh, 20)[0]
            if pos > offset:
                raise bad(f"VLR {k + 1} of {n_vlrs} runs past the start of the point data")
        compressed = bool(fmt_id & 0xC0)
        fmt = fmt_id & 0x3F
        if fmt not in _LAS_POINT_SIZES:
            raise bad(f"unknown point format {fmt}")
        if rec_len < _LAS_POINT_SIZES[fmt]:
            raise bad(f"point record length {rec_len} is below the {_LAS_POINT_SIZES[fmt]} bytes of format {fmt}")
        if minor >= 4:
            start_evlr, n_evlrs, count64 = struct.unpack_from("<QIQ", head, 235)
            count = count64 or count
            if n_evlrs and not (offset <= start_evlr and start_evlr + n_evlrs * _EVLR_HEADER <= size):
                raise bad(f"{n_evlrs} extended VLRs at byte {start_evlr} do not fit in the {size}-byte file")
    data = size - offset
    if compressed:
        if count and (data == 0 or count * rec_len > _LAZ_MAX_RATIO * data):
            raise bad(f"{count} points of {rec_len} bytes cannot be in {data} bytes of compressed data")
        if count:
            _check_laz_chunk_table(path, offset, size, count, bad)
    elif count * rec_len > data:
        raise RootscopeError(
            f"truncated or corrupt LAS file: header says {count} points ({count * rec_len} bytes), "
            f"{data} bytes present",
            path,
        )


def _check_laz_chunk_table(path: Path, offset: int, size: int, count: int, bad) -> None:
    """Check the LAZ chunk table's place and size: lazrs allocates what its header says
    before reading it, and a failed allocation aborts the whole process (found by the
    fuzzing: a flipped byte asked for 61 GB). The table's offset is the first 8 bytes of
    the point data (-1: in the file's last 8 bytes); it starts with version 0 and the
    number of chunks, at most one per point."""
    with open(path, "rb") as f:
        f.seek(offset)
        raw = f.read(8)
        if len(raw) < 8:
            raise bad("the compressed points have no chunk table offset")
        (table,) = struct.unpack("<q", raw)
        if table == -1:
            f.seek(max(size - 8, 0))
            (table,) = struct.unpack("<q", f.read(8))
        if not offset + 8 <= table <= size - 8:
            raise bad(
                f"the LAZ chunk table at byte {table} is outside the compressed points ({offset + 8}..{size - 8})"
            )
        f.seek(table)
        version, n_chunks = struct.unpack("<II", f.read(8))
    if version != 0:
        raise bad(f"LAZ chunk table version {version} (0 is the only one)")
    if n_chunks > count + 1:
        raise bad(f"{n_chunks} LAZ chunks for {count} points")


def _read_las(path: Path):
    check_las_header(path)
    import laspy  # half a second to import: only when a LAS/LAZ file is read

    # laspy logs a corrupt file's error before raising it; without a handler Python would
    # print that as a second line beside ours (a user who configures logging still sees it)
    if not logging.getLogger("laspy").handlers:
        logging.getLogger("laspy").addHandler(logging.NullHandler())

    try:
        las = laspy.read(str(path))
        pts = np.column_stack(
            [
                np.asarray(las.x, dtype=np.float64),
                np.asarray(las.y, dtype=np.float64),
                np.asarray(las.z, dtype=np.float64),
            ]
        )
    except (OSError, MemoryError):
        raise
    except Exception as e:
        raise RootscopeError(f"truncated or corrupt LAS/LAZ file ({_one_line(e)})", path) from None
    return pts, _las_units(las)


_EPSG_METRE_UNIT = 9001


def _las_units(las) -> str | None:
    """Return "m" when the LAS CRS says its linear unit is the metre, else None."""
    vlrs = list(getattr(las.header, "vlrs", [])) + list(getattr(las, "evlrs", None) or [])
    for vlr in vlrs:
        keys = getattr(vlr, "geo_keys", None)
        if keys:
            for key in keys:
                # ProjLinearUnitsGeoKey (3076) or VerticalUnitsGeoKey (4099) = EPSG 9001 metre
                if key.id in (3076, 4099) and key.tiff_tag_location == 0:
                    return "m" if key.value_offset == _EPSG_METRE_UNIT else None
            for key in keys:
                # ProjectedCSTypeGeoKey: WGS 84 / UTM zones are in metres
                if key.id == 3072 and (32601 <= key.value_offset <= 32660 or 32701 <= key.value_offset <= 32760):
                    return "m"
        wkt = getattr(vlr, "string", None)
        if isinstance(wkt, str) and wkt.strip():
            # the last UNIT of a projected CRS is its linear (axis) unit
            if re.match(r"\s*(PROJCS|PROJCRS|PROJECTEDCRS)\b", wkt, re.IGNORECASE):
                found = re.findall(r'(?:LENGTH)?UNIT\s*\[\s*"([^"]+)"', wkt, re.IGNORECASE)
                if found and found[-1].lower() in ("metre", "meter", "m"):
                    return "m"
            return None
    return None


# --------------------------------------------------------------------------- NPY


_NPY_MAGIC = b"\x93NUMPY"


def _read_npy(path: Path):
    with open(path, "rb") as f:
        if f.read(len(_NPY_MAGIC)) != _NPY_MAGIC:
            raise RootscopeError("not a .npy file (it does not start with the NumPy magic bytes)", path)
        f.seek(0)
        try:
            version = np.lib.format.read_magic(f)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            header = read(f)  # (shape, fortran order, dtype)
            data_start = f.tell()
        except Exception as e:
            raise RootscopeError(f"truncated or corrupt .npy header ({_one_line(e)})", path) from None
    if header[2].hasobject:
        # never unpickled: a pickle can run any code, and a point cloud is numbers
        raise RootscopeError(".npy array holds Python objects, not numbers; save the points as a float array", path)
    need = int(np.prod(header[0], dtype=object)) * header[2].itemsize
    have = path.stat().st_size - data_start
    if need > have:  # checked before numpy allocates for it
        raise RootscopeError(
            f"truncated or corrupt .npy file: shape {header[0]} of {header[2]} needs {need:,} bytes, {have:,} present",
            path,
        )
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, MemoryError):
        raise
    except Exception as e:
        raise RootscopeError(f"truncated or corrupt .npy file ({_one_line(e)})", path) from None
    if not isinstance(arr, np.ndarray):
        raise RootscopeError("file is not a single .npy array", path)
    if arr.dtype.names:
        lower = {n.lower(): n for n in arr.dtype.names}
        if not all(c in lower for c in "xyz"):
            raise RootscopeError("structured .npy array has no x, y, z fields", path)
        arr = np.column_stack([np.asarray(arr[lower[c]]).reshape(-1) for c in "xyz"])
    if arr.size == 0:
        return np.zeros((0, 3)), None
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise RootscopeError(f".npy array has shape {arr.shape}; expected (N, 3) or more columns", path)
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise RootscopeError(f".npy array has dtype {arr.dtype}; expected a numeric array", path)
    return arr[:, :3].astype(np.float64), None


def _one_line(e: BaseException) -> str:
    text = str(e).strip() or type(e).__name__
    # a library's own "IoError: ..." prefix says nothing to the user
    text = re.sub(r"^[A-Za-z_][\w.]*(Error|Exception): ", "", text)
    return " ".join(text.split())


_READERS = {
    ".ply": _read_ply,
    ".pcd": _read_pcd,
    ".xyz": _read_text,
    ".txt": _read_text,
    ".csv": _read_text,
    ".pts": _read_text,
    ".las": _read_las,
    ".laz": _read_las,
    ".npy": _read_npy,
}
