"""The smaller things of issue 14 in the chat and in ``qa build``, with inputs made here.

The chat runs on a scripted backend (no model): what is tested is the session around it:
Ctrl-C during an answer, plant names, the CSV ``rootscope traits`` writes, plants in two
units, the message while a scan is skeletonized.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
import reliability_inputs as I

from rootscope.batch import default_workers
from rootscope.cli import main
from rootscope.lm.analyst import Analyst
from rootscope.lm.backend import Backend
from rootscope.lm.chat import run_chat
from rootscope.lm.plants import plant_name

ANSWER = "Evidence: total root length [[total_length]].\nReasoning: summed.\nAnswer: [[total_length]]"


class Scripted(Backend):
    name = "scripted"

    def __init__(self, *answers, interrupt_after=None):
        self.answers = list(answers)
        self.interrupt_after = interrupt_after

    def generate(self, prompt, *, max_new_tokens=256, stop=None, temperature=0.0):
        answer = self.answers.pop(0) if self.answers else ANSWER
        for k in range(0, len(answer), 4):
            if self.interrupt_after is not None and k >= self.interrupt_after:
                self.interrupt_after = None
                raise KeyboardInterrupt  # Ctrl-C while the answer streams
            yield answer[k : k + 4]


def _lines(*lines):
    it = iter(lines)

    def input_fn(prompt):
        try:
            return next(it)
        except StopIteration:
            raise EOFError from None

    return input_fn


@pytest.fixture(scope="module")
def traits_csv(tmp_path_factory):
    """The CSV ``rootscope traits`` writes for a/scan.ply and b/scan.ply (generic stems)."""
    d = tmp_path_factory.mktemp("chat")
    files = [I.write_cloud(d / sub / "scan.ply", I.root_points(seed=k)) for k, sub in enumerate("ab")]
    assert main(["traits", *map(str, files), "--out", str(d / "traits.csv"), "--workers", "1"]) == 0
    return d / "traits.csv"


def test_ctrl_c_during_an_answer_stops_the_answer_not_the_session(traits_csv):
    a = Analyst(Scripted(ANSWER, interrupt_after=12))
    out = io.StringIO()
    rc = run_chat(a, [traits_csv], input_fn=_lines("What is the total root length?", "/plants"), out=out)
    text = out.getvalue()
    assert rc == 0
    assert "(answer stopped)" in text
    assert text.index("(answer stopped)") < text.rindex("a  (mm")  # /plants ran after it


def test_the_csv_rootscope_traits_writes_loads_with_folder_names(traits_csv):
    a = Analyst(Scripted())
    out = io.StringIO()
    assert run_chat(a, [traits_csv], input_fn=_lines(), out=out) == 0
    assert [p.name for p in a.plants] == ["a", "b"]  # not scan, scan_2
    assert "added a, b from" in out.getvalue()


def test_name_option_and_generic_stems(tmp_path):
    assert plant_name("plants/p7/scan.ply") == "p7"
    assert plant_name("x/scan_2.ply") == "x" and plant_name("x/maize_12.ply") == "maize_12"
    assert plant_name("out/scan.traits.json") == "out"
    scan = I.write_cloud(tmp_path / "p7" / "scan.ply", I.root_points())
    a = Analyst(Scripted())
    out = io.StringIO()
    assert run_chat(a, [scan, scan], names=["mine"], input_fn=_lines(), out=out) == 0
    assert [p.name for p in a.plants] == ["mine", "p7"]
    assert out.getvalue().count("skeletonizing ") == 2  # said before the wait, each time


def test_plants_in_two_units_are_converted(traits_csv, tmp_path, capsys):
    cm = I.write_cloud(tmp_path / "c" / "scan.ply", I.root_points() / 10, units="cm")
    assert main(["skeleton", str(cm), "--out", str(tmp_path / "out")]) == 0
    a = Analyst(Scripted())
    out = io.StringIO()
    assert run_chat(a, [traits_csv, tmp_path / "out" / "scan.traits.json"], input_fn=_lines("/plants"), out=out) == 0
    names = [p.name for p in a.plants]
    assert names == ["a", "b", "c"] and {p.units for p in a.plants} == {"mm"}
    assert "c: converted from cm to mm" in out.getvalue()
    ta = a.plants[0].values["total_length"]
    assert a.plants[2].values["total_length"] == pytest.approx(ta, rel=0.05)  # the same plant, in mm


def test_chat_name_option_needs_a_file(capsys):
    assert main(["chat", "--name", "x", "--backend", "openai", "--model", "m"]) == 2
    assert capsys.readouterr().err == "rootscope: error: 1 --name given for 0 file(s)\n"


# --------------------------------------------------------------------------- qa build


class _Result:
    def __init__(self, out):
        self.out_dir = out
        self.stats = {"counts": {"train": {"total": 216}, "val": {"total": 40}}, "n_plants": {"train": 12, "val": 3}}


def test_qa_build_uses_every_core_and_says_when_it_made_fewer_pairs(tmp_path, capsys, monkeypatch):
    import rootscope.corpus.cli as qa_cli

    seen = {}

    def fake_build(dataset, out, **kw):
        seen.update(kw)
        return _Result(Path(out))

    monkeypatch.setattr(qa_cli, "build_corpus", fake_build)
    monkeypatch.setattr(qa_cli, "stats_text", lambda stats: "(stats)")
    assert main(["qa", "build", str(tmp_path / "data"), "--out", str(tmp_path / "qa"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert seen["workers"] == default_workers()
    assert "made 216 train pairs of the 5000 asked for: its 12 train plants give no more" in err
    assert "made 40 val pairs of the 1000 asked for" in err


def test_qa_build_workers_must_be_positive(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["qa", "build", str(tmp_path), "--out", str(tmp_path / "qa"), "--workers", "0"])
    assert e.value.code == 2
    assert capsys.readouterr().err.startswith("rootscope: error: argument --workers: must be at least 1")


def test_qa_stats_json_round_trips(tmp_path, capsys):
    (tmp_path / "stats.json").write_text(json.dumps({"counts": {}}))
    assert main(["qa", "stats", str(tmp_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"counts": {}}
