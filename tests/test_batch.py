"""rootscope batch: tables equal to `rootscope traits`, failures listed, resume after kill -9, Dask."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rootscope import batch, synthetic
from rootscope.cli import main
from rootscope.io import write_point_cloud_ply
from rootscope.skeleton.config import SkeletonConfig

SRC = str(Path(__file__).resolve().parents[1] / "src")


@pytest.fixture(scope="module")
def scans(tmp_path_factory):
    """Six small scans of four shapes (0.1-0.4 s each), in two folders, two named alike."""
    d = tmp_path_factory.mktemp("scans")
    trees = [synthetic.comb(3), synthetic.comb(4), synthetic.y_shape(), synthetic.single_root(60)]
    paths = []
    for i in range(6):
        sub = d / ("a" if i < 3 else "b")
        sub.mkdir(exist_ok=True)
        pts = synthetic.sample_tube_surface(trees[i % 4], density=2.0, noise=0.03, rng=i)
        path = sub / (f"plant{i}.ply" if i != 4 else "plant0.ply")
        write_point_cloud_ply(pts, path, units="mm")
        paths.append(path)
    return paths


def _corrupt(d: Path) -> dict:
    d.mkdir(exist_ok=True)
    truncated = d / "truncated.ply"
    good = (Path(__file__).resolve().parents[1] / "src/rootscope/data/demo_root.ply").read_bytes()
    truncated.write_bytes(good[: len(good) // 3])
    nan = d / "nan.xyz"
    nan.write_text("0 0 0\n1 nan 2\n" * 20)
    return {"truncated": truncated, "nan": nan}


def run_cli(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def _csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_rows_match_rootscope_traits_to_the_last_digit(scans, tmp_path, capsys):
    scans = [scans[0], scans[1], scans[3], scans[4]]  # four shapes; a/plant0.ply and b/plant0.ply
    rc, _, err = run_cli(["traits", *scans, "--out", tmp_path / "t.csv", "--workers", "2"], capsys)
    assert rc == 0, err
    rc, out, err = run_cli(["batch", *scans, "--out", tmp_path / "b", "--workers", "2", "--quiet"], capsys)
    assert rc == 0, err
    want = {r["file"]: r for r in _csv(tmp_path / "t.csv")}
    got = _csv(tmp_path / "b" / "traits.csv")
    assert [r["file"] for r in got] == [str(p) for p in scans]
    for r in got:
        assert {k: r[k] for k in want[r["file"]]} == want[r["file"]]  # the same text, every digit
    table = pd.read_parquet(tmp_path / "b" / "traits.parquet")
    for col in ("total_length", "longest_root_length", "mean_branching_angle_deg", "root_density"):
        want_col = [float(r[col]) if r[col] else float("nan") for r in got]  # NaN is an empty cell
        np.testing.assert_array_equal(table[col].to_numpy(), np.array(want_col))
    assert len(set(table["scan_id"])) == len(scans)  # a/plant0 and b/plant0 apart


def test_roots_parquet_has_one_row_per_root_with_its_scan(scans, tmp_path, capsys):
    rc, _, err = run_cli(["batch", *scans[:3], "--out", tmp_path, "--workers", "1", "--quiet"], capsys)
    assert rc == 0, err
    traits = pd.read_parquet(tmp_path / "traits.parquet")
    roots = pd.read_parquet(tmp_path / "roots.parquet")
    counts = roots.groupby("scan_id").size()
    assert {s: counts[s] for s in traits["scan_id"]} == dict(zip(traits["scan_id"], traits["root_count"], strict=True))
    assert list(roots.columns[:3]) == ["scan_id", "file", "root_id"]


def test_corrupt_files_go_to_failures_csv_with_the_reason(scans, tmp_path, capsys):
    bad = _corrupt(tmp_path / "bad")
    rc, _, err = run_cli(
        ["batch", scans[0], bad["truncated"], scans[1], bad["nan"], "--out", tmp_path / "b", "--quiet"], capsys
    )
    assert rc == 2
    assert "Traceback" not in err
    rows = _csv(tmp_path / "b" / "traits.csv")
    assert [r["file"] for r in rows] == [str(scans[0]), str(scans[1])]
    fails = {Path(r["file"]).name: r["error"] for r in _csv(tmp_path / "b" / "failures.csv")}
    assert set(fails) == {"truncated.ply", "nan.xyz"}
    assert "truncated or corrupt PLY" in fails["truncated.ply"]
    assert "nan.xyz" in fails["nan.xyz"] and len(fails["nan.xyz"]) > len(str(bad["nan"])) + 5


def test_manifest_metadata_comes_first_and_is_typed_in_parquet(scans, tmp_path, capsys):
    manifest = tmp_path / "plants.csv"
    with open(manifest, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["genotype", "path", "day"])
        w.writerow(["Col-0", scans[0], "7"])
        w.writerow(["ler-1", os.path.relpath(scans[1], tmp_path), "14"])  # relative to the manifest
    rc, _, err = run_cli(["batch", manifest, "--out", tmp_path / "b", "--quiet"], capsys)
    assert rc == 0, err
    rows = _csv(tmp_path / "b" / "traits.csv")
    assert list(rows[0])[:4] == ["genotype", "day", "scan_id", "file"]
    assert [(r["genotype"], r["day"]) for r in rows] == [("Col-0", "7"), ("ler-1", "14")]
    table = pd.read_parquet(tmp_path / "b" / "traits.parquet")
    assert table["day"].tolist() == [7, 14] and table["genotype"].tolist() == ["Col-0", "ler-1"]


def test_rerun_skips_done_scans_recomputes_a_changed_file_and_force_recomputes_all(scans, tmp_path):
    out = tmp_path / "b"
    two = [scans[2], scans[3]]
    first = batch.run(two, out, workers=1)
    assert (first.computed, first.skipped, first.rows) == (2, 0, 2)
    again = batch.run(two, out, workers=1)
    assert (again.computed, again.skipped, again.rows) == (0, 2, 2)
    changed = tmp_path / "changed.ply"
    changed.write_bytes(scans[3].read_bytes())
    batch.run([*two, changed], out, workers=1)
    os.utime(changed, ns=(time.time_ns(), time.time_ns() + 10**9))  # same bytes, newer file
    third = batch.run([*two, changed], out, workers=1)
    assert (third.computed, third.skipped) == (1, 2)
    forced = batch.run(two, out, workers=1, force=True)
    assert (forced.computed, forced.skipped, forced.rows) == (2, 0, 2)
    assert len(pd.read_parquet(out / "traits.parquet")) == 2  # the rows of this run's inputs


def test_other_settings_on_the_same_folder_are_refused(scans, tmp_path, capsys):
    batch.run(scans[:1], tmp_path, workers=1)
    rc, _, err = run_cli(["batch", scans[0], "--out", tmp_path, "--target-points", "5000"], capsys)
    assert rc == 2 and "target_points 20000 -> 5000" in err and "--force" in err


def test_outputs_writes_the_skeleton_files_without_the_png_unless_asked(scans, tmp_path, capsys):
    rc, _, err = run_cli(["batch", scans[0], "--out", tmp_path, "--outputs", "--quiet"], capsys)
    assert rc == 0, err
    assert sorted(os.listdir(tmp_path / "scans")) == [
        "plant0.roots.csv",
        "plant0.rsml",
        "plant0.skeleton.ply",
        "plant0.traits.json",
    ]
    traits = json.loads((tmp_path / "scans" / "plant0.traits.json").read_text())
    assert traits["total_length"] == float(_csv(tmp_path / "traits.csv")[0]["total_length"])


def _journal_lines(out: Path) -> int:
    try:
        return (out / batch.STATE_DIR / batch.JOURNAL_NAME).read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def _alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except OSError:
        return False


def test_kill_9_halfway_then_rerun_gives_identical_tables_without_duplicates(scans, tmp_path):
    bad = _corrupt(tmp_path / "bad")
    inputs = [str(p) for p in [*scans[:2], bad["truncated"], *scans[2:5], bad["nan"]]]
    clean = batch.run(inputs, tmp_path / "clean", workers=1)
    assert clean.rows == 5 and clean.failures == 2
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "rootscope", "batch", *inputs, "--out", str(out), "--workers", "2", "--quiet"]
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 60
    while _journal_lines(out) < 3 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)  # the parent only: its workers may still be finishing a scan
    proc.wait()
    kept = _journal_lines(out)
    assert 3 <= kept < len(inputs), "the kill came too late to test a resume"
    rerun = batch.run(inputs, out, workers=2)  # the orphaned workers do not hold the folder's lock
    deadline = time.monotonic() + 10
    while _alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    orphans = _alive(proc.pid)
    os.killpg(proc.pid, signal.SIGKILL) if orphans else None
    assert not orphans, "the killed batch's workers outlived it"
    assert rerun.skipped >= 3 and rerun.skipped + rerun.computed == len(inputs)
    for name in ("traits.csv", "failures.csv"):
        assert (out / name).read_text() == (tmp_path / "clean" / name).read_text()
    for name in ("traits.parquet", "roots.parquet"):
        pd.testing.assert_frame_equal(pd.read_parquet(out / name), pd.read_parquet(tmp_path / "clean" / name))


def test_a_torn_journal_line_is_cut_off_and_its_scan_run_again(scans, tmp_path):
    batch.run(scans[:2], tmp_path, workers=1)
    journal = tmp_path / batch.STATE_DIR / batch.JOURNAL_NAME
    data = journal.read_bytes()
    journal.write_bytes(data[: data.rfind(b"\n", 0, len(data) - 1) + 1] + data[-40:-1])  # kill -9 mid-line
    again = batch.run(scans[:2], tmp_path, workers=1)
    assert (again.skipped, again.computed, again.rows) == (1, 1, 2)
    assert journal.read_bytes().count(b"\n") == 2


def test_dask_local_cluster_of_two_workers_gives_the_pool_s_tables(scans, tmp_path):
    pytest.importorskip("distributed")
    cfg = SkeletonConfig()
    pool = batch.run(scans[1:4], tmp_path / "pool", workers=2, config=cfg)
    dask = batch.run(scans[1:4], tmp_path / "dask", executor="dask", workers=2, config=cfg)
    assert (pool.rows, dask.rows) == (3, 3)
    for name in ("traits.parquet", "roots.parquet"):
        pool_t, dask_t = (pd.read_parquet(tmp_path / d / name) for d in ("pool", "dask"))
        pd.testing.assert_frame_equal(pool_t, dask_t, check_exact=True)
    assert (tmp_path / "pool" / "traits.csv").read_text() == (tmp_path / "dask" / "traits.csv").read_text()
    resumed = batch.run(scans[1:4], tmp_path / "dask", executor="dask", workers=2, config=cfg)
    assert (resumed.computed, resumed.skipped) == (0, 3)
    assert np.isfinite(pool.seconds)


def _dies_on_b_and_g(path, *rest):
    if path in ("b", "g"):
        os._exit(1)  # what the kernel's OOM killer does to a worker
    time.sleep(0.05)
    return {"ok": True, "path": path}


def test_scans_that_kill_their_worker_fail_alone_and_the_others_finish():
    tasks = [(name,) for name in "abcdefghij"]
    done = dict(batch._results(tasks, "pool", 2, fn=_dies_on_b_and_g))
    assert sorted(t[0] for t in done) == list("abcdefghij")
    assert sorted(t[0] for t, rec in done.items() if not rec["ok"]) == ["b", "g"]
    assert "worker process died" in done[("b",)]["error"]


def test_an_output_folder_inside_the_input_folder_is_not_read_as_scans(scans, tmp_path):
    folder = tmp_path / "plants"
    folder.mkdir()
    for p in (scans[2], scans[3]):
        (folder / p.name).write_bytes(p.read_bytes())
    first = batch.run([folder], folder / "results", workers=1, outputs=True)
    again = batch.run([folder], folder / "results", workers=1, outputs=True)
    assert first.total == again.total == 2 and again.skipped == 2


_FAULTS = """
import resource, sys
import numpy as np
if sys.argv[1] == "tuned":
    from rootscope.batch import _malloc_for_arrays
    _malloc_for_arrays()
a = np.ones(1)
r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(300):
    a = np.ones(1 << 18) + a[:1]  # a 2 MB temporary, freed each step
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_dask_worker_allocator_is_set_back_for_large_arrays():
    """Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 for its workers, which maps and
    unmaps every large temporary array (page faults on every step); the worker-side
    _malloc_for_arrays undoes it."""
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536"}

    def faults(mode):
        out = subprocess.run([sys.executable, "-c", _FAULTS, mode], env=env, capture_output=True, text=True, check=True)
        return int(out.stdout.strip())

    plain, tuned = faults("plain"), faults("tuned")
    assert plain > 300 * 100  # 512 pages per 2 MB array, faulted again every step
    assert tuned < plain / 10


def _pool_kd_workers(_):
    from rootscope.skeleton.threads import kd_workers

    return kd_workers()


def test_pool_workers_query_k_d_trees_with_the_cores_left_to_each():
    from rootscope.skeleton.threads import kd_workers, set_kd_workers, worker_share

    assert kd_workers() == -1  # a single scan in this process uses every core
    cores = batch.default_workers()
    assert worker_share(cores) == 1
    assert worker_share(1) == cores
    pool = batch._process_pool(2)
    try:
        got = set(pool.map(_pool_kd_workers, range(4)))
    finally:
        pool.shutdown()
    assert got == {max(1, cores // 2)}
    assert kd_workers() == -1  # the parent is not changed
    with pytest.raises(ValueError, match="k-d tree workers"):
        set_kd_workers(0)


def _worker_settings():
    import dask

    from rootscope.skeleton.threads import kd_workers

    batch._on_dask_worker(lambda: None)
    return (
        dask.config.get("distributed.worker.profile.enabled"),
        dask.config.get("distributed.admin.tick.interval"),
        kd_workers(),
    )


def test_dask_local_workers_run_without_the_profiler_and_one_k_d_thread_a_task():
    pytest.importorskip("distributed")
    client, cluster = batch._dask_client("dask", 1)
    try:
        got = set(client.run(_worker_settings).values())
    finally:
        client.close()
        cluster.close()
    assert got == {(False, "1s", 1)}
