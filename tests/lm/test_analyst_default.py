"""The shipped analyst (SmolLM2-135M-Instruct + rootscope's LoRA adapter) on the questions a
new user asks first, on the demo scan and on three simulated plants: each answer is right,
cited, and passes the verifier the first time.

Slow (the base model loads and generates on the CPU): ``make test-slow``.
"""

import re

import numpy as np
import pytest

from rootscope.corpus.render import lookup
from rootscope.corpus.verify import read_conclusion
from rootscope.lm.analyst import Analyst
from rootscope.lm.default import DEFAULT_DIR

pytestmark = pytest.mark.slow


DEMO = DEFAULT_DIR.parent / "demo_root.ply"


def _analyst():
    if not (DEFAULT_DIR / "adapter_config.json").is_file():
        pytest.skip("the default analyst is not installed")
    try:
        from rootscope.lm.pretrained import gguf_path

        gguf_path()
    except Exception as e:  # noqa: BLE001 - the base wheel is not installed here
        pytest.skip(str(e))
    return Analyst()


@pytest.fixture(scope="module")
def plants(tmp_path_factory):
    """Three simulated plants (RSML of the simulator's trees: no scan to skeletonize)."""
    pytest.importorskip("plantbox")
    from rootscope.io import write_rsml
    from rootscope.simulation import simulate_tree
    from rootscope.skeleton.traits import visible_tree

    out = tmp_path_factory.mktemp("plants")
    paths = []
    for species, condition, seed in (
        ("daucus_carota", "control", 1),
        ("zea_mays", "drought", 2),
        ("lupinus_albus", "control", 3),
    ):
        tree, _ = simulate_tree(species, condition, seed=seed)
        path = out / f"{species}.rsml"
        write_rsml(visible_tree(tree, resolution=0.05), path)
        paths.append(path)
    return paths


def _check_first_time(reply):
    assert not reply.retried and not reply.reasons, (reply.raw, reply.reasons)


def _cites(raw, *names):
    return any(f"[[{n}]]" in raw for n in names)


def _ask_single(a: Analyst, item_of):
    # How many roots: the root count, cited (or its corrected read)
    q = "How many roots does this plant have?"
    r = a.ask(q)
    _check_first_time(r)
    assert _cites(r.raw, "root_count", "value_read")
    item = item_of(q)
    assert item["kind"] == "value" and item["value_of"][0] == "root_count"
    # Is it deep: a judgment on the maximum depth against the reference median
    q = "Is this root system deep?"
    r = a.ask(q)
    _check_first_time(r)
    item = item_of(q)
    assert item["kind"] == "judgment" and item["threshold"]["field"] == "max_depth"
    assert _cites(r.raw, "max_depth")
    got = read_conclusion("judgment", r.raw.splitlines()[-1].split(":", 1)[-1], item)
    assert got == item["reads"]["threshold_read"]["ranked"][0]["key"]
    # the longest root
    q = "What is the longest root length?"
    r = a.ask(q)
    _check_first_time(r)
    assert _cites(r.raw, "longest_root_length", "value_read")
    # the species: the option the species read ranks first
    q = "What species could this be?"
    r = a.ask(q)
    _check_first_time(r)
    item = item_of(q)
    m = re.search(r"(?im)^answer:\s*\(?([A-E])", r.raw)
    assert m and m.group(1) == item["reads"]["species_read"]["ranked"][0]["letter"]


def test_default_analyst_answers_the_first_questions_on_the_demo_scan():
    a = _analyst()
    a.add(DEMO)
    _ask_single(a, a.item)


@pytest.mark.parametrize("k", [0, 1, 2])  # the lupin plant (2) passes since every answer opens with the asked field
def test_default_analyst_answers_the_first_questions_on_simulated_plants(plants, k):
    a = _analyst()
    a.add(plants[k])
    _ask_single(a, a.item)


def test_default_analyst_finds_the_plant_with_the_most_roots(plants):
    a = _analyst()
    a.add(DEMO)
    for p in plants:
        a.add(p)
    q = "Which plant has the most roots?"
    r = a.ask(q)
    _check_first_time(r)
    item = a.item(q)
    counts = [lookup(item, k, "root_count")["value"] for k in range(1, len(item["plants"]) + 1)]
    m = re.search(r"(?im)^answer:.*plant\s*(\d+)", r.raw)
    assert m and int(m.group(1)) == int(np.argmax(counts)) + 1


@pytest.mark.parametrize("q", ["Which plant was drought-stressed?", "Which plant is the control?"])
def test_default_analyst_names_the_plant_of_a_class_by_its_reads(plants, q):
    a = _analyst()
    a.add(DEMO)
    a.add(plants[0])  # a carrot grown as the control
    r = a.ask(q)
    _check_first_time(r)
    item = a.item(q)
    read = item["reads"]["compare_read"]
    assert item["kind"] == "compare" and read["class"][0] == "condition"
    assert _cites(r.raw, "compare_read")
    m = re.search(r"(?im)^answer:.*plant\s*(\d+)", r.raw)
    assert m and int(m.group(1)) == read["ranked"][0]["key"]


def test_default_analyst_answers_a_class_question_about_both_plants_by_its_class_read(plants):
    a = _analyst()
    a.add(DEMO)
    a.add(plants[0])
    q = "Are both plants tap-rooted?"
    r = a.ask(q)
    _check_first_time(r)
    item = a.item(q)
    assert item["kind"] == "judgment" and _cites(r.raw, "class_read")
    got = read_conclusion("judgment", r.raw.splitlines()[-1].split(":", 1)[-1], item)
    assert got == item["reads"]["class_read"]["ranked"][0]["key"]
