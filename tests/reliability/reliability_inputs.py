"""Inputs of the reliability catalog, each generated in the test from nothing but a seed.

Every writer here makes one file a new user could plausibly hand to rootscope: good clouds
in every format (small, so a skeleton takes a fraction of a second), and the bad ones of
issue 14 (empty, truncated, garbage, degenerate, in the wrong unit, not a root at all).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from rootscope import synthetic
from rootscope.io import write_point_cloud_ply, write_rsml

FORMATS = ("ply", "pcd", "xyz", "txt", "csv", "pts", "las", "laz", "npy")


def root_points(seed: int = 0, density: float = 1.0, shape: str = "comb") -> np.ndarray:
    """A small synthetic root system's surface points (about 1,400 for the comb), in mm."""
    tree = {"comb": lambda: synthetic.comb(3), "single": synthetic.single_root, "y": synthetic.y_shape}[shape]()
    return synthetic.sample_tube_surface(tree, density=density, noise=0.03, rng=seed)


def write_cloud(path: Path, pts: np.ndarray, units: str | None = "mm") -> Path:
    """Write ``pts`` in the format the extension names (a ``units`` comment where it has one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ext = path.suffix.lower().lstrip(".")
    comment = f"units {units}" if units else "no units"
    if ext == "ply":
        write_point_cloud_ply(pts, path, units=units or "unknown")
    elif ext == "pcd":
        head = (
            f"# .PCD v0.7\n# {comment}\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
            f"WIDTH {len(pts)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(pts)}\nDATA ascii\n"
        )
        path.write_text(head + "".join(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in pts))
    elif ext in ("xyz", "txt", "pts"):
        path.write_text(f"# {comment}\n" + "".join(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in pts))
    elif ext == "csv":
        path.write_text(f"# {comment}\nx,y,z\n" + "".join(f"{x:.6f},{y:.6f},{z:.6f}\n" for x, y, z in pts))
    elif ext in ("las", "laz"):
        import laspy

        header = laspy.LasHeader(point_format=3, version="1.2")
        header.scales = [0.0001] * 3
        header.offsets = list(pts.min(axis=0)) if len(pts) else [0.0, 0.0, 0.0]
        las = laspy.LasData(header)
        las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
        las.write(str(path))
    elif ext == "npy":
        np.save(path, pts)
    else:
        raise ValueError(ext)
    return path


def empty_cloud(path: Path) -> Path:
    """A file of the format with a valid header and no points (text formats: a comment)."""
    ext = path.suffix.lower().lstrip(".")
    if ext in ("las", "laz", "npy", "ply"):
        return write_cloud(path, np.zeros((0, 3)))
    if ext == "pcd":
        path.write_text(
            "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\nHEIGHT 1\nPOINTS 0\nDATA ascii\n"
        )
        return path
    path.write_text("# units mm\n# no points were recorded\n")
    return path


def truncated_cloud(path: Path, seed: int = 0) -> Path:
    """A good file cut short: binary formats at half their size, text formats in mid-line
    (after the first column of a line), so the last line has one number, not three."""
    write_cloud(path, root_points(seed))
    data = path.read_bytes()
    ext = path.suffix.lower().lstrip(".")
    if ext in ("ply", "las", "laz", "npy"):
        path.write_bytes(data[: len(data) // 2])
        return path
    text = data.decode()
    cut = text.index("\n", len(text) // 2) + 1  # the start of a line in the middle
    sep = "," if ext == "csv" else " "
    cut = text.index(sep, cut) + 1 if ext != "pcd" else text.index(" ", cut) + 1
    path.write_text(text[:cut])
    return path


def garbage(path: Path, seed: int = 0, n: int = 300) -> Path:
    """Random bytes under the format's name."""
    path.write_bytes(np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes())
    return path


def lasf_garbage(path: Path, seed: int = 1) -> Path:
    """The 393-byte file of issue 14: 'LASF' and random bytes (laspy looped forever on it)."""
    rng = np.random.default_rng(seed)
    body = bytearray(rng.integers(0, 256, 389, dtype=np.uint8).tobytes())
    body[20:22] = bytes([15, 11])  # version 15.11, as in the original report
    path.write_bytes(b"LASF" + bytes(body))
    return path


def las_header(path: Path, **fields) -> Path:
    """A LAS 1.2 header of 227 bytes with the given fields (the rest zero or sane) and no VLRs."""
    h = bytearray(227)
    h[0:4] = b"LASF"
    h[24], h[25] = fields.get("major", 1), fields.get("minor", 2)
    struct.pack_into(
        "<HIIBHI",
        h,
        94,
        fields.get("header_size", 227),
        fields.get("offset", 227),
        fields.get("n_vlrs", 0),
        fields.get("fmt", 0),
        fields.get("rec_len", 20),
        fields.get("count", 0),
    )
    struct.pack_into("<ddd", h, 131, 0.01, 0.01, 0.01)
    path.write_bytes(bytes(h) + fields.get("tail", b""))
    return path


def plane(n: int = 5000, seed: int = 0) -> np.ndarray:
    """n points spread at random on a flat 100 x 100 mm square: not a root system."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0, 100, n), rng.uniform(0, 100, n), np.zeros(n)])


def blob(n: int = 50, seed: int = 0) -> np.ndarray:
    """n random points in a 100 mm cube: one fat 'root' if taken for a scan."""
    return np.random.default_rng(seed).uniform(0, 100, (n, 3))


# --------------------------------------------------------------------------- RSML


def rsml(path: Path, body: str, meta: str = "<unit>cm</unit><resolution>1</resolution>") -> Path:
    path.write_text(
        f"<?xml version='1.0' encoding='UTF-8'?>\n<rsml><metadata><version>1</version>{meta}</metadata>"
        f"<scene>{body}</scene></rsml>"
    )
    return path


def poly(*pts) -> str:
    return (
        "<geometry><polyline>"
        + "".join(f'<point x="{x}" y="{y}" z="{z}"/>' for x, y, z in pts)
        + "</polyline></geometry>"
    )


def two_point_primary(path: Path) -> Path:
    """A 30 cm primary drawn with 2 points and a 5.4 cm lateral from its middle (issue 14):
    35.39 cm in all when the lateral attaches on the segment, 47.39 at the nearest end."""
    lat = poly((0.4, 0, -15), (5.39, 0, -15))  # 4.99 long, + 0.4 from the axis
    body = f'<plant id="1"><root id="1">{poly((0, 0, 0), (0, 0, -30))}<root id="2">{lat}</root></root></plant>'
    return rsml(path, body)


def two_plants(path: Path) -> Path:
    a = f'<plant id="1" label="left"><root id="1">{poly((0, 0, 0), (0, 0, -10))}</root></plant>'
    b = f'<plant id="2" label="right"><root id="1">{poly((5, 0, 0), (5, 0, -20))}</root></plant>'
    return rsml(path, a + b)


def traits_tree_rsml(path: Path, units: str = "mm") -> Path:
    """A synthetic comb written by rootscope's own RSML writer, in ``units``."""
    return write_rsml(synthetic.comb(3, units=units), path)


def slow_pcd(path: Path, n_points: int = 8_000_000) -> Path:
    """A valid-looking PCD (binary_compressed) that takes many seconds to read: its LZF data
    is one run of zero bytes, which the pure-Python decompressor copies byte by byte. A
    1 MB file a test can interrupt at leisure (the reader is Python, so Ctrl-C is prompt)."""
    usize = n_points * 12
    ref = bytes([0xE0, 255, 0])  # a back-reference of 264 bytes at distance 1
    body = bytearray(b"\x00\x00")  # a literal run of one zero byte
    left = usize - 1
    body += ref * (left // 264)
    rest = left % 264
    if rest >= 9:
        body += bytes([0xE0, rest - 9, 0])
    elif rest >= 3:
        body += bytes([(rest - 2) << 5, 0])
    else:
        body += bytes([rest - 1]) + b"\x00" * rest if rest else b""
    head = (
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {n_points}\nHEIGHT 1\nPOINTS {n_points}\nDATA binary_compressed\n"
    )
    path.write_bytes(head.encode() + struct.pack("<II", len(body), usize) + bytes(body))
    return path
