"""Property-based fuzzing of the point-cloud and RSML readers (Hypothesis): zero tracebacks.

For every generated file the reader either returns a valid PointCloud (finite (N, 3)
float64 points, N >= 10, a known unit name, its source) or raises RootscopeError with one
line that names the file; anything else, or a read that does not end within
``HANG_SECONDS``, fails. Generators: random bytes under every extension; random headers
per format (PLY, PCD, LAS/LAZ, NPY, text) over random bodies; random mutations (flipped,
cut, inserted bytes) of valid files of every format; random numeric tables (any shape,
delimiter, decimal comma, NaN/inf/huge values, integer and odd NumPy dtypes); random RSML.

The default suite runs ``FAST`` examples per generator (240 files in all); the slow one
(``pytest -m slow``) runs ``SLOW`` per generator (3,000 files).
"""

from __future__ import annotations

import signal
import struct
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import reliability_inputs as I
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rootscope.errors import RootscopeError
from rootscope.io import read_point_cloud, read_rsml_plants
from rootscope.types import PointCloud

FAST, SLOW = 24, 300
HANG_SECONDS = 20
COUNTS: Counter = Counter()
OUTCOMES: Counter = Counter()  # (run, "error" | "cloud" | "rsml")
EXTS = I.FORMATS + ("PLY", "Csv")


class Hang(BaseException):
    """Not an Exception: a reader's own ``except Exception`` must not swallow it."""


def _alarm(signum, frame):
    raise Hang()


def check_read(path: Path, kind: tuple, rsml: bool = False) -> None:
    """Read ``path``: a valid result or one RootscopeError line naming it, within the limit."""
    COUNTS[kind] += 1
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(HANG_SECONDS)
    try:
        if rsml:
            trees = read_rsml_plants(path)
            for t in trees:
                for r in t.roots:
                    assert np.isfinite(r.points).all() and np.isfinite(r.radii).all()
            OUTCOMES[kind[0], "rsml read"] += 1
            return
        cloud = read_point_cloud(path)
    except RootscopeError as e:
        msg = str(e)
        assert "\n" not in msg and msg.startswith(str(path)), msg
        OUTCOMES[kind[0], "error"] += 1
        return
    except Hang:
        pytest.fail(f"reading {path.name} did not end within {HANG_SECONDS} s")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    assert isinstance(cloud, PointCloud)
    assert cloud.points.dtype == np.float64 and cloud.points.ndim == 2 and cloud.points.shape[1] == 3
    assert len(cloud) >= 10 and np.isfinite(cloud.points).all() and np.abs(cloud.points).max() <= 1e15
    assert cloud.units in ("mm", "cm", "m", "unknown") and cloud.source == str(path)
    OUTCOMES[kind[0], "cloud read"] += 1


@pytest.fixture(scope="module")
def where(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def fuzz(n):
    # the default suite's files are the same every run (CI must not pass or fail by draw:
    # a random draw once found a LAZ file that aborted lazrs and pytest with it); the slow
    # run explores new files each time
    return settings(
        max_examples=n,
        deadline=None,
        database=None,
        derandomize=n == FAST,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large],
    )


# --------------------------------------------------------------------------- strategies

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(-1e3, 1e3),
    st.integers(-(2**63), 2**63 - 1),
    st.sampled_from([0, 1, -1, 1e308, -1e308, 5e-324, float("nan"), float("inf")]),
)


@st.composite
def tables(draw, clean: bool = False):
    """A random numeric table as text: any shape, delimiter, header, comments, decimal comma;
    ``clean``: 10 to 60 rows of 3 to 5 moderate finite numbers, no bad line (mostly readable)."""
    n = draw(st.integers(10, 60) if clean else st.integers(0, 60))
    m = draw(st.integers(3, 5) if clean else st.integers(1, 6))
    values = st.floats(-1e4, 1e4, allow_nan=False) if clean else numbers
    rows = draw(st.lists(st.lists(values, min_size=m, max_size=m), min_size=n, max_size=n))
    delim = draw(st.sampled_from([" ", ",", ";", "\t", "  ", ", "]))
    comma = draw(st.booleans()) and delim in (";", " ", "\t")
    fmt = draw(st.sampled_from(["{:.6g}", "{!r}", "{:.3f}", "{:e}"]))

    def cell(v):
        try:
            s = fmt.format(v)
        except (ValueError, OverflowError):
            s = repr(v)
        return s.replace(".", ",") if comma else s

    lines = [delim.join(cell(v) for v in r) for r in rows]
    head = draw(st.lists(st.sampled_from(["# units mm", "x y z", "X,Y,Z,intensity", "// scan", "units: cm", "a b"])))
    if not clean and draw(st.booleans()) and lines:  # a bad line somewhere
        lines.insert(draw(st.integers(0, len(lines))), draw(st.text(max_size=20)))
    eol = draw(st.sampled_from(["\n", "\r\n"]))
    return eol.join(head + lines) + eol


@st.composite
def ply_headers(draw):
    fmt = draw(st.sampled_from(["ascii", "binary_little_endian", "binary_big_endian", "binary_middle_endian", "x"]))
    count = draw(st.one_of(st.integers(0, 50), st.integers(-5, 2**40), st.just(10**12)))
    types = ["float", "double", "int", "uchar", "short", "uint", "float32", "int8", "list uchar int", "weird"]
    props = draw(
        st.lists(st.tuples(st.sampled_from(types), st.sampled_from(["x", "y", "z", "nx", "red", "X"])), max_size=6)
    )
    lines = ["ply", f"format {fmt} 1.0", *draw(st.lists(st.sampled_from(["comment units mm", "obj_info units m"])))]
    lines.append(f"element vertex {count}")
    lines += [f"property {t} {n}" for t, n in props]
    if draw(st.booleans()):
        lines += ["element face 2", "property list uchar int vertex_indices"]
    lines.append("end_header")
    body = draw(st.binary(max_size=1500))
    if fmt == "ascii" and draw(st.booleans()):
        body = draw(tables()).encode()
    return ("\n".join(lines) + "\n").encode() + body


@st.composite
def pcd_headers(draw):
    n = draw(st.one_of(st.integers(0, 60), st.integers(-3, 2**34)))
    nf = draw(st.integers(1, 5))
    names = draw(st.lists(st.sampled_from(["x", "y", "z", "rgb", "_", "intensity"]), min_size=nf, max_size=nf))
    sizes = draw(st.lists(st.sampled_from(["1", "2", "4", "8", "3", "0", "-1", "a"]), min_size=nf, max_size=nf + 1))
    types = draw(st.lists(st.sampled_from(["F", "I", "U", "X", "f"]), min_size=nf, max_size=nf))
    counts = draw(st.lists(st.sampled_from(["1", "2", "0", "3"]), min_size=nf, max_size=nf))
    mode = draw(st.sampled_from(["ascii", "binary", "binary_compressed", "zip", ""]))
    lines = [
        "# .PCD v0.7",
        "VERSION 0.7",
        "FIELDS " + " ".join(names),
        "SIZE " + " ".join(sizes),
        "TYPE " + " ".join(types),
        "COUNT " + " ".join(counts),
        f"WIDTH {n}",
        "HEIGHT 1",
        f"POINTS {n}",
        f"DATA {mode}",
    ]
    drop = draw(st.sets(st.integers(0, len(lines) - 1), max_size=2))
    lines = [ln for i, ln in enumerate(lines) if i not in drop]
    if mode == "binary_compressed" and draw(st.booleans()):
        payload = draw(st.binary(max_size=600))
        body = struct.pack("<II", draw(st.integers(0, 2000)), draw(st.integers(0, 5000))) + payload
    elif mode == "ascii" and draw(st.booleans()):
        body = draw(tables()).encode()
    else:
        body = draw(st.binary(max_size=1500))
    return ("\n".join(lines) + "\n").encode() + body


@st.composite
def las_headers(draw):
    fields = {
        "major": draw(st.sampled_from([1, 1, 1, 0, 2, 255])),
        "minor": draw(st.sampled_from([0, 1, 2, 3, 4, 5, 11])),
        "header_size": draw(st.one_of(st.sampled_from([227, 235, 375, 0, 100]), st.integers(0, 65535))),
        "offset": draw(st.one_of(st.sampled_from([227, 235, 375, 400]), st.integers(0, 2**32 - 1))),
        "n_vlrs": draw(st.one_of(st.integers(0, 3), st.integers(0, 2**32 - 1))),
        "fmt": draw(st.one_of(st.integers(0, 10), st.sampled_from([0x80, 0x83, 0x40, 42]), st.integers(0, 255))),
        "rec_len": draw(st.one_of(st.sampled_from([20, 26, 28, 34, 30]), st.integers(0, 65535))),
        "count": draw(st.one_of(st.integers(0, 40), st.integers(0, 2**32 - 1))),
        "tail": draw(st.binary(max_size=1500)),
    }
    return fields


@st.composite
def npy_headers(draw):
    magic = draw(st.sampled_from([b"\x93NUMPY", b"\x93NUMPX", b"\x93NUMP"]))
    version = bytes(draw(st.sampled_from([(1, 0), (2, 0), (3, 0), (9, 9)])))
    descr = draw(
        st.sampled_from(
            ["<f8", "<f4", "<i4", "|u1", "|b1", "<c16", "|O", "<U3", "[('x','<f8'),('y','<f8'),('z','<f8')]", "zz"]
        )
    )
    shape = draw(st.sampled_from(["(20, 3)", "(3,)", "(0, 3)", "(10, 3, 2)", "(-1, 3)", "(2**40, 3)", "()", "(12, 5)"]))
    text = f"{{'descr': {descr!r}, 'fortran_order': {draw(st.booleans())}, 'shape': {shape}, }}"
    if draw(st.booleans()):
        text = draw(st.text(max_size=80))
    hb = text.encode("utf-8", "replace")
    hb += b" " * (-(len(hb) + 11) % 64) + b"\n"
    size = struct.pack("<H", len(hb)) if version[0] == 1 else struct.pack("<I", len(hb))
    if draw(st.booleans()):
        size = struct.pack("<I", draw(st.integers(0, 2**32 - 1)))[: len(size)]
    return magic + version + size + hb + draw(st.binary(max_size=800))


def _valid(fmt: str, where: Path, seed: int = 0) -> bytes:
    p = where / f"valid_{seed}.{fmt}"
    if not p.exists():
        I.write_cloud(p, I.root_points(seed=seed)[:80])
    return p.read_bytes()


@st.composite
def mutations(draw, where):
    """A valid file of some format with a few random bytes flipped, cut or inserted."""
    fmt = draw(st.sampled_from(I.FORMATS))
    data = bytearray(_valid(fmt, where))
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["flip", "cut", "insert", "truncate"]))
        pos = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "flip" and data:
            data[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "cut":
            del data[pos : pos + draw(st.integers(1, 40))]
        elif op == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=20))
        else:
            data = data[:pos]
    return fmt, bytes(data)


@st.composite
def npy_arrays(draw):
    dtype = draw(st.sampled_from(["f8", "f4", "f2", "i1", "i8", "u2", "u8", "?", "c8", ">f8", "<i4"]))
    shape = draw(st.sampled_from([(0, 3), (15, 3), (40, 3), (12, 2), (12, 7), (30,), (5, 3, 2), (11, 3)]))
    arr = np.asarray(draw(st.lists(numbers, min_size=int(np.prod(shape)), max_size=int(np.prod(shape)))))
    with np.errstate(all="ignore"):
        try:
            arr = arr.astype(dtype)
        except (OverflowError, ValueError):
            arr = arr.astype("f8")
    return arr.reshape(shape) if arr.size else np.zeros(shape, dtype=dtype)


@st.composite
def rsml_docs(draw):
    def coord():
        return draw(st.sampled_from(["0", "1.5", "-3", "nan", "inf", "1e308", "x", ""]))

    roots = []
    for k in range(draw(st.integers(0, 4))):
        pts = "".join(f'<point x="{coord()}" y="{coord()}" z="{coord()}"/>' for _ in range(draw(st.integers(0, 4))))
        parent = draw(st.sampled_from(["", f'<properties><parent-id value="{draw(st.integers(0, 4))}"/></properties>']))
        pn = draw(st.sampled_from(["", f'<properties><parent-node value="{draw(st.integers(-2, 9))}"/></properties>']))
        fn = draw(
            st.sampled_from(
                ["", f'<functions><function name="diameter"><sample value="{coord()}"/></function></functions>']
            )
        )
        roots.append(f'<root id="{k}">{parent}{pn}<geometry><polyline>{pts}</polyline></geometry>{fn}</root>')
    body = "".join(roots)
    if draw(st.booleans()) and len(roots) > 1:  # nest one inside another
        body = roots[0].replace("</root>", roots[1] + "</root>", 1) + "".join(roots[2:])
    unit = draw(st.sampled_from(["<unit>mm</unit>", "<unit>pixel</unit><resolution>300</resolution>", ""]))
    doc = f"<rsml><metadata>{unit}</metadata><scene><plant>{body}</plant></scene></rsml>"
    if draw(st.booleans()):
        cut = draw(st.integers(0, len(doc)))
        doc = doc[:cut]
    return doc


# --------------------------------------------------------------------------- the properties


def _file(where: Path, name: str, data: bytes) -> Path:
    p = where / name
    p.write_bytes(data)
    return p


def _props(n, run):
    """The property tests, with ``n`` examples each, counted under ``run``."""

    @fuzz(n)
    @given(ext=st.sampled_from(EXTS), data=st.binary(max_size=3000))
    def random_bytes(where, ext, data):
        check_read(_file(where, f"random.{ext}", data), (run, "random bytes"))

    @fuzz(n)
    @given(data=ply_headers())
    def ply(where, data):
        check_read(_file(where, "h.ply", data), (run, "PLY headers"))

    @fuzz(n)
    @given(data=pcd_headers())
    def pcd(where, data):
        check_read(_file(where, "h.pcd", data), (run, "PCD headers"))

    @fuzz(n)
    @given(spec=las_headers(), ext=st.sampled_from(["las", "laz"]))
    def las(where, spec, ext):
        check_read(I.las_header(where / f"h.{ext}", **spec), (run, "LAS headers"))

    @fuzz(n)
    @given(data=npy_headers())
    def npy(where, data):
        check_read(_file(where, "h.npy", data), (run, "NPY headers"))

    @fuzz(n)
    @given(text=tables(), ext=st.sampled_from(["xyz", "txt", "csv", "pts"]))
    def text(where, text, ext):
        check_read(_file(where, f"t.{ext}", text.encode()), (run, "numeric tables"))

    @fuzz(n)
    @given(text=tables(clean=True), ext=st.sampled_from(["xyz", "txt", "csv", "pts"]))
    def clean_text(where, text, ext):
        check_read(_file(where, f"c.{ext}", text.encode()), (run, "clean numeric tables"))

    @fuzz(n)
    @given(arr=npy_arrays())
    def arrays(where, arr):
        p = where / "a.npy"
        np.save(p, arr)
        check_read(p, (run, "numeric arrays"))

    @fuzz(n)
    @given(data=st.data())
    def mutated(where, data):
        fmt, blob = data.draw(mutations(where))
        check_read(_file(where, f"m.{fmt}", blob), (run, "mutated valid files"))

    @fuzz(n)
    @given(doc=rsml_docs())
    def rsml(where, doc):
        check_read(_file(where, "r.rsml", doc.encode()), (run, "RSML"), rsml=True)

    return [random_bytes, ply, pcd, las, npy, text, clean_text, arrays, mutated, rsml]


_FAST = _props(FAST, "fast")
_SLOW = _props(SLOW, "slow")


@pytest.mark.parametrize("prop", _FAST, ids=[p.__name__ for p in _FAST])
def test_readers_fuzz(prop, where):
    prop(where)


@pytest.mark.slow
@pytest.mark.parametrize("prop", _SLOW, ids=[p.__name__ for p in _SLOW])
def test_readers_fuzz_long(prop, where):
    prop(where)


def _report(run: str) -> int:
    counts = {k: v for (r, k), v in COUNTS.items() if r == run}
    outcomes = {k: v for (r, k), v in OUTCOMES.items() if r == run}
    print(f"\nfuzzed files ({run}): {counts}, total {sum(counts.values())}; outcomes {outcomes}")
    return sum(counts.values())


def test_fuzz_counts(request):
    # all nine generators ran in this session: 9 x FAST files (pytest -s shows the counts)
    ran = {i.name for i in request.session.items if i.name.startswith("test_readers_fuzz[")}
    if len(ran) == len(_FAST):
        assert _report("fast") == len(_FAST) * FAST


@pytest.mark.slow
def test_fuzz_counts_long(request):
    ran = {i.name for i in request.session.items if i.name.startswith("test_readers_fuzz_long[")}
    if len(ran) == len(_SLOW):
        assert _report("slow") == len(_SLOW) * SLOW >= 2000
