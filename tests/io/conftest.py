"""Shared inputs for the io tests: a small known cloud and a small known root tree."""

import numpy as np
import pytest

from rootscope.types import Root, RootTree


@pytest.fixture
def cloud():
    """40 points of a helix, rounded to 1/1024 so float32 and LAS (scale 2^-10) store them exactly."""
    t = np.linspace(0.0, 4.0 * np.pi, 40)
    pts = np.column_stack([3.0 * np.cos(t), 3.0 * np.sin(t), -t])
    return np.round(pts * 1024.0) / 1024.0


def _make_tree(units="mm", up=(0.0, 0.0, 1.0)):
    """A primary root with two laterals and one second-order lateral, ids breadth-first.

    Breadth-first ids (0 primary, 1-2 laterals, 3 on lateral 1) are not RSML nesting order,
    so a roundtrip that keeps them proves the reader honours the writer's numbering.
    """
    z = np.linspace(0.0, -10.0, 11)
    primary = Root(0, np.column_stack([np.zeros(11), np.zeros(11), z]), np.linspace(0.5, 0.2, 11))
    lat1 = Root(
        1,
        [[0, 0, -3], [1, 0, -3.5], [2, 0, -4], [3, 0, -4.2]],
        [0.2, 0.18, 0.15, 0.1],
        parent=0,
        parent_node=3,
        order=2,
        label="lat-a",
    )
    lat2 = Root(2, [[0, 0, -6], [0, -1.5, -6.5], [0, -3, -7.25]], [0.2, 0.15, 0.1], parent=0, parent_node=6, order=2)
    sub = Root(3, [[2, 0, -4], [2, 0.75, -4.5], [2, 1.5, -5.0]], [0.1, 0.08, 0.05], parent=1, parent_node=2, order=3)
    return RootTree(roots=[primary, lat1, lat2, sub], units=units, up=np.array(up))


@pytest.fixture
def make_tree():
    """The factory of the known tree: make_tree(units=..., up=...)."""
    return _make_tree
