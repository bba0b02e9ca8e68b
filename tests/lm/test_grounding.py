"""Grounded decoding: citations only of prompt names, levels as the evidence gives them."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

torch = pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")

from rootscope.lm.backend import LocalBackend, _GroundingProcessor  # noqa: E402
from rootscope.lm.grounding import END, Grammar, Grounding, has_loop  # noqa: E402

TINY = Path(__file__).resolve().parents[2] / "src" / "rootscope" / "data" / "analyst_tiny"

ONE = (
    "[Evidence]\nPlant. Species: not given. Levels against all reference plants (96 train plants).\n"
    "Traits:\n- root_count = 60 (typical)\n- depth = 42.6 cm (high)\n- mean_radius = 0.0489 cm (very low)\n\n"
    "[Reads]\nspecies_read: Daucus carota 1.00, then Pisum sativum 0.00\n\n"
    "[Question]\nWould you say the root count of this plant stays below 35? Answer True or False.\n\n[Answer]\n"
)
TWO = (
    "[Evidence]\nPlant 1.\nTraits:\n- plant_1.depth = 63 cm (high)\n\nPlant 2.\nTraits:\n"
    "- plant_2.depth = 43.4 cm (typical)\n\n[Reads]\ncompare_read: plant 1 0.90, then plant 2 0.10\n\n"
    "[Question]\nWhich plant is deeper?\n\n[Answer]\n"
)


def test_grammar_reads_fields_levels_reads_and_threshold():
    g = Grammar.from_prompt(ONE)
    assert g.levels == {
        "root_count": "typical",
        "depth": "high",
        "mean_radius": "very low",
        "species_read": None,
        "threshold": None,  # the question states a number
    }
    g2 = Grammar.from_prompt(TWO)
    assert set(g2.levels) == {"plant_1.depth", "plant_2.depth", "compare_read"}
    assert Grammar.from_prompt("[Question]\nHow deep is it?\n\n[Answer]\n") is None  # no evidence: free


R = "Evidence: root count [[root_count]] (typical).\nReasoning: "


@pytest.mark.parametrize(
    "text, ok",
    [
        ("Evidence: hierarchical depth ", True),
        ("Evidence: hierarchical depth [[de", True),
        ("Evidence: hierarchical depth [[dx", False),
        ("Evidence: hierarchical depth [[depth]]", True),
        ("Evidence: horizontal width [[width]]", False),  # not in the prompt
        ("Evidence: hierarchical depth [[depth]] (hi", True),
        ("Evidence: hierarchical depth [[depth]] (high)", True),
        ("Evidence: hierarchical depth [[depth]] (low)", False),
        ("Evidence: hierarchical depth [[depth]] (very", False),
        ("Evidence: mean root radius [[mean_radius]] (very", True),
        (R + "[[species_read]] (ranks", True),  # a read has no level
        ("[[depth]] (high), then [[root_count]] (typical).", False),  # an answer opens with its evidence
        ("Ev", True),
        # each citation of the Evidence line after its own label (corpus.labels)
        ("Evidence: depth ", False),  # no field's label
        ("Evidence: root count [[de", False),  # another field's label
        ("Evidence: the depth is [[depth]] (high)", False),  # prose in the Evidence line
        ("Evidence: root count [[root_count]] (typical),", True),  # half the separator
        ("Evidence: root count [[root_count]] (typical), and hierarchical depth [[depth]] (high).", True),
        (R + "the root count [[root_count]] (typical)", True),
        (R + "the root count [[de", False),  # after a label, that field
        (R + "deeper than [[depth]] (high)", True),
        (R + "the root radii [[de", False),  # a synonym binds too (corpus.labels.SYNONYMS)
        (R + "the root radii [[mean_radius]] (very low)", True),
    ],
)
def test_valid(text, ok):
    open_question = ONE.replace(ONE[ONE.index("[Question]") :], "[Question]\nSummarize the evidence.\n")
    assert Grammar.from_prompt(open_question).valid(text) is ok


def test_several_plants_need_their_prefix():
    g = Grammar.from_prompt(TWO)
    o = g.opening() + ", "
    assert not g.valid(o + "hierarchical depth [[depth")
    assert g.valid(o + "hierarchical depth of plant 2 [[plant_2.de")
    one = o + "hierarchical depth of plant 1 [[plant_1.depth]] (high), "
    assert g.valid(one + "plant 2 [[plant_2.de") and not g.valid(one + "plant 2 [[plant_1")
    assert not g.valid(o + "plant 2 [[plant_2.de")  # "plant 2" alone goes on with the field before it
    assert not g.valid(one + "hierarchical depth of plant 1 [[plant_1")  # each field once
    assert not g.valid(o + "hierarchical depth [[plant_2")  # whose depth: "of plant k" says
    assert g.forced(o + "hierarchical depth of plant 2 [[plant_2.de") == "pth]] (typical)"
    assert g.forced(o + "hierarchical depth of plant ") is None  # two ways on
    assert g.forced(one + "plant 2 [[plant_2.depth]] (") == "typical)"
    assert g.forced(one + "pl") == "ant 2 [[plant_2.depth]] (typical)"


def test_an_evidence_line_that_fits_no_citation_goes_on_with_the_nearest_one():
    g = Grammar.from_prompt(ONE)
    t = "Evidence: root count [[root_count]] (typical), "
    assert g.nearest_part(t, " radius") == "mean root radius [[mean_radius]] (very low)"
    assert g.nearest_part(t, "xyz") == "hierarchical depth [[depth]] (high)"  # the first not cited yet
    assert g.nearest_part(t[:-1], " radius") == " mean root radius [[mean_radius]] (very low)"  # after ","
    assert g.nearest_part(t + "mean root radius [[mean_radius]] (very low).\n", "x") is None  # past the line


JUDGE = ONE.replace(
    "species_read: Daucus carota 1.00, then Pisum sativum 0.00\n",
    "species_read: Daucus carota 1.00, then Pisum sativum 0.00\nthreshold_read: False 0.97, then True 0.03\n",
)
OPEN = "Evidence: threshold read [[threshold_read]], root count [[root_count]] (typical).\nReasoning: "


def test_the_question_read_is_cited_first():
    g = Grammar.from_prompt(JUDGE)
    assert g.key_read == "threshold_read" and Grammar.from_prompt(TWO).key_read == "compare_read"
    assert Grammar.from_prompt(ONE).key_read is None  # no read of this question: nothing enforced
    # the read first, then the field the question names, as every corpus answer opens
    assert g.forced("") == "Evidence: threshold read [[threshold_read]], root count [[root_count]] (typical)"
    assert g.valid("Evidence: thr") and not g.valid("Evidence: root count")
    assert not g.valid("Evidence: threshold read [[threshold_read]], hierarchical depth")
    assert g.valid(OPEN)
    asked = "Would you say the root count of this plant stays below 35?"
    deep = Grammar.from_prompt(JUDGE.replace(asked, "Is it deep?"))
    assert deep.asked == "max_depth" and deep.opening() == "Evidence: threshold read [[threshold_read]]"  # not here
    two = TWO.replace("Which plant is deeper?", "Which plant has the greatest hierarchical depth?")
    assert Grammar.from_prompt(two).opening() == (
        "Evidence: comparison read [[compare_read]], hierarchical depth of plant 1 [[plant_1.depth]] (high)"
    )
    named = Grammar.from_prompt(two.replace("Which plant", "Is plant 2 the one that"))
    assert named.asked_plant == 2 and "of plant 2 [[plant_2.depth]] (typical)" in named.opening()
    value = Grammar.from_prompt(ONE.replace(ONE[ONE.index("[Question]") :], "[Question]\nHow thick are the roots?\n"))
    assert value.opening() == "Evidence: mean root radius [[mean_radius]] (very low)"  # no read: the field alone


def test_a_read_rank_is_copied():
    g = Grammar.from_prompt(JUDGE)
    assert g.valid(OPEN + "the threshold read ranks Fa")
    assert not g.valid(OPEN + "the threshold read ranks True")
    assert g.forced(OPEN + "the threshold read ranks ") == "False first"
    g2 = Grammar.from_prompt(TWO)
    assert g2.forced(g2.opening() + ".\nReasoning: the comparison read ranks ") == "plant 1 first"
    # "ranks" goes on with a space and the words: "the class read ranksplant_plant_..." came out before
    assert g.forced(OPEN + "the threshold read ranks") == " False first"
    assert not g.valid(OPEN + "the threshold read ranksplant_") and not g.valid(OPEN + "the threshold read ranksiles")
    assert g.valid(OPEN + "the threshold read ranks")


def test_a_stated_comparison_holds():
    g = Grammar.from_prompt(JUDGE)  # root_count = 60, threshold 35
    assert g.values["threshold"] == 35.0
    assert g.valid(OPEN + "[[root_count]] > [[threshold]]")
    assert not g.valid(OPEN + "[[root_count]] <")  # nothing it could be below
    assert not g.valid(OPEN + "[[root_count]] < [[threshold]]")
    g2 = Grammar.from_prompt(TWO)  # plant_1.depth 63 > plant_2.depth 43.4
    o = g2.opening() + ".\nReasoning: "
    assert g2.valid(o + "[[plant_1.depth]] > [[plant_2.depth]]")
    assert not g2.valid(o + "[[plant_1.depth]] < [[plant_")
    assert not g2.valid(o + "[[plant_2.depth]] >")


def test_the_answer_is_a_form_of_the_question_and_follows_its_cited_read():
    g = Grammar.from_prompt(JUDGE)
    assert g.answers("") == ["True", "False"]
    assert g.answers(OPEN) == ["False"]  # cites the read, no reason to differ
    excuse = OPEN.replace("Reasoning: ", "Reasoning: although the threshold read ranks False first, ")
    assert g.answers(excuse) == ["True", "False"]
    assert not g.valid(OPEN + "x.\nAnswer: True")
    assert g.valid(OPEN + "x.\nAnswer: Fal")
    assert g.forced(OPEN + "x.\nAnswer:") == " False"
    assert g.forced(OPEN + "x.\nAnswer: False") == END
    assert not g.valid(OPEN + "x.\nAnswer: False, because")
    assert g.can_end(OPEN + "x.\nAnswer: False") and not g.can_end(OPEN + "x.")


def test_a_question_without_its_read_takes_the_forms_of_its_kind():
    # what the verifier reads as the conclusion of the question's kind (verify.read_conclusion)
    g = Grammar.from_prompt(ONE)  # a judgment whose threshold read is missing: the evidence decides
    assert g.key_read is None and g.kind == "judgment" and g.test == ("root_count", "<")
    assert g.answers() == ["False"]  # 60 roots do not stay below 35
    assert not g.valid("Evidence: hierarchical depth [[depth]] (high).\nReasoning: deep.\nAnswer: deep")
    assert g.forced("Evidence: hierarchical depth [[depth]] (high).\nReasoning: deep.\nAnswer:") == " False"
    above = Grammar.from_prompt(ONE.replace("stays below 35", "is above 35"))
    assert above.test == ("root_count", ">") and above.answers() == ["True"]
    asked = "Would you say the root count of this plant stays below 35?"
    open_ = Grammar.from_prompt(ONE.replace(asked, "Would you say so?"))
    assert open_.kind == "judgment" and open_.test is None and open_.answers() == ["True", "False"]
    value = Grammar.from_prompt(ONE.replace(ONE[ONE.index("[Question]") :], "[Question]\nSummarize the evidence.\n"))
    assert value.kind == "value" and value.answers() == ["[[root_count]]", "[[depth]]", "[[mean_radius]]"]
    radius = Grammar.from_prompt(ONE.replace(ONE[ONE.index("[Question]") :], "[Question]\nHow thick are the roots?\n"))
    assert radius.asked == "mean_radius" and radius.answers() == ["[[mean_radius]]"]  # the field it names
    two = Grammar.from_prompt(TWO.replace("compare_read: plant 1 0.90, then plant 2 0.10\n", ""))
    assert two.key_read is None and two.kind == "compare" and two.answers() == ["plant 1", "plant 2"]
    bare = TWO.replace("compare_read: plant 1 0.90, then plant 2 0.10\n", "")
    which = "Which of the two plants was drought-stressed?"
    drought = Grammar.from_prompt(bare.replace("Which plant is deeper?", which))
    assert drought.kind == "compare" and drought.answers() == ["plant 1", "plant 2"]
    soil = Grammar.from_prompt(bare.replace("Which plant is deeper?", "Was plant 1 drought-stressed?"))
    assert soil.kind == "inference" and "drought" in soil.answers() and "soil compaction" in soil.answers()
    done = "Evidence: hierarchical depth of plant 1 [[plant_1.depth]] (high).\nReasoning: deep.\nAnswer: plant 1"
    assert two.valid(done) and two.can_end(done) and not two.can_end(done[:-2])


def test_an_answer_line_that_no_likely_token_fits_goes_on_with_the_form_it_named_last():
    value = Grammar.from_prompt(ONE.replace(ONE[ONE.index("[Question]") :], "[Question]\nSummarize the evidence.\n"))
    text = "Evidence: hierarchical depth [[depth]] (high).\nReasoning: [[mean_radius]] (very low), [[depth]] (high)."
    text += "\nAnswer:"
    assert value.nearest_answer(text) == " [[depth]]"  # the form the answer mentioned last
    assert value.nearest_answer(text + " [[") == "depth]]"
    assert value.nearest_answer(text + " [[ro") == "ot_count]]"  # what the line has begun decides
    assert value.nearest_answer("Evidence: [[depth]] (high).\nReasoning: r.\nAnswer:") == " [[depth]]"
    assert value.nearest_answer("Evidence: [[depth]] (high).\nReasoning: r.") is None  # not on the Answer line
    two = Grammar.from_prompt(TWO.replace("compare_read: plant 1 0.90, then plant 2 0.10\n", ""))
    assert two.nearest_answer("Evidence: x.\nReasoning: r.\nAnswer:") == " plant 1"  # none named: the first


def test_only_the_prompts_plants_can_be_named():
    g = Grammar.from_prompt(TWO)
    o = g.opening() + ", hierarchical depth of plant 1 [[plant_1.depth]] (high).\nReasoning: "
    assert g.valid(o + "plant 2 is shallower than plant 1") and g.valid(o + "plant 1")
    assert not g.valid(o + "plant 3") and not g.valid(o + "plant 20 has") and not g.valid(o + "plants 1 and plant 12 ")
    assert not g.valid(o + "plant 1 and plant 3 have")
    one = Grammar.from_prompt(ONE)
    assert one.plants == [1] and not one.valid("Evidence: hierarchical depth [[depth]] (high).\nReasoning: plant 2")


def test_an_answer_without_forms_ends_with_its_answer_line():
    # a system-type question with no system read and no options: any conclusion, but one line of it
    g = Grammar.from_prompt(ONE.replace(ONE[ONE.index("[Question]") :], "[Question]\nWhat root-system type is it?\n"))
    assert g.kind == "mc_system_type" and g.answers() is None
    done = "Evidence: hierarchical depth [[depth]] (high).\nReasoning: deep.\nAnswer: deep"
    assert g.valid(done) and g.can_end(done)
    assert not g.valid(done + "\nReasoning: again")
    assert not g.can_end("Evidence: hierarchical depth [[depth]] (high).\nReasoning: deep.\nAnswer:")


def test_has_loop():
    assert not has_loop(list(range(60)))
    assert has_loop(list(range(30)) + list(range(6, 30)), window=24)
    assert not has_loop(list(range(30)) + list(range(6, 29)), window=24)


@pytest.fixture(scope="module")
def tokenizer():
    return transformers.AutoTokenizer.from_pretrained(TINY)


class Scripted(torch.nn.Module):
    """A "model" that always wants to write ``script`` (then the end of text): its logits
    rank the script's next token first, the rest by a fixed random order."""

    def __init__(self, tokenizer, script: str, prompt_len: int):
        super().__init__()
        self.tok = tokenizer
        self.ids = tokenizer(script, add_special_tokens=False)["input_ids"] + [tokenizer.eos_token_id]
        self.prompt_len = prompt_len
        self.noise = torch.randn(len(tokenizer), generator=torch.Generator().manual_seed(0))
        self.config = SimpleNamespace(max_position_embeddings=4096)
        self.w = torch.nn.Parameter(torch.zeros(1))
        self.seen = 0

    def forward(self, input_ids=None, cache=None, use_cache=True, **kw):
        self.seen = self.prompt_len if cache is None else self.seen + 1
        k = min(self.seen - self.prompt_len, len(self.ids) - 1)
        logits = self.noise.clone()
        logits[self.ids[k]] = 100.0
        return SimpleNamespace(logits=logits.view(1, 1, -1), cache=True)


def _answer(tokenizer, script, grounded, max_new_tokens=80):
    be = LocalBackend(None, device="cpu", model=Scripted(tokenizer, script, 0), tokenizer=tokenizer, grounded=grounded)
    prompt_len = len(be._ids(be.format(ONE)))
    be.model.prompt_len = prompt_len
    return be.complete(ONE, max_new_tokens=max_new_tokens)


def test_generate_copies_the_level_and_refuses_unknown_fields(tokenizer):
    script = "Evidence: root count [[root_count]] (high), radius [[radius]] (low).\nAnswer: False"
    free = _answer(tokenizer, script, grounded=False)
    assert "[[root_count]] (high)" in free and "[[radius]]" in free
    grounded = _answer(tokenizer, script, grounded=True)
    assert "[[root_count]] (typical)" in grounded
    assert "[[radius]]" not in grounded
    g = Grammar.from_prompt(ONE)
    import re

    for name in re.findall(r"\[\[([a-z0-9_.]+)\]\]", grounded):
        assert name in g.levels


def test_a_loop_is_ended_with_the_answer(tokenizer):
    loop = "the roots are long and thin, with many roots near the top of the system. " * 8
    start = "Evidence: hierarchical depth [[depth]] (high).\nReasoning: "
    out = _answer(tokenizer, start + loop, grounded=True, max_new_tokens=120)
    assert "Answer:" in out
    assert len(out) < len(start + loop)


def test_a_reasoning_that_runs_into_the_budget_still_concludes(tokenizer):
    names = "alpha beta gamma delta epsilon zeta eta theta iota kappa".split()
    words = " ".join(f"{a} meets {b}," for a in names for b in names if a != b)  # no run repeats: no loop
    script = "Evidence: root count [[root_count]] (typical).\nReasoning: " + words  # far past 80 tokens
    out = _answer(tokenizer, script, grounded=True, max_new_tokens=80)
    assert out.rstrip().endswith("Answer: False")  # 60 roots do not stay below 35: the one form


def test_batch_processor_masks_all_but_the_grounded_token(tokenizer):
    g = Grammar.from_prompt(ONE)
    text = "Evidence: root count [[root_count]] ("
    ids = tokenizer(text, add_special_tokens=False)["input_ids"]
    width = 3
    input_ids = torch.tensor([[0] * width + ids])
    scores = torch.zeros(1, len(tokenizer))
    wrong = tokenizer("high", add_special_tokens=False)["input_ids"][0]
    scores[0, wrong] = 10.0
    out = _GroundingProcessor(tokenizer, width, [g])(input_ids, scores.clone())
    pick = int(out[0].argmax())
    assert torch.isinf(out[0]).sum() == len(tokenizer) - 1
    assert Grounding(g, tokenizer).allows(text, pick)
    assert "typical".startswith(tokenizer.decode([pick]).strip()) and tokenizer.decode([pick]).strip()


def test_no_number_outside_references_and_plant_names():
    g = Grammar.from_prompt(TWO)
    o = g.opening() + ".\nReasoning: "
    assert g.valid(o + "[[plant_2.depth]] (typical); plant 2 is")
    assert g.valid(o + "[[plant_2.de")
    assert not g.valid(o + "depth 4")
    assert not g.valid(o + "count_order_4")


def test_a_loop_inside_a_reference_finishes_it_first(tokenizer):
    g = Grammar.from_prompt(ONE)
    state = Grounding(g, tokenizer)
    state.concluding = True
    pick = state.pick("Evidence: mean root radius [[mean_rad", [], [tokenizer.eos_token_id])
    assert "ius]]".startswith(tokenizer.decode([pick]))  # the name is completed before Answer:
    pick = state.pick("Evidence: mean root radius [[mean_radius]] (very low).", [], [tokenizer.eos_token_id])
    assert "\nAnswer:".startswith(tokenizer.decode([pick]))
