"""Interruptions and concurrency (issue 14): Ctrl-C, two processes, a closed pipe, a write
that fails half-way, a file that takes too long.

Ctrl-C is sent as a terminal sends it, to the whole process group (``os.killpg``), so the
workers of ``rootscope traits`` get it too. The slow file is ``slow_pcd``: a 1 MB PCD whose
pure-Python decompression takes seconds, long enough to interrupt at leisure; the small
scans before it finish first, and the progress bar on stderr says when.
"""

from __future__ import annotations

import csv
import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import reliability_inputs as I

from rootscope.cli import main

SRC = str(Path(__file__).resolve().parents[2] / "src")
ENV = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
OUTPUT_SUFFIXES = (".rsml", ".skeleton.ply", ".traits.json", ".roots.csv", ".png")


def _as_a_foreground_job() -> None:
    # A job a terminal runs takes Ctrl-C; a test run started in the background of a
    # non-interactive shell (``nohup make test &``) ignores SIGINT, and a child inherits
    # an ignored signal across exec, so without this the Ctrl-C below would never arrive.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(args, cwd):
    return subprocess.Popen(
        [sys.executable, "-m", "rootscope", *map(str, args)],
        cwd=cwd,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,  # its own process group, as a shell job is
        preexec_fn=_as_a_foreground_job,  # the test starts it from its one thread
    )


def _wait_for(proc, text: str, timeout: float = 60.0) -> str:
    """Read the process's stderr until ``text`` appears; return what was read."""
    fd = proc.stderr.fileno()
    fl = fcntl.fcntl(fd, fcntl.F_GETFL)
    fcntl.fcntl(fd, fcntl.F_SETFL, fl | os.O_NONBLOCK)
    seen = b""
    t0 = time.monotonic()
    while text.encode() not in seen:
        if proc.poll() is not None or time.monotonic() - t0 > timeout:
            raise AssertionError(f"never saw {text!r}: {seen.decode(errors='replace')}")
        try:
            chunk = os.read(fd, 65536)
        except BlockingIOError:
            chunk = b""
        seen += chunk
        if not chunk:
            time.sleep(0.05)
    fcntl.fcntl(fd, fcntl.F_SETFL, fl)
    return seen.decode(errors="replace")


def _ctrl_c(proc, before: str = ""):
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    return proc.returncode, out.decode(errors="replace"), before + err.decode(errors="replace")


def _assert_no_leftovers(d: Path):
    left = [p for p in d.rglob("*") if p.name.endswith((".tmp", ".partial", ".lock"))]
    assert not left, left


def _assert_sets_complete(out: Path) -> set:
    stems: dict = {}
    for p in out.iterdir():
        for suf in OUTPUT_SUFFIXES:
            if p.name.endswith(suf):
                stems.setdefault(p.name[: -len(suf)], set()).add(suf)
    for stem, sufs in stems.items():
        assert sufs == set(OUTPUT_SUFFIXES), (stem, sufs)
    return set(stems)


@pytest.fixture
def scans(tmp_path):
    small = [I.write_cloud(tmp_path / f"s{k}.ply", I.root_points(seed=k)) for k in range(2)]
    return small, I.slow_pcd(tmp_path / "slow.pcd", 12_000_000)


def test_ctrl_c_in_traits_writes_the_finished_rows(scans, tmp_path):
    small, slow = scans
    proc = _start(["traits", *small, slow, slow, "--out", tmp_path / "t.csv", "--workers", "2"], tmp_path)
    before = _wait_for(proc, "2/4")
    rc, out, err = _ctrl_c(proc, before)
    assert rc == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert "interrupted: 2 of 4 files were not finished; the finished rows are in" in err
    with open(tmp_path / "t.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert sorted(Path(r["file"]).name for r in rows) == ["s0.ply", "s1.ply"]
    _assert_no_leftovers(tmp_path)


def test_ctrl_c_in_traits_in_one_process(scans, tmp_path):
    small, slow = scans
    proc = _start(["traits", small[0], slow, "--out", tmp_path / "t.csv", "--workers", "1"], tmp_path)
    rc, out, err = _ctrl_c(proc, _wait_for(proc, "1/2"))
    assert rc == 130 and "Traceback" not in err
    assert "1 of 2 files were not finished" in err and "wrote 1 row to" in out
    _assert_no_leftovers(tmp_path)


def test_ctrl_c_in_skeleton_leaves_whole_sets_only(scans, tmp_path):
    small, slow = scans
    proc = _start(["skeleton", *small, slow, "--out", tmp_path / "out"], tmp_path)
    rc, out, err = _ctrl_c(proc, _wait_for(proc, "2/3"))
    assert rc == 130 and "Traceback" not in err
    assert "interrupted: 2 scans of 3 written (each complete), 1 not written" in err
    assert _assert_sets_complete(tmp_path / "out") == {"s0", "s1"}
    _assert_no_leftovers(tmp_path)


def test_a_second_process_on_the_same_out_refuses(scans, tmp_path):
    small, slow = scans
    first = _start(["skeleton", slow, "--out", tmp_path / "out"], tmp_path)
    t0 = time.monotonic()
    while not (tmp_path / "out" / ".rootscope.lock").exists():
        assert first.poll() is None and time.monotonic() - t0 < 60
        time.sleep(0.05)
    second = subprocess.run(
        [sys.executable, "-m", "rootscope", "skeleton", small[0], "--out", tmp_path / "out"],
        env=ENV,
        capture_output=True,
        text=True,
    )
    assert second.returncode == 2
    assert second.stderr.strip().splitlines() == [
        f"rootscope: error: {tmp_path / 'out'}: another rootscope process (pid {first.pid}) is writing this "
        "output; wait for it to finish or choose another --out"
    ]
    rc, _, err = _ctrl_c(first)
    assert rc == 130 and "Traceback" not in err
    assert not (tmp_path / "out").exists()  # the first one wrote nothing: no empty folder
    _assert_no_leftovers(tmp_path)


def test_a_closed_pipe_ends_quietly(tmp_path):
    qa = tmp_path / "qa"
    qa.mkdir()
    (qa / "stats.json").write_text(json.dumps({f"key_{i}": list(range(20)) for i in range(5000)}))
    proc = subprocess.Popen(
        [sys.executable, "-m", "rootscope", "qa", "stats", qa, "--json"],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.readline()  # `| head -1`
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert err == "" and proc.returncode in (0, 141)


# --------------------------------------------------------------------------- in one process


@pytest.fixture
def one_scan(tmp_path):
    return I.write_cloud(tmp_path / "scan.ply", I.root_points())


@pytest.mark.parametrize("where", ["in this process", "in the drawing process"])
def test_ctrl_c_while_writing_leaves_no_file_of_the_scan(where, one_scan, tmp_path, capsys, monkeypatch):
    import rootscope.drawer as drawer
    import rootscope.render as render

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    # the picture is the last of the five: drawn here, or waited for from the drawing process
    # (which starts for a scan of at least the contraction's budget of points)
    budget = []
    if where == "in this process":
        monkeypatch.setenv("ROOTSCOPE_DRAW_IN_PROCESS", "1")
        monkeypatch.setattr(render, "render_tree_png", interrupted)
    else:
        monkeypatch.setattr(drawer.Drawer, "_wait", interrupted)
        budget = ["--target-points", "1000"]
    assert main(["skeleton", str(one_scan), "--out", str(tmp_path / "out"), *budget]) == 130
    err = capsys.readouterr().err
    assert "interrupted: 0 scans of 1 written" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
    _assert_no_leftovers(tmp_path)


def test_a_write_that_fails_half_way_leaves_no_file_of_the_scan(one_scan, tmp_path, capsys, monkeypatch):
    real = os.replace
    calls = []

    def failing(src, dst):  # the third file's move into place fails: the two before are taken back
        if not str(src).endswith(".tmp"):
            calls.append(dst)
            if len(calls) == 3:
                raise OSError(28, "No space left on device", str(dst))
        return real(src, dst)

    import rootscope.io.writers as writers

    monkeypatch.setattr(writers.os, "replace", failing)
    assert main(["skeleton", str(one_scan), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rootscope: error: ") and "No space left on device" in err
    assert not (tmp_path / "out").exists() or not [p for p in (tmp_path / "out").iterdir()]
    _assert_no_leftovers(tmp_path)


def test_a_file_that_takes_too_long_is_given_up(one_scan, tmp_path, capsys):
    slow = I.slow_pcd(tmp_path / "slow.pcd", 12_000_000)
    args = ["traits", one_scan, slow, "--out", tmp_path / "t.csv", "--workers", "1", "--timeout", "1"]
    t0 = time.monotonic()
    assert main([str(a) for a in args]) == 2
    assert time.monotonic() - t0 < 30
    out, err = capsys.readouterr()
    assert "slow.pcd: gave up after 1 s (--timeout)" in err and "wrote 1 row" in out
    _assert_no_leftovers(tmp_path)


def test_skeleton_gives_up_on_a_slow_file_and_writes_the_others(one_scan, tmp_path, capsys):
    slow = I.slow_pcd(tmp_path / "slow.pcd", 12_000_000)
    assert main(["skeleton", str(slow), str(one_scan), "--out", str(tmp_path / "out"), "--timeout", "1"]) == 2
    err = capsys.readouterr().err
    assert "slow.pcd: gave up after 1 s (--timeout)" in err and "Traceback" not in err
    assert _assert_sets_complete(tmp_path / "out") == {"scan"}
    _assert_no_leftovers(tmp_path)
