"""Tests for rootscope.drawer: the skeleton PNG drawn in a second process."""

import numpy as np
import pytest

from rootscope.drawer import Drawer, draw_tree
from rootscope.errors import RootscopeError
from rootscope.types import Root, RootTree


def small_tree():
    z = np.linspace(0, -20, 21)
    primary = Root(0, np.c_[0.2 * np.sin(z), np.zeros_like(z), z], np.full(21, 0.5), order=1)
    lateral = Root(1, [primary.points[5], [2, 0, -6], [5, 0, -8]], [0.3, 0.3, 0.2], parent=0, parent_node=5, order=2)
    return RootTree([primary, lateral], units="mm", up=np.array([0.0, 0.0, 1.0]), source="small.ply")


POINTS = np.random.default_rng(0).normal(size=(500, 3)) * [2.0, 2.0, 8.0] - [0.0, 0.0, 10.0]


@pytest.fixture(scope="module")
def drawer():
    with Drawer(enabled=True) as d:
        assert not d.in_child  # started only when asked
        assert d.start(), "the drawing process did not start"
        yield d


def test_the_child_draws_the_same_png_as_this_process(drawer, tmp_path):
    tree = small_tree()
    wait = drawer.draw(tree, tmp_path / "child.png", points=POINTS, title="small")
    assert wait() == str(tmp_path / "child.png")
    draw_tree(tree, tmp_path / "here.png", POINTS, "small")
    assert (tmp_path / "child.png").read_bytes() == (tmp_path / "here.png").read_bytes()


def test_a_drawing_error_names_the_picture(drawer, tmp_path):
    missing = tmp_path / "no such folder" / "x.png"
    wait = drawer.draw(small_tree(), missing, points=POINTS, title="small")
    with pytest.raises(RootscopeError, match="cannot draw the skeleton picture") as e:
        wait()
    assert "no such folder" in str(e.value)
    assert drawer.in_child  # one bad picture does not end the process


def test_an_abandoned_picture_is_never_written(tmp_path):
    # a scan whose other files failed (or Ctrl-C) after its picture was sent: the staged
    # folder is about to be removed, so the child must not write into it any more
    with Drawer(enabled=True) as d:
        d.start()
        proc = d._proc
        d.draw(small_tree(), tmp_path / "a.png", points=POINTS, title="a")
        d.abandon()
        assert proc.poll() is not None and not d.in_child
        assert not (tmp_path / "a.png").exists()
        wait = d.draw(small_tree(), tmp_path / "b.png", points=POINTS, title="b")  # drawn here now
        assert wait() == str(tmp_path / "b.png")
    d.abandon()  # nothing outstanding: nothing happens
    assert (tmp_path / "b.png").stat().st_size > 0


def test_pictures_are_drawn_here_when_the_child_dies(tmp_path):
    with Drawer(enabled=True) as d:
        d.start()
        d._proc.kill()
        d._proc.wait()
        wait = d.draw(small_tree(), tmp_path / "x.png", points=POINTS, title="x")
        assert wait() == str(tmp_path / "x.png")
        assert not d.in_child
    assert (tmp_path / "x.png").stat().st_size > 0


def test_pictures_are_drawn_here_when_the_child_dies_while_drawing(tmp_path):
    with Drawer(enabled=True) as d:
        d.start()
        wait = d.draw(small_tree(), tmp_path / "x.png", points=POINTS, title="x")
        d._proc.kill()
        assert wait() == str(tmp_path / "x.png")
    assert (tmp_path / "x.png").stat().st_size > 0


def test_a_disabled_drawer_draws_in_this_process(tmp_path):
    with Drawer(enabled=False) as d:
        assert not d.start() and not d.in_child
        assert d.draw(small_tree(), tmp_path / "x.png", points=POINTS, title="x")() == str(tmp_path / "x.png")


def test_messages_survive_pipes_that_move_a_few_bytes_at_a_time():
    from rootscope.drawer import _receive, _send

    class Trickle:  # a raw pipe end: each write and read moves at most 7 bytes
        def __init__(self):
            self.data, self.at = bytearray(), 0

        def write(self, view):
            self.data += bytes(view[:7])
            return min(len(view), 7)

        def read(self, n):
            part = bytes(self.data[self.at : self.at + min(n, 7)])
            self.at += len(part)
            return part

    pipe = Trickle()
    message = (small_tree(), "x.png", POINTS, "a title")
    _send(pipe, message)
    tree, path, points, title = _receive(pipe)
    assert (path, title) == ("x.png", "a title") and np.array_equal(points, POINTS)
    assert np.array_equal(tree.roots[1].points, message[0].roots[1].points)
    with pytest.raises(EOFError):
        _receive(pipe)


def test_rootscope_skeleton_writes_the_same_outputs_with_the_drawing_process(tmp_path, monkeypatch):
    from rootscope import synthetic
    from rootscope.cli import main
    from rootscope.io import write_point_cloud_ply

    scan = tmp_path / "comb.ply"
    pts = synthetic.sample_tube_surface(synthetic.comb(3), density=1.0, noise=0.03, rng=0)
    write_point_cloud_ply(pts, scan, units="mm")
    started = []
    real_start = Drawer.start
    monkeypatch.setattr(Drawer, "start", lambda self: started.append(real_start(self)) or started[-1])
    budget = ["--target-points", str(len(pts) - 100)]  # a scan above the budget starts the process
    assert main(["skeleton", str(scan), "--out", str(tmp_path / "child"), *budget]) == 0
    assert started == [True]
    monkeypatch.setenv("ROOTSCOPE_DRAW_IN_PROCESS", "1")
    assert main(["skeleton", str(scan), "--out", str(tmp_path / "here"), *budget]) == 0
    assert started == [True, False]
    for name in ("comb.png", "comb.roots.csv", "comb.skeleton.ply"):  # (the RSML holds its time)
        assert (tmp_path / "child" / name).read_bytes() == (tmp_path / "here" / name).read_bytes(), name
