"""A LAZ file whose chunk table asks lazrs for 61 GB (found by the fuzzing, a flipped byte):
lazrs's failed allocation aborts the whole process, so the reader must refuse it first.
Read in a child process, so that a regression fails this test instead of killing pytest."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("laspy")

BAD = Path(__file__).parent / "data" / "laz_chunk_table_61gb.laz"
CODE = """
import sys
from rootscope.errors import RootscopeError
from rootscope.io import read_point_cloud
try:
    read_point_cloud(sys.argv[1])
except RootscopeError as e:
    print(e)
"""


def test_a_laz_chunk_table_that_would_abort_lazrs_is_refused():
    r = subprocess.run([sys.executable, "-c", CODE, str(BAD)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-500:]
    assert "chunk table" in r.stdout and BAD.name in r.stdout
