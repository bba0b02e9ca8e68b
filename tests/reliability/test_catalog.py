"""The catalog of issue 14: bad input, edge input, units, as a new user would try them.

Each case builds its input in ``tmp_path`` and runs the real command line in-process
(``rootscope.cli.main``); every case asserts the exit status, what rootscope says, that
no traceback reached the user and that no partial output exists: no temporary file, no
half set of a scan's five outputs, no output folder or CSV where nothing succeeded.

``kind`` sorts the cases for the closing note: ``error`` (one clear line
``rootscope: error: FILE: problem``, non-zero exit), ``warning`` (a result, and a
``rootscope: warning:`` or note line that says what is off), ``works`` (what used to fail
or mislead now simply works). The interrupt and two-process cases are in
``test_interrupts.py``, the reader fuzzing in ``test_fuzz_readers.py``.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import reliability_inputs as I

from rootscope.cli import main
from rootscope.io.writers import output_lock

OUTPUT_SUFFIXES = (".rsml", ".skeleton.ply", ".traits.json", ".roots.csv", ".png")


@dataclass
class Case:
    id: str
    kind: str  # error | warning | works
    argv: Callable  # tmp_path -> the command line (it writes the inputs)
    rc: int
    says: tuple = ()  # substrings of what rootscope printed (stderr + stdout)
    not_says: tuple = ()
    outputs: str = "none"  # none: no output exists; complete: each scan's set is whole; csv: the CSV exists
    check: Callable | None = None  # (tmp_path, stdout, stderr) -> None, more assertions
    one_line: bool = True  # an error case prints exactly one line


def _sk(tmp, *files, extra=()):
    return ["skeleton", *files, "--out", tmp / "out", *extra]


def _tr(tmp, *files, extra=()):
    return ["traits", *files, "--out", tmp / "t.csv", *extra]


def _cloud(tmp, name="scan.ply", pts=None, units="mm", **kw):
    p = tmp / name
    p.parent.mkdir(parents=True, exist_ok=True)
    return I.write_cloud(p, I.root_points(**kw) if pts is None else pts, units)


def _rows(tmp, name="t.csv"):
    with open(tmp / name, newline="") as f:
        return list(csv.DictReader(f))


def _traits_json(tmp, stem):
    return json.loads((tmp / "out" / f"{stem}.traits.json").read_text())


CASES: list = []


def case(*args, **kw):
    CASES.append(Case(*args, **kw))


# --------------------------------------------------------------------------- every format, four bad files

_MSG = {"empty": "file is empty (0 bytes)"}
for fmt in I.FORMATS:
    case(f"{fmt}-zero-bytes", "error", lambda t, f=fmt: _sk(t, _touch(t / f"zero.{f}")), 2, (_MSG["empty"],))
    case(
        f"{fmt}-random-bytes",
        "error",
        lambda t, f=fmt: _sk(t, I.garbage(t / f"junk.{f}", seed=len(f))),
        2,
        (f"junk.{fmt}: ",),
    )
    case(
        f"{fmt}-truncated",
        "error",
        lambda t, f=fmt: _sk(t, I.truncated_cloud(t / f"cut.{f}")),
        2,
        (f"cut.{fmt}: ",),
    )
    case(
        f"{fmt}-no-points",
        "error",
        lambda t, f=fmt: _sk(t, I.empty_cloud(t / f"none.{f}")),
        2,
        ("file contains no points",),
    )


def _touch(p: Path) -> Path:
    p.write_bytes(b"")
    return p


# --------------------------------------------------------------------------- degenerate clouds


def _xyz(t, name, lines):
    p = t / name
    p.write_text("\n".join(lines) + "\n")
    return p


case("nan-coordinate", "error", lambda t: _sk(t, _xyz(t, "nan.xyz", ["1 2 3"] * 20 + ["nan 1 2"])), 2, ("1 NaN",))
case(
    "inf-coordinate", "error", lambda t: _sk(t, _xyz(t, "inf.xyz", ["1 2 3", "4 5 6"] * 10 + ["inf 1 2"])), 2, ("inf",)
)
case(
    "five-points",
    "error",
    lambda t: _sk(t, _xyz(t, "few.xyz", [f"{i} {2 * i} {i % 3}" for i in range(5)])),
    2,
    ("only 5 points",),
)
case("coincident", "error", lambda t: _sk(t, _xyz(t, "same.xyz", ["1 1 1"] * 50)), 2, ("coincident",))
case(
    "collinear",
    "error",
    lambda t: _sk(t, _xyz(t, "line.xyz", [f"{i} {2 * i} {3 * i}" for i in range(50)])),
    2,
    ("collinear",),
)
case("text-two-columns", "error", lambda t: _sk(t, _xyz(t, "two.csv", ["1,2"] * 30)), 2, ("two.csv: ",))
case(
    "text-words", "error", lambda t: _sk(t, _xyz(t, "words.txt", ["hello world"] * 5)), 2, ("file contains no points",)
)
case(
    "npy-two-columns",
    "error",
    lambda t: _sk(t, _save(t / "two.npy", np.zeros((30, 2)))),
    2,
    ("expected (N, 3)",),
)
case(
    "npy-random-bytes-no-pickle-hint",
    "error",
    lambda t: _sk(t, I.garbage(t / "rand.npy", seed=7)),
    2,
    ("not a .npy file",),
    not_says=("allow_pickle", "pickle.load"),
)
case(
    "npy-object-array",
    "error",
    lambda t: _sk(t, _save(t / "obj.npy", np.array([{"a": 1}] * 20, dtype=object), allow_pickle=True)),
    2,
    ("holds Python objects",),
    not_says=("allow_pickle",),
)


def _save(p, arr, **kw):
    np.save(p, arr, **kw)
    return p


# --------------------------------------------------------------------------- LAS headers (the hang of issue 14)

case(
    "las-lasf-random-393-bytes-no-hang",
    "error",
    lambda t: _sk(t, I.lasf_garbage(t / "hang.las")),
    2,
    ("version 15.11",),
)
case(
    "las-2-billion-vlrs",
    "error",
    lambda t: _sk(t, I.las_header(t / "v.las", n_vlrs=2_000_000_000)),
    2,
    ("VLRs cannot fit",),
)
case(
    "las-offset-past-end", "error", lambda t: _sk(t, I.las_header(t / "o.las", offset=10**9)), 2, ("point data offset",)
)
case(
    "las-count-past-end",
    "error",
    lambda t: _sk(t, I.las_header(t / "c.las", count=10**9)),
    2,
    ("header says 1000000000 points",),
)
case(
    "las-bad-point-format",
    "error",
    lambda t: _sk(t, I.las_header(t / "f.las", fmt=42)),
    2,
    ("unknown point format 42",),
)
case("las-short-records", "error", lambda t: _sk(t, I.las_header(t / "r.las", rec_len=3)), 2, ("record length 3",))
case(
    "las-small-header-size",
    "error",
    lambda t: _sk(t, I.las_header(t / "h.las", header_size=100)),
    2,
    ("header size 100",),
)
case(
    "laz-absurd-count",
    "error",
    lambda t: _sk(t, I.las_header(t / "z.laz", fmt=0x80, count=10**9, tail=b"x" * 50)),
    2,
    ("compressed data",),
)

# --------------------------------------------------------------------------- files and names


def _fifo(t):
    p = t / "pipe.xyz"
    os.mkfifo(p)
    return p


def _empty_dir(t):
    d = t / "nothing"
    d.mkdir()
    (d / "notes.md").write_text("no scans here\n")
    return d


case(
    "missing-file", "error", lambda t: _sk(t, t / "does_not_exist.ply"), 2, ("does_not_exist.ply: file does not exist",)
)
case(
    "unknown-extension",
    "error",
    lambda t: _sk(t, _xyz(t, "scan.obj", ["v 1 2 3"])),
    2,
    ("unknown file extension .obj",),
)
case("no-extension", "error", lambda t: _sk(t, _xyz(t, "scan", ["1 2 3"] * 20)), 2, ("unknown file extension (none)",))
case("fifo-does-not-block", "error", lambda t: _sk(t, _fifo(t)), 2, ("is not a regular file",))
case("folder-without-scans", "error", lambda t: _sk(t, _empty_dir(t)), 2, ("no point cloud files in this folder",))
case(
    "non-utf8-file-name",
    "works",
    lambda t: _sk(t, _cloud(t, os.fsdecode(b"scan\xff.ply"))),
    0,
    ("scan\\xff.ply: 4 roots",),
    outputs="complete",
    check=lambda t, o, e: _assert_stems(t, {os.fsdecode(b"scan\xff")}),
)
case("file-name-with-spaces", "works", lambda t: _tr(t, _cloud(t, "my scan 1.ply")), 0, ("wrote 1 row",), outputs="csv")
case("upper-case-extension", "works", lambda t: _tr(t, _cloud(t, "SCAN.PLY")), 0, ("wrote 1 row",), outputs="csv")


def _assert_stems(t, stems):
    assert {p.name.split(".")[0] for p in (t / "out").iterdir()} == stems


# --------------------------------------------------------------------------- options

for cid, argv, says in [
    (
        "workers-negative",
        lambda t: _tr(t, _cloud(t), extra=["--workers", "-3"]),
        "argument --workers: must be at least 1",
    ),
    ("workers-zero", lambda t: _tr(t, _cloud(t), extra=["--workers", "0"]), "argument --workers: must be at least 1"),
    ("workers-word", lambda t: _tr(t, _cloud(t), extra=["--workers", "two"]), "expected a whole number"),
    ("resolution-negative", lambda t: _sk(t, _cloud(t), extra=["--resolution", "-1"]), "must be a positive number"),
    ("resolution-zero", lambda t: _sk(t, _cloud(t), extra=["--resolution", "0"]), "must be a positive number"),
    ("resolution-nan", lambda t: _sk(t, _cloud(t), extra=["--resolution", "nan"]), "must be a positive number"),
    ("timeout-zero", lambda t: _sk(t, _cloud(t), extra=["--timeout", "0"]), "must be a positive number"),
    ("units-parsec", lambda t: _sk(t, _cloud(t), extra=["--units", "parsec"]), "invalid choice: 'parsec'"),
    ("method-unknown", lambda t: _sk(t, _cloud(t), extra=["--method", "magic"]), "invalid choice: 'magic'"),
    ("up-two-numbers", lambda t: _sk(t, _cloud(t), extra=["--up", "1,2"]), "expected three numbers"),
    ("base-point-two-numbers", lambda t: _sk(t, _cloud(t), extra=["--base-point", "1,2"]), "expected three numbers"),
    ("units-out-unknown", lambda t: _tr(t, _cloud(t), extra=["--units-out", "inch"]), "invalid choice: 'inch'"),
]:
    case(cid, "error", argv, 2, (says, "rootscope: error: "))

case(
    "target-points-5",
    "error",
    lambda t: _sk(t, _cloud(t), extra=["--target-points", "5"]),
    2,
    ("--target-points must be at least",),
)
case(
    "min-root-length-negative",
    "error",
    lambda t: _sk(t, _cloud(t), extra=["--min-root-length", "-1"]),
    2,
    ("must not be negative",),
)
case("up-zero", "error", lambda t: _sk(t, _cloud(t), extra=["--up", "0,0,0"]), 2, ("--up must be a non-zero 3-vector",))
case(
    "base-point-far-outside",
    "error",
    lambda t: _sk(t, _cloud(t), extra=["--base-point", "1e9,0,0"]),
    2,
    ("outside the cloud's bounding box",),
)
case(
    "base-point-nan",
    "error",
    lambda t: _sk(t, _cloud(t), extra=["--base-point", "nan,0,0"]),
    2,
    ("--base-point must be three finite numbers",),
)
case(
    "base-point-near-the-top-works",
    "works",
    lambda t: _tr(t, _cloud(t), extra=["--base-point", "0,0,5"]),
    0,
    ("wrote 1 row",),
    outputs="csv",
)

# --------------------------------------------------------------------------- where the output goes


def _file(t, name="taken"):
    p = t / name
    p.write_text("a file, not a folder\n")
    return p


def _locked(t, target, argv):
    # a second process's view: the output is held by another rootscope run
    lock = output_lock(target)
    lock.__enter__()
    _HELD.append(lock)
    return argv


_HELD: list = []
_MONKEYPATCH: list = [None]

case("out-is-a-file", "error", lambda t: ["skeleton", _cloud(t), "--out", _file(t)], 2, ("exists and is not a folder",))
case(
    "traits-out-in-missing-folder-checked-first",
    "error",
    lambda t: ["traits", _cloud(t), "--out", t / "no" / "such" / "t.csv"],
    2,
    ("folder does not exist",),
    not_says=("wrote",),
)
case("traits-out-is-a-folder", "error", lambda t: ["traits", _cloud(t), "--out", t], 2, ("is a folder",))
case(
    "evaluate-json-in-missing-folder-checked-first",
    "error",
    lambda t: ["evaluate", "skeleton", t / "no_dataset", "--json", t / "no" / "r.json"],
    2,
    ("r.json: cannot write: folder does not exist",),
)
case(
    "evaluate-markdown-in-missing-folder-checked-first",
    "error",
    lambda t: ["evaluate", "skeleton", t / "no_dataset", "--json", t / "r.json", "--markdown", t / "no" / "r.md"],
    2,
    ("r.md: cannot write: folder does not exist",),
)
case(
    "evaluate-plots-under-a-file",
    "error",
    lambda t: ["evaluate", "skeleton", t / "x", "--json", t / "r.json", "--plots", _file(t) / "plots"],
    2,
    ("cannot create output folder",),
)
case(
    "evaluate-vqa-json-checked-before-the-model",
    "error",
    lambda t: ["evaluate", "vqa", t / "qa", "--json", t / "no" / "v.json"],
    2,
    ("v.json: cannot write: folder does not exist",),
)
case(
    "skeleton-out-locked-by-another-process",
    "error",
    lambda t: _locked(t, _mkdir(t / "out"), _sk(t, _cloud(t))),
    2,
    ("another rootscope process (pid", "out: "),
    outputs="any",
    check=lambda t, o, e: _assert_no_stems(t),
)
case(
    "traits-csv-locked-by-another-process",
    "error",
    lambda t: _locked(t, t / "t.csv", _tr(t, _cloud(t))),
    2,
    ("another rootscope process (pid",),
)


def _mkdir(p):
    p.mkdir(parents=True, exist_ok=True)
    return p


def _assert_no_stems(t):
    assert not [p for p in (t / "out").iterdir() if p.name.endswith(OUTPUT_SUFFIXES)]


# --------------------------------------------------------------------------- what used to be a traceback


def _dups(t):
    pts = I.root_points()
    return _cloud(t, "dup.ply", np.vstack([pts, pts[:5]]))


case("five-duplicate-points", "works", lambda t: _sk(t, _dups(t)), 0, ("dup.ply: 4 roots",), outputs="complete")
case(
    "duplicates-with-lbc",
    "works",
    lambda t: _tr(t, _dups(t), extra=["--method", "lbc"]),
    0,
    ("wrote 1 row",),
    outputs="csv",
)
case(
    "rounded-to-a-grid",
    "works",
    lambda t: _tr(t, _cloud(t, "grid.ply", np.round(I.root_points(), 1))),
    0,
    ("wrote 1 row",),
    outputs="csv",
    check=lambda t, o, e: _assert_rows(t, root_count="4"),
)
case(
    "integer-npy",
    "works",
    lambda t: _tr(t, _save(t / "int.npy", np.round(I.root_points() * 10).astype(np.int32))),
    0,
    ("wrote 1 row",),
    outputs="csv",
)


def _decimal_comma(t, name, sep, header=True):
    p = t / name
    lines = ([sep.join("xyz")] if header else []) + [
        sep.join(f"{v:.4f}".replace(".", ",") for v in r) for r in I.root_points()
    ]
    p.write_text("\n".join(lines) + "\n")
    return p


case(
    "semicolon-csv-decimal-comma",
    "works",
    lambda t: _tr(t, _decimal_comma(t, "semi.csv", ";")),
    0,
    ("wrote 1 row",),
    outputs="csv",
    check=lambda t, o, e: _assert_rows(t, root_count="4"),
)
case(
    "blank-separated-decimal-comma",
    "works",
    lambda t: _tr(t, _decimal_comma(t, "blank.txt", " ", header=False)),
    0,
    ("wrote 1 row",),
    outputs="csv",
)


def _assert_rows(t, **want):
    rows = _rows(t)
    for k, v in want.items():
        assert [r[k] for r in rows] == ([v] if not isinstance(v, list) else v), k


# --------------------------------------------------------------------------- silent wrong results, now said


def _colliding(t):
    return [_cloud(t, "a/scan.ply", seed=1), _cloud(t, "b/scan.ply", seed=2)]


case(
    "batch-same-file-names-kept-apart",
    "warning",
    lambda t: _sk(t, *_colliding(t)),
    0,
    ("2 scans are named 'scan'", "a_scan.*", "b_scan.*"),
    outputs="complete",
    check=lambda t, o, e: _assert_stems(t, {"a_scan", "b_scan"}),
)
case(
    "same-file-twice-processed-once",
    "warning",
    lambda t: _sk(t, _cloud(t), t / "scan.ply"),
    0,
    ("is given more than once",),
    outputs="complete",
    check=lambda t, o, e: _assert_stems(t, {"scan"}),
)


def _folder(t, manifest=False):
    d = t / "scans"
    _cloud(t, "scans/p1/scan.ply", seed=1)
    _cloud(t, "scans/p2/scan.ply", seed=2)
    (d / "p1" / "scan.skeleton.ply").write_bytes(b"not a cloud")  # rootscope's own output: skipped
    (d / "p1" / "notes.txt").write_text("root_count,total_length\n")  # a traits table: skipped
    if manifest:
        (d / "manifest.csv").write_text("plant_id,scan,root_count,n_points,age_days\np1,p1/scan.ply,4,1400,10\n")
    return d


case(
    "skeleton-takes-a-folder",
    "warning",
    lambda t: _sk(t, _folder(t)),
    0,
    ("p1_scan.*", "p2_scan.*"),
    outputs="complete",
    check=lambda t, o, e: _assert_stems(t, {"p1_scan", "p2_scan"}),
)
case(
    "skeleton-takes-a-data-set-folder-by-its-manifest",
    "works",
    lambda t: _sk(t, _folder(t, manifest=True)),
    0,
    ("scan.ply: 4 roots",),
    outputs="complete",
    check=lambda t, o, e: _assert_stems(t, {"scan"}),
)
case(
    "traits-takes-a-folder",
    "works",
    lambda t: _tr(t, _folder(t)),
    0,
    ("wrote 2 rows",),
    outputs="csv",
)


def _mm_file_says_cm(t):
    return _sk(t, _cloud(t, units="mm"), extra=["--units", "cm"])


case(
    "units-option-disagrees-with-the-file",
    "warning",
    _mm_file_says_cm,
    0,
    ("warning: ", "--units cm overrides the file's own 'units mm'", "10 times what the file says"),
    outputs="complete",
)
case(
    "metres-given-as-cm",
    "warning",
    lambda t: _sk(t, _cloud(t, pts=I.root_points() / 1000, units=None), extra=["--units", "cm"]),
    0,
    ("implausible scale", "mean root radius", "really in cm"),
    outputs="complete",
    check=lambda t, o, e: _assert_verdict(t, "scan", "implausible scale"),
)
case(
    "mm-given-as-m",
    "warning",
    lambda t: _tr(t, _cloud(t, units=None), extra=["--units", "m"]),
    0,
    ("implausible scale", "really in m"),
    outputs="csv",
)
case(
    "flat-plane-is-not-root-like",
    "warning",
    lambda t: _sk(t, _cloud(t, "plane.ply", I.plane())),
    0,
    ("warning: ", "plane.ply: not root-like", "median linearity"),
    outputs="complete",
    check=lambda t, o, e: _assert_verdict(t, "plane", "not root-like"),
)
case(
    "fifty-random-points-are-not-a-root",
    "warning",
    lambda t: _sk(t, _cloud(t, "blob.ply", I.blob())),
    0,
    ("blob.ply: not root-like", "times as long as the mean radius"),
    outputs="complete",
    check=lambda t, o, e: _assert_verdict(t, "blob", "not root-like"),
)
case(
    "a-root-system-is-plausible",
    "works",
    lambda t: _sk(t, _cloud(t)),
    0,
    ("scan.ply: 4 roots",),
    not_says=("warning",),
    outputs="complete",
    check=lambda t, o, e: _assert_verdict(t, "scan", "plausible"),
)


def _assert_verdict(t, stem, verdict):
    p = _traits_json(t, stem)["plausibility"]
    assert p["verdict"] == verdict
    assert set(p) >= {"linearity", "coverage", "elongation", "reasons", "root_like", "scale_ok"}


def _mixed_units(t):
    return _tr(
        t,
        _cloud(t, "mm.ply", units="mm"),
        _cloud(t, "cm.ply", pts=I.root_points() / 10, units="cm"),
        extra=["--workers", "1"],
    )


def _assert_one_unit(t, unit):
    rows = _rows(t)
    assert {r["units"] for r in rows} == {unit}
    a, b = (float(r["total_length"]) for r in rows)
    assert a == pytest.approx(b, rel=0.01)  # the same plant, once in mm and once in cm


case(
    "traits-mm-and-cm-rows-converted-to-the-first",
    "warning",
    _mixed_units,
    0,
    ("every length is in mm", "1 row from cm converted"),
    outputs="csv",
    check=lambda t, o, e: _assert_one_unit(t, "mm"),
)
case(
    "traits-units-out",
    "works",
    lambda t: _mixed_units(t) + ["--units-out", "m"],
    0,
    ("every length is in m",),
    outputs="csv",
    check=lambda t, o, e: _assert_one_unit(t, "m"),
)
case(
    "traits-unknown-unit-among-known-refused",
    "error",
    lambda t: _tr(t, _cloud(t, "mm.ply", units="mm"), _cloud(t, "what.ply", units=None), extra=["--workers", "1"]),
    2,
    ("what.ply: its length unit is unknown and the table is in mm",),
    outputs="csv",
    one_line=False,
    check=lambda t, o, e: _assert_rows(t, units="mm"),
)

case(
    "traits-warnings-come-back-from-the-workers",
    "warning",
    lambda t: _tr(t, _cloud(t), _cloud(t, "blob.ply", I.blob()), extra=["--workers", "2"]),
    0,
    ("rootscope: warning: ", "blob.ply: not root-like", "wrote 2 rows"),
    outputs="csv",
)
case(
    "traits-units-option-disagrees-with-the-file",
    "warning",
    lambda t: _tr(t, _cloud(t, units="cm"), extra=["--units", "mm"]),
    0,
    ("--units mm overrides the file's own 'units cm'", "0.1 times what the file says"),
    outputs="csv",
)


def _plant_without_roots(t):
    good = f'<plant id="1" label="full"><root id="1">{I.poly((0, 0, 0), (0, 0, -10))}</root></plant>'
    return _tr(t, I.rsml(t / "half.rsml", good + '<plant id="2" label="empty"/>'))


case(
    "rsml-plant-without-roots-gets-no-row-and-says-so",
    "warning",
    _plant_without_roots,
    0,
    ("plant 'empty' has no roots with points", "wrote 1 row"),
    outputs="csv",
)

# --------------------------------------------------------------------------- RSML

case(
    "rsml-lateral-on-a-two-point-primary",
    "works",
    lambda t: _tr(t, I.two_point_primary(t / "long.rsml")),
    0,
    ("wrote 1 row",),
    outputs="csv",
    check=lambda t, o, e: _assert_total(t, 35.39),
)


def _assert_total(t, total):
    assert float(_rows(t)[0]["total_length"]) == pytest.approx(total)


case(
    "rsml-two-plants-two-rows",
    "works",
    lambda t: _tr(t, I.two_plants(t / "two.rsml")),
    0,
    ("wrote 2 rows",),
    outputs="csv",
    check=lambda t, o, e: _assert_rows(t, plant=["left", "right"], total_length=["10.0", "20.0"]),
)
_P = I.poly((0, 0, 0), (0, 0, -10))
for cid, body, says in [
    (
        "rsml-nan-coordinate",
        f'<plant><root id="1">{I.poly((0, 0, 0), ("nan", 0, -10))}</root></plant>',
        "'nan' is not a finite number",
    ),
    (
        "rsml-inf-coordinate",
        f'<plant><root id="1">{I.poly((0, 0, 0), (0, "inf", -10))}</root></plant>',
        "'inf' is not a finite number",
    ),
    (
        "rsml-nan-diameter",
        f'<plant><root id="1">{_P}<functions><function name="diameter"><sample value="nan"/></function>'
        "</functions></root></plant>",
        "function diameter: a sample is not a finite number",
    ),
    (
        "rsml-parent-cycle",
        '<plant><root id="a"><properties><parent-id value="b"/></properties>' + _P + "</root>"
        '<root id="b"><properties><parent-id value="a"/></properties>' + _P + "</root></plant>",
        "the parent ids form a cycle",
    ),
    (
        "rsml-own-parent",
        '<plant><root id="a"><properties><parent-id value="a"/></properties>' + _P + "</root></plant>",
        "names itself as its parent",
    ),
    (
        "rsml-words-for-coordinates",
        f'<plant><root id="1">{I.poly((0, 0, 0), ("far", 0, -10))}</root></plant>',
        "'far' is not a number",
    ),
    (
        "rsml-point-without-x",
        '<plant><root id="1"><geometry><polyline><point y="1"/></polyline></geometry></root></plant>',
        "no x/y coordinates",
    ),
    ("rsml-no-plant", "", "has no <plant>"),
    ("rsml-no-roots-with-points", '<plant><root id="1"/></plant>', "no roots with points"),
]:
    case(cid, "error", lambda t, b=body: _tr(t, I.rsml(t / "bad.rsml", b)), 2, (says, "bad.rsml: "))
case("rsml-malformed-xml", "error", lambda t: _tr(t, _write(t / "bad.rsml", "<rsml><scene>")), 2, ("malformed XML",))
case("rsml-not-rsml", "error", lambda t: _tr(t, _write(t / "bad.rsml", "<svg/>")), 2, ("not an RSML file",))
case("rsml-random-bytes", "error", lambda t: _tr(t, I.garbage(t / "bad.rsml")), 2, ("bad.rsml: ",))
case("rsml-zero-bytes", "error", lambda t: _tr(t, _write(t / "bad.rsml", "")), 2, ("malformed XML",))


def _write(p, text):
    p.write_text(text)
    return p


# --------------------------------------------------------------------------- the smaller things


def _assert_run_record(t):
    rec = _traits_json(t, "scan")
    assert rec["rootscope_version"] and rec["settings"]["method"] == "wlbc"
    assert rec["settings"]["up"] == [0.0, 0.0, 1.0] and rec["settings"]["clean"]["target_points"] == 20000
    assert rec["resolution"] == pytest.approx(0.05) and rec["settings"]["graph"]["visibility"]["resolution"] == 0.05
    assert rec["seconds"]["read"] > 0  # the reported time includes reading the file
    meta = ET_meta(t / "out" / "scan.rsml")
    assert meta["resolution"] == "1" and float(meta["scanner-resolution"]) == pytest.approx(0.05)


def ET_meta(path):
    import xml.etree.ElementTree as ET

    return {c.tag: c.text for c in ET.parse(path).getroot().find("metadata")}


case(
    "traits-json-records-the-run",
    "works",
    lambda t: _sk(t, _cloud(t), extra=["--resolution", "0.05"]),
    0,
    ("reading included",),
    outputs="complete",
    check=lambda t, o, e: _assert_run_record(t),
)
case(
    "one-root-not-1-roots",
    "works",
    lambda t: _sk(t, _cloud(t, "one.ply", shape="single")),
    0,
    ("one.ply: 1 root, ",),
    not_says=("1 roots",),
    outputs="complete",
)
case(
    "an-input-that-fails-leaves-no-empty-folder",
    "error",
    lambda t: ["skeleton", t / "missing.ply", "--out", t / "new" / "out"],
    2,
    ("file does not exist",),
    check=lambda t, o, e: _assert_absent(t / "new"),
)
case(
    "batch-with-a-bad-file-goes-on",
    "error",
    lambda t: _sk(t, _cloud(t), I.garbage(t / "bad.ply")),
    2,
    ("1 of 2 files failed", "bad.ply: "),
    outputs="complete",
    one_line=False,
    check=lambda t, o, e: _assert_stems(t, {"scan"}),
)


def _assert_absent(p):
    assert not p.exists()


def _large(t):
    import rootscope.cli as cli

    _MONKEYPATCH[0].setattr(cli, "LARGE_SCAN_POINTS", 1000)
    _MONKEYPATCH[0].setattr(cli, "LARGE_FILE_BYTES", 1000)
    return _sk(t, _cloud(t, "big.ply"))


case(
    "a-large-scan-says-so-before-the-long-part",
    "works",
    _large,
    0,
    ("reading ", "big.ply: 1,4", "points; cleaning and downsampling them", "reading included"),
    outputs="complete",
)
for argv, says in [
    (["evaluate", "vqa", "--help"], "(values within 10 %)"),
]:
    case("evaluate-vqa-help-says-10-percent", "works", lambda t, a=argv: a, 0, (says,), not_says=("%%",), outputs="any")


# --------------------------------------------------------------------------- the runner


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_case(c: Case, tmp_path, capsys, monkeypatch):
    _MONKEYPATCH[0] = monkeypatch
    try:
        argv = c.argv(tmp_path)
        argv = [os.fspath(a) for a in argv]
        capsys.readouterr()
        try:
            rc = main(argv)
        except SystemExit as e:  # argparse (errors, --help)
            rc = e.code
        out, err = capsys.readouterr()
    finally:
        while _HELD:
            _HELD.pop().__exit__(None, None, None)
    said = err + out
    assert rc == c.rc, said
    assert "Traceback" not in said and "Error:" not in said.replace("rootscope: error:", "")
    for s in c.says:
        assert s in said, said
    for s in c.not_says:
        assert s not in said, said
    if c.kind == "error":
        errors = [ln for ln in err.splitlines() if ln.startswith("rootscope: error: ")]
        if c.one_line:
            assert err.strip().splitlines() == errors and len(errors) == 1, err
    if c.kind == "warning" and c.rc == 0:
        assert "rootscope: " in err  # a warning or a note says what is off
    _assert_no_partial_output(tmp_path, c.outputs)
    if c.check:
        c.check(tmp_path, out, err)


def _assert_no_partial_output(tmp: Path, outputs: str) -> None:
    leftovers = [p for p in tmp.rglob("*") if p.name.endswith((".tmp", ".partial")) or p.name.endswith(".lock")]
    assert not leftovers, leftovers
    out = tmp / "out"
    if outputs == "none":
        assert not out.exists(), "an output folder exists after a failure"
        assert not (tmp / "t.csv").exists()
    if out.is_dir():  # every scan's set is whole
        stems = {}
        for p in out.iterdir():
            for suf in OUTPUT_SUFFIXES + (".debug.png",):
                if p.name.endswith(suf):
                    stems.setdefault(p.name[: -len(suf)], set()).add(suf)
                    break
        for stem, sufs in stems.items():
            assert set(OUTPUT_SUFFIXES) <= sufs, (stem, sufs)
    if outputs == "complete":
        assert out.is_dir() and any(out.iterdir())
    if outputs == "csv":
        assert (tmp / "t.csv").is_file()


def test_the_catalog_has_the_issue_s_cases():
    kinds = {k: sum(c.kind == k for c in CASES) for k in ("error", "warning", "works")}
    assert len(CASES) == len({c.id for c in CASES})  # no case twice
    assert len(CASES) >= 100 and kinds["warning"] >= 10 and kinds["error"] >= 60, kinds
