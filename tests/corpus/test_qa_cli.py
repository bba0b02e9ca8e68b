"""`rootscope qa build` and `rootscope qa stats` through the command's own parser."""

import argparse
import json

import pytest

from rootscope.corpus.cli import register
from rootscope.errors import RootscopeError


def _run(argv):
    p = argparse.ArgumentParser(prog="rootscope")
    sub = p.add_subparsers(dest="command")
    register(sub)
    args = p.parse_args([str(a) for a in argv])
    return args.func(args)


def test_qa_build_then_stats(fake_dataset, tmp_path, capsys):
    out = tmp_path / "qa"
    assert _run(["qa", "build", fake_dataset, "--out", out, "--n-train", 120, "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "pairs per kind and split" in text and f"wrote {out}" in text
    assert _run(["qa", "stats", out]) == 0
    text = capsys.readouterr().out
    for word in ("mc_condition", "zero-shot species", "consistency filter", "openai_train", "hf_train"):
        assert word in text
    assert _run(["qa", "stats", out, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["counts"]["train"]["total"] == 120


def test_unknown_dataset_and_qa_dir_raise_the_user_error(tmp_path):
    with pytest.raises(RootscopeError, match="nope"):
        _run(["qa", "build", tmp_path / "nope", "--out", tmp_path / "qa", "--quiet"])
    with pytest.raises(RootscopeError, match="not a QA corpus"):
        _run(["qa", "stats", tmp_path])


def test_vision_observer_needs_a_url(fake_dataset, tmp_path, monkeypatch):
    monkeypatch.delenv("ROOTSCOPE_VISION_URL", raising=False)
    with pytest.raises(RootscopeError, match="vision-url"):
        _run(["qa", "build", fake_dataset, "--out", tmp_path / "qa", "--observer", "vision", "--vision-url", ""])
