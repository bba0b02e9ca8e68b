"""The chat session: loading plants, items, streamed rendering, the checked retry, the loop.

No real model: ``Scripted`` is a Backend that yields scripted answers in pieces. Plants
come from a small synthetic scan run through the real pipeline and the real writers
(``rootscope skeleton``'s outputs, ``rootscope traits``'s CSV rows).
"""

import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from rootscope import synthetic
from rootscope.batch import traits_row
from rootscope.corpus.evidence import Reference, ReferenceSet, extracted_values
from rootscope.corpus.extract import traits_record
from rootscope.corpus.fields import FIELDS
from rootscope.corpus.render import format_value, render
from rootscope.corpus.verify import verify
from rootscope.errors import RootscopeError
from rootscope.io import write_point_cloud_ply, write_rsml, write_traits_csv
from rootscope.lm.analyst import Analyst, StreamRenderer
from rootscope.lm.backend import Backend
from rootscope.lm.chat import run_chat
from rootscope.lm.plants import NO_OBSERVATION, skeleton_config
from rootscope.outputs import write_skeleton_outputs
from rootscope.skeleton import skeletonize
from rootscope.types import PointCloud

SHAPE_FIELDS = [f.name for f in FIELDS if f.source == "shape"]
GOOD = (
    "Evidence: total root length [[total_length]].\n"
    "Reasoning: the total root length is the summed length of all roots.\n"
    "Answer: [[total_length]]"
)
BAD = (
    "Evidence: horizontal width [[plant_9.width]].\n"
    "Reasoning: the width is read from the skeleton.\n"
    "Answer: [[plant_9.width]]"
)


class Scripted(Backend):
    """A backend that yields the next scripted answer, each a list of pieces (or a string)."""

    name = "scripted"

    def __init__(self, *answers):
        self.answers = list(answers)
        self.calls = []  # (prompt, temperature)

    def generate(self, prompt, *, max_new_tokens=256, stop=None, temperature=0.0):
        self.calls.append((prompt, temperature))
        answer = self.answers.pop(0)
        yield from ([answer[i : i + 4] for i in range(0, len(answer), 4)] if isinstance(answer, str) else answer)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A scan, its ``rootscope skeleton`` outputs, and a traits CSV of two RSML trees."""
    d = tmp_path_factory.mktemp("chat")
    tree = synthetic.y_shape(units="cm")
    pts = synthetic.sample_tube_surface(tree, density=3.0, noise=0.03, rng=0)
    write_point_cloud_ply(pts, d / "y.ply", units="cm")
    sk = skeletonize(PointCloud(pts, units="cm", source=str(d / "y.ply")), skeleton_config())
    paths = write_skeleton_outputs(sk, d / "out", "y")
    rows = []
    for name, t in (("comb", synthetic.comb(3, units="cm")), ("second", synthetic.second_order(units="cm"))):
        write_rsml(t, d / f"{name}.rsml")
        rows.append(traits_row(str(d / f"{name}.rsml"), None, None))
    write_traits_csv(rows, d / "traits.csv")
    return {
        "dir": d,
        "scan": d / "y.ply",
        "sk": sk,
        "traits_json": paths["traits_json"],
        "rsml": paths["rsml"],
        "csv": d / "traits.csv",
        "rows": rows,
    }


def analyst(*answers, reference=None):
    return Analyst(Scripted(*answers), reference=reference)


# --------------------------------------------------------------------------- loading


def test_scan_runs_the_skeleton_pipeline_like_rootscope_skeleton(files):
    from rootscope.cli import _config, build_parser

    args = build_parser().parse_args(["skeleton", "x.ply", "--out", "o"])
    assert _config(args) == skeleton_config()
    a = analyst()
    assert a.add(files["scan"]) == ["y"]
    p = a.plants[0]
    assert p.values == extracted_values(traits_record(files["sk"].tree))
    assert all(p.values[f] is not None for f in SHAPE_FIELDS)
    assert p.units == "cm" and "axial root" in p.observation


def test_add_traits_json_reads_the_rsml_beside_it(files):
    a = analyst()
    assert a.add(files["traits_json"]) == ["y"]
    p = a.plants[0]
    assert p.values["root_count"] == files["sk"].traits.root_count
    assert all(p.values[f] is not None for f in SHAPE_FIELDS)
    assert p.observation != NO_OBSERVATION and p.source == str(files["traits_json"])


def test_add_traits_json_alone_leaves_shape_fields_unmeasured(files, tmp_path):
    import shutil

    alone = tmp_path / "y.traits.json"
    shutil.copyfile(files["traits_json"], alone)
    a = analyst()
    assert a.add(alone) == ["y"]
    p, t = a.plants[0], files["sk"].traits
    assert p.values["root_count"] == t.root_count
    assert p.values["total_length"] == pytest.approx(t.total_length)
    assert p.values["count_order_2"] == t.count_per_order[2]
    assert all(p.values.get(f) is None for f in SHAPE_FIELDS)
    assert p.observation == NO_OBSERVATION
    ev = a.evidence_text()
    assert ev.startswith("[Evidence]\nPlant. Species: not given.")
    assert "- spread_ratio = n/a" in ev
    assert f"- total_length = {format_value('total_length', t.total_length, 'cm')}" in ev


def test_add_traits_csv_gives_one_plant_per_row(files):
    a = analyst()
    assert a.add(files["csv"]) == ["comb", "second"]
    comb, second = a.plants
    assert comb.values["root_count"] == files["rows"][0]["root_count"] == 4
    assert comb.values["count_order_3"] == 0  # an empty cell: comb has no third-order root
    assert second.values["count_order_3"] == files["rows"][1]["count_order_3"] == 8
    assert second.values["width"] == pytest.approx(files["rows"][1]["width"])
    assert "Plant 2." in a.evidence_text()


def test_add_rsml_measures_shape_and_names_are_unique(files):
    a = analyst()
    a.add(files["scan"])
    assert a.add(files["rsml"]) == ["y_2"]
    assert a.plants[1].values["root_count"] == files["sk"].traits.root_count
    assert all(a.plants[1].values[f] is not None for f in SHAPE_FIELDS)
    a.remove("y")
    assert [p.name for p in a.plants] == ["y_2"]
    with pytest.raises(RootscopeError, match="no plant named 'nope'"):
        a.remove("nope")


def _bad_files(d):
    (d / "broken.traits.json").write_text("{not json")
    (d / "other.json").write_text(json.dumps({"name": "x"}))
    (d / "bad.csv").write_text("file,root_count,total_length,units\na.ply,3,12.5,cm\nb.ply,4,lots,cm\n")
    (d / "notes.foo").write_text("hello")
    (d / "garbage.ply").write_text("this is no ply\n")
    (d / "nounit.traits.json").write_text(json.dumps({"root_count": 1, "total_length": 5.0, "units": "unknown"}))
    return [
        (d / "missing.ply", "file does not exist"),
        (d / "broken.traits.json", "not valid JSON"),
        (d / "other.json", "no root_count"),
        (d / "bad.csv", "line 3: total_length is not a number"),
        (d / "notes.foo", "unknown file type .foo"),
        (d / "garbage.ply", "garbage.ply"),
        (d / "nounit.traits.json", "length unit of nounit is unknown"),
    ]


def test_a_bad_file_is_a_clear_error_and_changes_nothing(files, tmp_path):
    a = analyst()
    a.add(files["csv"])
    before = [(p.name, p.values) for p in a.plants]
    for path, problem in _bad_files(tmp_path):
        with pytest.raises(RootscopeError) as e:
            a.add(path)
        assert str(path) in str(e.value) and problem in str(e.value)
        assert [(p.name, p.values) for p in a.plants] == before


def test_a_plant_in_mm_joins_plants_in_cm_converted(files, tmp_path):
    # the README's promise: a scan in mm beside plants in cm is converted, not refused
    a = analyst()
    a.add(files["csv"])
    p = tmp_path / "mm.traits.json"
    p.write_text(json.dumps({"root_count": 1, "total_length": 50.0, "mean_radius": 0.5, "units": "mm"}))
    (name,) = a.add(p)
    plant = next(q for q in a.plants if q.name == name)
    assert (plant.units, plant.converted_from) == ("cm", "mm")
    assert plant.values["total_length"] == pytest.approx(5.0) and plant.values["mean_radius"] == pytest.approx(0.05)
    assert plant.values["root_count"] == 1


# --------------------------------------------------------------------------- items


@pytest.mark.parametrize(
    "question, kind",
    [
        ("What is the total root length of plant 2?", "value"),
        ("Would you say the root count is large?", "judgment"),
        ("Which plant has the most roots?", "compare"),
        ("Compare the plants: which has the deepest root system?", "compare"),
        ("Which species is this? A) maize B) wheat C) rice", "mc_species"),
        ("What does the morphology suggest about the soil?", "inference"),
    ],
)
def test_item_kind_is_guessed_from_the_question(files, question, kind):
    a = analyst()
    a.add(files["csv"])
    item = a.item(question)
    assert item["kind"] == kind and item["label"] is None and len(item["plants"]) == 2
    assert item["prompt"].endswith(item["question"] if not kind.startswith("mc_") else "C) rice")


def test_items_read_options_and_thresholds(files):
    a = analyst()
    a.add(files["traits_json"])
    assert a.item("Which plant has the most roots?")["kind"] == "value"  # one plant: nothing to compare
    mc = a.item("Which root system type is this? Options: (A) tap, (B) fibrous")
    assert mc["question"] == "Which root system type is this?" and mc["options"] == ["tap", "fibrous"]
    assert "\nOptions:\nA) tap\nB) fibrous" in mc["prompt"]
    a = analyst()
    a.add(files["csv"])
    j = a.item("True or false: the maximum depth of plant 1 is greater than 30 mm.")
    assert j["kind"] == "judgment"
    assert j["threshold"] == {"value": pytest.approx(3.0), "kind": "length", "field": "max_depth", "op": ">"}
    assert a.item("Is the root count below 5?")["threshold"]["op"] == "<"
    lv = a.item("Would you say the root count is large?")  # a level question, answered True/False
    assert lv["question_kind"] == "level" and lv["kind"] == "judgment" and lv["threshold"] is None


def test_levels_come_from_the_reference_and_are_left_out_without_one(files, tmp_path):
    rows = [{"total_length": v, "root_count": n} for v, n in zip(np.linspace(10, 1000, 20), range(20), strict=True)]
    refs = ReferenceSet(Reference.from_values("all", "twenty test plants", rows))
    a = analyst(reference=refs)
    a.add(files["traits_json"])
    ev = a.evidence_text()
    assert "Levels against twenty test plants." in ev
    level = refs.global_ref.level("total_length", files["sk"].traits.total_length)
    assert f"({level})" in ev.split("- total_length = ")[1].splitlines()[0]
    assert "(None)" not in ev and "width = " in ev
    (tmp_path / "reference.json").write_text(json.dumps(refs.to_dict()))
    backend = Scripted()
    backend.model_dir = tmp_path
    from_dir = Analyst(backend)
    from_dir.add(files["traits_json"])
    assert from_dir.evidence_text() == ev and from_dir.model_name == tmp_path.name
    bare = analyst()
    bare.add(files["traits_json"])
    assert "Levels against no reference population." in bare.evidence_text()
    assert not any("(" in line for line in bare.evidence_text().splitlines()[1:])


def test_a_level_question_without_a_threshold_read_states_the_reference_median(files):
    from rootscope.lm.grounding import Grammar

    rows = [{"total_length": v, "root_count": n} for v, n in zip(np.linspace(10, 1000, 20), range(20), strict=True)]
    a = analyst(reference=ReferenceSet(Reference.from_values("all", "twenty test plants", rows)))
    a.add(files["traits_json"])
    item = a.item("Would you say the root count is large?")  # no read model here: no threshold read
    t = item["threshold"]
    assert item["kind"] == "judgment" and "threshold_read" not in item["reads"]
    assert item["question"].startswith("Would you say the root count is large? Is the measured root count above ")
    assert item["question"].endswith(", the reference median?") and t["field"] == "root_count" and t["op"] == ">"
    assert format_value("root_count", t["value"], "cm") in item["prompt"].split("[Question]")[1]
    g = Grammar.from_prompt(item["prompt"])  # the decoder reads the same number and test as the verifier
    truth = files["sk"].traits.root_count > t["value"]
    assert g.test == ("root_count", ">") and g.values["threshold"] == t["value"] and g.answers() == [str(truth)]
    answer = "Evidence: root count [[root_count]], threshold [[threshold]].\nReasoning: r.\nAnswer: {}"
    assert verify(answer.format(truth), item) == []
    assert verify(answer.format(not truth), item) == ["comparison_false"]


def test_a_plant_in_mm_is_levelled_against_a_reference_in_cm(files, tmp_path):
    rows = [{"total_length": v, "root_count": n} for v, n in zip(np.linspace(10, 1000, 20), range(20), strict=True)]
    refs = ReferenceSet(Reference.from_values("all", "twenty test plants", rows), units="cm")
    refs = ReferenceSet.from_dict(json.loads(json.dumps(refs.to_dict())))  # the unit survives the file
    assert refs.units == "cm"
    tree = synthetic.second_order(units="mm")  # 160 mm primary: 63 cm of roots in all
    write_rsml(tree, tmp_path / "mm.rsml")
    a = analyst(reference=refs)
    a.add(tmp_path / "mm.rsml")
    item = a.item("")
    cm = item["plants"][0]["fields"]["total_length"]["value"]
    assert item["units"] == "cm" and cm == pytest.approx(a.plants[0].values["total_length"] / 10)
    line = a.evidence_text().split("- total_length = ")[1].splitlines()[0]
    assert line == f"{format_value('total_length', cm, 'cm')} ({refs.global_ref.level('total_length', cm)})"
    assert refs.global_ref.level("total_length", cm) != refs.global_ref.level("total_length", cm * 10)
    assert item["plants"][0]["fields"]["root_count"]["value"] == a.plants[0].values["root_count"]
    bare = analyst()  # no reference: the plant keeps its own unit
    bare.add(tmp_path / "mm.rsml")
    assert bare.item("")["units"] == "mm"


def test_the_verifier_checks_label_free_items(files):
    a = analyst()
    a.add(files["csv"])
    v = a.item("What is the total root length of plant 2?")
    assert verify(GOOD.replace("[[total_length]]", "[[plant_2.total_length]]"), v) == []
    c = a.item("Which plant has the most roots?")  # comb 4 roots, second_order 13
    false = (
        "Evidence: root count of plant 1 [[plant_1.root_count]], plant 2 [[plant_2.root_count]].\n"
        "Reasoning: [[plant_1.root_count]] > [[plant_2.root_count]].\nAnswer: plant 1"
    )
    assert verify(false, c) == ["comparison_false"]
    assert verify(false.replace(" > ", " < ").replace("plant 1\n", "plant 2\n"), c) == []
    j = Analyst(Scripted())
    j.add(files["traits_json"])
    item = j.item("True or false: the root count is greater than 5.")  # the skeleton has 2 roots
    answer = "Evidence: root count [[root_count]].\nReasoning: [[root_count]] < [[threshold]].\nAnswer: {}"
    assert verify(answer.format("False"), item) == []
    assert verify(answer.format("True"), item) == ["comparison_false"]


# --------------------------------------------------------------------------- answers


def test_the_stream_shows_rendered_values_and_never_half_a_reference(files):
    cut = GOOD.index("length]]")
    pieces = [GOOD[:cut], GOOD[cut : -len("[total_length]]")], "[total_length]", "]"]  # a reference in two
    a = analyst(pieces)
    a.add(files["traits_json"])
    shown = []
    reply = a.ask("What is the total root length?", on_text=shown.append)
    assert pieces[0].endswith("[[total_") and pieces[1].endswith("Answer: [")
    assert "".join(pieces) == GOOD == reply.raw
    assert not any("[" in s for s in shown)
    value = format_value("total_length", files["sk"].traits.total_length, "cm")
    assert shown[0] == "Evidence: total root length " and shown[1].startswith(f"{value}.")
    assert "".join(shown) == reply.text == render(GOOD, a.item("What is the total root length?"))
    assert reply.text.endswith(f"Answer: {value}")
    assert reply.reasons == [] and not reply.retried and reply.warning is None
    assert [t for _, t in a.backend.calls] == [0.0]
    assert a.backend.calls[0][0] == a.item("What is the total root length?")["prompt"]


def test_stream_renderer_char_by_char():
    item = {"units": "cm", "threshold": None, "plants": [{"fields": {"width": {"value": 12.34, "level": None}}}]}
    text = "a [[width]] b [[plant_1.width]] c [[nope]] [x] [[ not a ref ]] [[width]]"
    sr = StreamRenderer(item)
    out = [sr.feed(ch) for ch in text] + [sr.flush()]
    assert "".join(out) == render(text, item)
    assert "".join(out).count("12.3 cm") == 3 and "[[?nope]]" in "".join(out)
    assert not any("[[w" in s or "[[p" in s or s.endswith("[") for s in out)
    assert StreamRenderer(item).feed("so [[ not") == "so [[ not"  # cannot become a reference


def test_an_unknown_reference_is_regenerated_once_then_warned(files):
    a = analyst(BAD, BAD)
    a.add(files["csv"])
    shown = []
    reply = a.ask("What is the horizontal width of plant 1?", on_text=shown.append)
    assert reply.retried and reply.reasons == ["unknown_reference"] and reply.raw == BAD
    assert "unknown_reference" in reply.warning
    assert [t for _, t in a.backend.calls] == [0.0, 0.7]
    text = "".join(shown)
    assert text.count("[[?plant_9.width]]") == 4 and "answering again" in text


def test_a_regenerated_answer_that_passes_has_no_warning(files):
    a = analyst(BAD, GOOD)
    a.add(files["traits_json"])
    reply = a.ask("What is the total root length?")
    assert reply.retried and reply.reasons == [] and reply.warning is None and reply.raw == GOOD


def test_a_lone_field_concluding_an_open_question_is_named_for_the_reader(files):
    a = analyst(GOOD, GOOD)
    a.add(files["traits_json"])
    shown = []
    open_reply = a.ask("Summarize the evidence.", on_text=shown.append)  # names no field
    value = format_value("total_length", files["sk"].traits.total_length, "cm")
    assert open_reply.text.endswith(f"Answer: {value} (total root length)") and "".join(shown) == open_reply.text
    named = a.ask("What is the total root length?")  # the question names it: the value alone
    assert named.text.endswith(f"Answer: {value}")


# --------------------------------------------------------------------------- the loop


def lines(*text):
    todo = list(text)

    def input_fn(prompt):
        if not todo:
            raise EOFError
        return todo.pop(0)

    return input_fn, todo


def test_run_chat_handles_commands_and_questions(files):
    a = analyst(GOOD)
    out = io.StringIO()
    input_fn, todo = lines(
        "/plants",
        "What is the total root length?",
        f"/add {files['traits_json']}",
        "/plants",
        "/evidence",
        "",
        "What is the total root length?",
        "/remove y",
        "/remove y",
        "/frobnicate",
        "/help",
        "/quit",
        "never read",
    )
    rc = run_chat(a, [files["dir"] / "missing.ply"], input_fn=input_fn, out=out)
    text = out.getvalue()
    assert rc == 0 and todo == ["never read"]
    assert "error: " in text and "missing.ply: file does not exist" in text
    assert "rootscope chat with scripted; no plants loaded." in text and "/evidence" in text
    assert text.count("No plants loaded yet: /add FILE") == 2  # /plants, then the question
    assert "added y from" in text and "y  (cm, from" in text
    assert "[Evidence]\nPlant. Species: not given." in text
    value = format_value("total_length", files["sk"].traits.total_length, "cm")
    assert f"Answer: {value}\n" in text and "warning" not in text
    assert "removed y" in text and "no plant named 'y'" in text
    assert "unknown command /frobnicate" in text and "/remove NAME  drop a plant" in text
    assert len(a.backend.calls) == 1


def test_run_chat_warns_after_a_failed_retry_and_ends_on_eof_or_ctrl_c(files):
    a = analyst(BAD, BAD)
    out = io.StringIO()
    input_fn, _ = lines("What is the width?")
    assert run_chat(a, [files["traits_json"]], input_fn=input_fn, out=out) == 0
    text = out.getvalue()
    assert "1 plant(s) loaded: y." in text
    assert "\nwarning: the answer failed the evidence check twice (unknown_reference)\n" in text

    def interrupt(prompt):
        raise KeyboardInterrupt

    assert run_chat(analyst(), input_fn=interrupt, out=io.StringIO()) == 0


# --------------------------------------------------------------------------- the shipped model


def _tiny():
    from rootscope.lm.default import TINY_DIR

    if not (TINY_DIR / "config.json").is_file():
        pytest.skip("the tiny analyst is not installed")
    return TINY_DIR


def test_tiny_analyst_is_small_and_documented():
    d = _tiny()
    assert (d / "model.safetensors").stat().st_size <= 25 * 2**20
    card = (d / "README.md").read_text()
    assert "trained from" in card and "val_answer_loss_after" in card
    assert (d / "reference.json").is_file() and (d / "tokenizer.json").is_file()


def test_shipped_analyst_is_a_small_documented_adapter_with_its_reads():
    from rootscope.lm.default import DEFAULT_DIR

    if not (DEFAULT_DIR / "adapter_config.json").is_file():
        pytest.skip("the default analyst is not installed")
    assert (DEFAULT_DIR / "adapter_model.safetensors").stat().st_size <= 10 * 2**20
    info = json.loads((DEFAULT_DIR / "rootscope.json").read_text())
    assert info["prompt_format"] == "chat" and info["base"]["name"] == "SmolLM2-135M-Instruct"
    card = (DEFAULT_DIR / "README.md").read_text()
    assert "Where its knowledge comes from" in card and "zero-shot" in card and "test plants" in card
    assert (DEFAULT_DIR / "reads.json").is_file() and (DEFAULT_DIR / "reference.json").is_file()


@pytest.mark.slow  # ~8 s; tests/web/test_browser.py and test_live.py chat about the demo scan in make test
def test_rootscope_chat_answers_about_the_demo_scan_with_the_tiny_model():
    """The whole path a user types: rootscope chat --model DIR SCAN, a question, /quit."""
    import os
    import subprocess
    import sys

    tiny = _tiny()
    demo = Path(__file__).resolve().parents[2] / "src" / "rootscope" / "data" / "demo_root.ply"
    # one torch/BLAS thread: on 2 shared cores two threads spin against each other and the
    # other tests' work (about 9 s instead of 20+ s here); the answer is the same
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    r = subprocess.run(
        [sys.executable, "-m", "rootscope.cli", "chat", "--model", str(tiny), str(demo)],
        check=False,
        input="/plants\nWhat is the total root length of this plant?\n/quit\n",
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "demo_root" in out
    assert "Evidence:" in out and "Answer:" in out
    # references rendered to values; the mm scan is read in the analyst's cm (its reference.json)
    assert re.search(r"\d cm", out)
    if "[[" in out:  # a malformed or unknown reference is never passed silently
        assert "warning: the answer failed the evidence check" in out
