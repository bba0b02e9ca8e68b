"""Peer adapters: recorded peer outputs become trees that the trait code scores; failures are clear.

The recorded outputs in data/ were made by the real peers (benchmarks/peers/install.sh,
then ``PEERS[name].run``) on ``synthetic.comb(3)`` sampled with density 2.0, rng 0:
a primary of 150 mm and three 40 mm laterals, 4 roots, 270 mm in all. No test needs
the peers installed: the subprocess path runs against stand-in "venv pythons".
"""

import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from rootscope import synthetic
from rootscope.evaluation import peers as P
from rootscope.evaluation.peers import PEERS, PeerError, graph_from_cylinders, graph_from_pcskeletor_json
from rootscope.skeleton.roots import decompose
from rootscope.skeleton.traits import compute_traits

DATA = Path(__file__).parent / "data"
TRUE_ROOTS, TRUE_LENGTH = 4, 270.0


@pytest.fixture(scope="module")
def comb_points():
    tree = synthetic.comb(3)
    return synthetic.sample_tube_surface(tree, density=2.0, rng=0)


def _load(name):
    return json.loads((DATA / name).read_text())


def _is_tree(g):
    k = len(g.nodes)
    assert len(g.edges) == k - 1
    # connected: a walk from the base reaches every node
    adj = [[] for _ in range(k)]
    for u, v in g.edges:
        adj[u].append(v)
        adj[v].append(u)
    seen, stack = {g.base}, [g.base]
    while stack:
        for v in adj[stack.pop()]:
            if v not in seen:
                seen.add(v)
                stack.append(v)
    assert len(seen) == k


def test_recorded_outputs_are_small():
    for f in DATA.glob("*.json"):
        assert f.stat().st_size < 200_000, f


@pytest.mark.parametrize("which", ["topology", "skeleton"])
def test_pcskeletor_output_gives_a_tree_of_the_comb(comb_points, which):
    data = _load("comb3_pcskeletor.json")
    g = graph_from_pcskeletor_json(data, points=comb_points, which=which)
    _is_tree(g)
    assert g.nodes[g.base][2] == pytest.approx(g.nodes[:, 2].max())  # base: highest along up
    assert (g.radii > 0.3).all() and (g.radii < 2.0).all()  # tubes of radius 1 and 0.6
    tr = compute_traits(decompose(g, "mm", (0, 0, 1)))
    assert tr.root_count == TRUE_ROOTS
    assert tr.total_length == pytest.approx(TRUE_LENGTH, rel=0.1)
    assert tr.count_per_order == {1: 1, 2: 3}


def test_pcskeletor_without_points_has_zero_radii():
    g = graph_from_pcskeletor_json(_load("comb3_pcskeletor.json"))
    _is_tree(g)
    assert (g.radii == 0).all()


def test_cylinder_output_gives_a_tree_of_the_comb():
    data = _load("comb3_pytlidar.json")
    c = len(data["cylinders"]["radius"])
    g = graph_from_cylinders(data)
    _is_tree(g)
    assert len(g.nodes) <= 2 * c
    assert g.nodes[g.base][2] == pytest.approx(g.nodes[:, 2].max())
    assert np.median(g.radii) == pytest.approx(1.0, rel=0.5)
    tr = compute_traits(decompose(g, "mm", (0, 0, 1)))
    # unpruned, as TreeQSM made it: the comb's 4 roots, perhaps a spur more
    assert TRUE_ROOTS <= tr.root_count <= TRUE_ROOTS + 3
    assert tr.total_length == pytest.approx(TRUE_LENGTH, rel=0.2)
    assert tr.longest_root_length == pytest.approx(150.0, rel=0.15)


def test_cylinders_join_their_parent_at_its_nearest_end():
    # a trunk of two touching cylinders and a branch starting near the trunk's middle joint
    cyl = {
        "start": [[0, 0, 0], [0, 0, -10], [0.5, 0, -10.2]],
        "end": [[0, 0, -10], [0, 0, -20], [8, 0, -16]],
        "radius": [1.0, 0.9, 0.4],
        "parent": [-1, 0, 0],
    }
    g = graph_from_cylinders({"cylinders": cyl})
    _is_tree(g)
    # the continuation shares the joint node; the branch gets its own start, joined by an edge
    assert len(g.nodes) == 5
    assert len(g.edges) == 4
    assert g.nodes[g.base].tolist() == [0, 0, 0]
    tree = decompose(g, "mm", (0, 0, 1))
    assert len(tree.roots) == 2


def test_cylinders_from_axis_and_length():
    cyl = {
        "start": [[0, 0, 0], [0, 0, -10]],
        "axis": [[0, 0, -1], [0, 0, -1]],
        "length": [10, 10],
        "radius": [1, 1],
        "parent": [-1, 0],
    }
    g = graph_from_cylinders(cyl)
    assert len(g.nodes) == 3 and g.edge_lengths().sum() == pytest.approx(20.0)


def test_graph_with_loops_and_pieces_becomes_its_largest_spanning_tree():
    # a square with a diagonal (loops) plus a far, small separate piece and a lone node
    nodes = np.array([[0, 0, 0], [0, 0, -10], [10, 0, -10], [10, 0, 0], [100, 0, 0], [100, 0, -1], [50, 50, 50]], float)
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [0, 2], [1, 1], [4, 5], [0, 1]])
    g = graph_from_pcskeletor_json({"nodes": nodes.tolist(), "edges": edges.tolist()})
    _is_tree(g)
    assert len(g.nodes) == 4
    assert g.edge_lengths().sum() == pytest.approx(30.0)  # MST drops the diagonal and one side
    assert g.nodes[g.base][2] == 0.0


def test_converters_reject_outputs_with_no_skeleton():
    with pytest.raises(ValueError):
        graph_from_pcskeletor_json({"nodes": [[0, 0, 0]], "edges": []})
    with pytest.raises(ValueError):
        graph_from_pcskeletor_json({"edges": []})
    with pytest.raises(ValueError):
        graph_from_cylinders({"cylinders": {"start": [], "end": [], "radius": [], "parent": []}})
    with pytest.raises(ValueError):
        graph_from_pcskeletor_json({"nodes": [[0, 0, 0], [1, 0, 0]], "edges": [[0, 5]]})


# --------------------------------------------------------------------------- running peers


@pytest.fixture
def peers_home(tmp_path, monkeypatch):
    monkeypatch.setenv("ROOTSCOPE_PEERS", str(tmp_path / "peers"))
    return tmp_path / "peers"


def _fake_python(home, folder, script):
    py = home / folder / "venv" / "bin" / "python"
    py.parent.mkdir(parents=True)
    py.write_text("#!/bin/sh\n" + script + "\n")
    py.chmod(py.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return py


def test_peers_are_the_two_named_ones():
    assert set(PEERS) == {"pc-skeletor", "pytlidar"}
    for name, p in PEERS.items():
        assert p.name == name
        assert p.runner_path.is_file()  # the runner scripts ship in benchmarks/peers


def test_available_is_false_without_the_venv(peers_home):
    for p in PEERS.values():
        assert p.python == peers_home / p.folder / "venv" / "bin" / "python"
        assert not p.available()


def test_missing_peer_raises_a_clear_error(peers_home, comb_points, tmp_path):
    with pytest.raises(PeerError, match="not installed.*install.sh"):
        PEERS["pc-skeletor"].run(comb_points, "mm", workdir=tmp_path / "wd")


@pytest.mark.skipif(os.name != "posix", reason="stand-in venv python is a shell script")
def test_failing_peer_raises_with_its_message(peers_home, comb_points, tmp_path):
    _fake_python(peers_home, "pytlidar", 'echo "numba exploded" >&2; exit 3')
    assert PEERS["pytlidar"].available()
    with pytest.raises(PeerError, match=r"failed \(exit 3\).*numba exploded"):
        PEERS["pytlidar"].run(comb_points, "mm", workdir=tmp_path / "wd")
    assert (tmp_path / "wd" / "pytlidar.log").read_text().count("numba exploded") == 1


@pytest.mark.skipif(os.name != "posix", reason="stand-in venv python is a shell script")
def test_peer_without_output_or_past_timeout_raises(peers_home, comb_points, tmp_path):
    _fake_python(peers_home, "pc-skeletor", "exit 0")
    with pytest.raises(PeerError, match="no readable output"):
        PEERS["pc-skeletor"].run(comb_points, "mm", workdir=tmp_path / "a")
    (peers_home / "pc-skeletor").rename(tmp_path / "gone")
    _fake_python(peers_home, "pc-skeletor", "sleep 5")
    with pytest.raises(PeerError, match="timeout"):
        PEERS["pc-skeletor"].run(comb_points, "mm", workdir=tmp_path / "b", timeout=0.5)


@pytest.mark.skipif(os.name != "posix", reason="stand-in venv python is a shell script")
@pytest.mark.parametrize(
    "name,recorded", [("pc-skeletor", "comb3_pcskeletor.json"), ("pytlidar", "comb3_pytlidar.json")]
)
def test_run_end_to_end_with_a_recorded_peer(peers_home, comb_points, tmp_path, name, recorded):
    # the stand-in "python" gets: runner, points.npy, out.json, [options]; it checks the
    # input the adapter wrote and answers with the recorded output
    _fake_python(peers_home, PEERS[name].folder, f'test -f "$1" && test -s "$2" && cp "{DATA / recorded}" "$3"')
    r = PEERS[name].run(comb_points, "mm", up=(0, 0, 1), workdir=tmp_path / "wd")
    assert np.load(tmp_path / "wd" / f"{name}.input.npy").shape == comb_points.shape
    assert r.raw == tmp_path / "wd" / f"{name}.json"
    assert r.seconds > 0 and r.peer_seconds > 0
    _is_tree(r.graph)
    assert r.tree.units == "mm" and r.tree.source == f"peer:{name}"
    assert r.tree.metadata["peer"]["peer"] == name
    tr = compute_traits(r.tree)
    assert TRUE_ROOTS <= tr.root_count <= TRUE_ROOTS + 3
    assert tr.total_length == pytest.approx(TRUE_LENGTH, rel=0.2)


@pytest.mark.skipif(os.name != "posix", reason="stand-in venv python is a shell script")
def test_a_relative_work_folder_reaches_the_peer(peers_home, comb_points, tmp_path, monkeypatch):
    # `rootscope evaluate skeleton data/benchmark`: the work folder is relative to the user's
    # cwd, and the peer runs in the work folder itself, where that path names nothing
    name, recorded = "pytlidar", "comb3_pytlidar.json"
    _fake_python(peers_home, PEERS[name].folder, f'test -f "$1" && test -s "$2" && cp "{DATA / recorded}" "$3"')
    monkeypatch.chdir(tmp_path)
    r = PEERS[name].run(comb_points, "mm", up=(0, 0, 1), workdir=Path("data") / ".peers" / name)
    assert r.raw == tmp_path / "data" / ".peers" / name / f"{name}.json"
    _is_tree(r.graph)


def test_bad_points_are_refused(peers_home, tmp_path):
    _fake_python(peers_home, "pc-skeletor", "exit 0")
    with pytest.raises(PeerError, match=r"\(N, 3\)"):
        PEERS["pc-skeletor"].run(np.zeros((5, 2)), "mm", workdir=tmp_path)


def test_runners_dir_can_be_overridden(monkeypatch, tmp_path):
    monkeypatch.setenv("ROOTSCOPE_PEER_RUNNERS", str(tmp_path))
    assert P.runners_dir() == tmp_path
    assert PEERS["pytlidar"].runner_path == tmp_path / "run_pytlidar.py"
