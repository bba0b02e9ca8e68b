"""The VQA protocol on real corpus-shaped items with scripted backends (no model needed)."""

from __future__ import annotations

import json

import pytest

from rootscope.errors import RootscopeError
from rootscope.lm.backend import Backend, Choice, cut_at_marker
from rootscope.lm.evaluate import (
    answer_item,
    ceiling,
    choices_of,
    da_correct,
    evaluate_vqa,
    markdown_report,
    summarize,
    traceable,
    truth_choice,
    without_evidence,
)


def _item(kind, part="regular", **kw):
    fields = {"root_count": {"value": 61.0, "level": "high"}, "max_depth": {"value": 42.0, "level": "typical"}}
    it = {
        "id": f"{kind}-{part}",
        "kind": kind,
        "part": part,
        "units": "cm",
        "plants": [
            {
                "index": 1,
                "plant_id": "p",
                "species": "zea_mays",
                "reference": "all",
                "fields": fields,
                "observation": "Roots are straight.",
            }
        ],
        "question": "Q?",
        "options": None,
        "threshold": None,
        "profile": None,
        "prompt": "[Evidence]\n- root_count = 61 (high)\n\n[Observation]\nRoots are straight.\n\n[Question]\nQ?",
    }
    it.update(kw)
    return it


ITEMS = [
    _item("value", label={"field": "max_depth", "plant": None, "true_value": 40.0, "measured_value": 42.0}),
    _item("value", "fewshot", label={"field": "max_depth", "plant": None, "true_value": 30.0, "measured_value": 42.0}),
    _item(
        "judgment",
        "fewshot",
        threshold={"value": 35.0, "kind": "count", "field": "root_count", "op": "<"},
        label={"answer": False, "field": "root_count", "true_value": 60.0, "measured_value": 61.0},
    ),
    _item(
        "mc_species",
        "zeroshot",
        options=["maize", "wheat", "pea"],
        label={"letter": "B", "class": "t", "option_keys": ["z", "t", "p"]},
    ),
    _item("inference", label={"condition": "drought"}),
]


class Scripted(Backend):
    """Answers value/inference items by script and MC items by a fixed preference."""

    def __init__(self, answers: dict, prefer: dict):
        self.answers, self.prefer, self.prompts = answers, prefer, []

    def generate(self, prompt, **kw):
        self.prompts.append(prompt)
        yield self.answers[prompt_kind(prompt)]

    def choose(self, prompt, choices, **kw):
        self.prompts.append(prompt)
        want = self.prefer[len(choices)]
        return Choice(
            cut_at_marker("Evidence: root count [[root_count]] (high).\nReasoning: high."),
            [0.0 if c == want else -5.0 for c in choices],
        )


def prompt_kind(prompt):
    return "value" if "Q?" in prompt else "other"


def test_da_scores_values_within_ten_percent_and_conditions_by_name():
    value, value_far, *_ = ITEMS
    good = "Evidence: maximum depth [[max_depth]] (typical).\nReasoning: read.\nAnswer: [[max_depth]]"
    assert da_correct(value, good)  # 42 vs 40: 5 %
    assert not da_correct(value_far, good)  # 42 vs 30: 40 %
    assert not da_correct(value, good.replace("Answer: [[max_depth]]", "Answer: [[root_count]]"))
    assert not da_correct(value, "Evidence: nothing")  # no conclusion
    read = {**value, "reads": {"species_read": {"what": "species", "ranked": [{"key": "zea_mays", "p": 0.9}]}}}
    assert not da_correct(read, good.replace("Answer: [[max_depth]]", "Answer: [[species_read]]"))  # no value
    inf = ITEMS[4]
    assert da_correct(inf, "Evidence: [[max_depth]] (typical).\nAnswer: water deficit (drought)")
    assert not da_correct(inf, "Evidence: [[max_depth]] (typical).\nAnswer: nitrogen deficiency")


def test_mc_choices_and_truth():
    judg, mc = ITEMS[2], ITEMS[3]
    assert choices_of(judg) == ["True", "False"] and truth_choice(judg) == 1
    assert choices_of(mc) == ["A", "B", "C"] and truth_choice(mc) == 1


def test_traceable_rejects_a_written_number_and_an_unknown_reference():
    it = ITEMS[0]
    assert traceable(it, "Evidence: [[max_depth]] (typical).\nAnswer: [[max_depth]]")
    assert not traceable(it, "Evidence: [[max_depth]] (typical).\nAnswer: 42 cm")
    assert not traceable(it, "Evidence: [[plant_3.max_depth]] (typical).\nAnswer: [[max_depth]]")


def test_without_evidence_cannot_render_references():
    it = without_evidence(ITEMS[0])
    assert "[Evidence]" not in it["prompt"] and it["prompt"].startswith("[Observation]")
    assert not da_correct(it, "Evidence: [[max_depth]] (typical).\nAnswer: [[max_depth]]")
    assert ITEMS[0]["plants"][0]["fields"]  # the original is untouched


def _train_items():
    """Six species items of two species, enough for the classical baseline."""
    train = []
    for i in range(6):
        it = json.loads(json.dumps(ITEMS[3]))
        it.update(id=f"tr{i}", split="train")
        it["plants"][0].update(plant_id=f"p{i}", species=("zea_mays", "triticum")[i % 2])
        it["plants"][0]["fields"]["root_count"]["value"] = 10.0 + 50 * (i % 2)
        train.append(it)
    return train


def test_evaluate_reports_every_key_and_part(tmp_path):
    qa = tmp_path / "qa"
    qa.mkdir()
    (qa / "test.jsonl").write_text("".join(json.dumps(i) + "\n" for i in ITEMS))
    (qa / "train.jsonl").write_text("".join(json.dumps(i) + "\n" for i in _train_items()))
    good_value = "Evidence: maximum depth [[max_depth]] (typical).\nReasoning: read.\nAnswer: [[max_depth]]"
    model = Scripted({"value": good_value, "other": good_value}, prefer={2: "False", 3: "B"})
    base = Scripted({"value": "no answer", "other": "no answer"}, prefer={2: "True", 3: "A"})
    rep = evaluate_vqa(qa, model, base_backend=base, no_evidence_backend=model, mc_protocol="letter")
    for key in ("mc", "da", "mc_fewshot", "da_fewshot", "mc_zeroshot", "da_zeroshot", "by_kind"):
        assert key in rep
    assert rep["mc"] == 1.0 and rep["n_mc"] == 2  # judgment False, species B
    assert rep["da"] == pytest.approx(1 / 3, abs=1e-3)  # value 42 vs 40 right, vs 30 wrong, inference unreadable
    assert rep["mc_zeroshot"] == 1.0 and rep["da_fewshot"] == 0.0
    assert rep["ablations"]["no_finetune"]["mc"] == 0.0 and rep["ablations"]["no_finetune"]["da"] == 0.0
    assert rep["ablations"]["no_evidence"]["da"] == 0.0  # its references render to nothing
    assert rep["by_kind"]["judgment"]["mc"] == 1.0
    assert "classical" in rep["ablations"]
    assert all("[Evidence]" not in p for p in model.prompts[-len(ITEMS) :])  # no_evidence prompts
    md = markdown_report(rep, "rootscope evaluate vqa qa")
    assert "| rootscope analyst | 1.00 | 0.33 |" in md and "no_finetune" in md
    assert rep["ceiling"] is None  # these items carry no reference answers
    # the train split: the model's own data, with no classifier scored on what it learned
    tr = evaluate_vqa(qa, model, split="train", mc_protocol="letter")
    assert tr["split"] == "train" and tr["n_items"] == 6 and "classical" not in tr["ablations"]
    assert "6 train items" in markdown_report(tr)


def test_ceiling_scores_the_corpus_answers_like_a_model():
    good = "Evidence: maximum depth [[max_depth]] (typical).\nReasoning: read.\nAnswer: [[max_depth]]"
    items = [
        dict(ITEMS[0], answer=good),
        dict(ITEMS[1], answer=good),
        dict(ITEMS[2], answer="Evidence: root count [[root_count]] (high).\nReasoning: above.\nAnswer: False"),
    ]
    c = ceiling(items)
    # the skeleton's 42 is within 10 % of a true 40, not of a true 30: the reader cannot do better
    assert c["da"] == 0.5 and c["mc"] == 1.0 and c["by_kind"]["value"]["n"] == 2


def test_summarize_counts_traceable_answers():
    recs = [
        {
            "mode": "mc",
            "part": "regular",
            "kind": "judgment",
            "correct": True,
            "traceable": True,
            "reasons": [],
            "seconds": 0.1,
        },
        {
            "mode": "da",
            "part": "zeroshot",
            "kind": "value",
            "correct": False,
            "traceable": False,
            "reasons": ["number_outside_reference"],
            "seconds": 0.3,
        },
    ]
    s = summarize(recs)
    assert s["traceable"] == 0.5 and s["verifier_pass"] == 0.5 and s["da_zeroshot"] == 0.0


class Cloze(Scripted):
    """Scores option texts by a keyword; the letter protocol would pick option A."""

    def __init__(self, keyword):
        super().__init__({"value": "x", "other": "x"}, prefer={2: "True", 3: "A", 5: "A"})
        self.keyword, self.calls = keyword, []

    def cloze(self, prompt, stop, head, continuations, **kw):
        self.calls.append((stop, head, continuations))
        prefix = "Evidence: root count [[root_count]] (high).\n" + head
        return Choice(prefix, [0.0 if self.keyword in c else -1.0 for c in continuations])


def _qa(tmp_path, items):
    qa = tmp_path / "qa"
    qa.mkdir(parents=True)
    (qa / "test.jsonl").write_text("".join(json.dumps(i) + "\n" for i in items))
    (qa / "train.jsonl").write_text("".join(json.dumps(i) + "\n" for i in _train_items()))
    return qa


def test_cloze_protocol_scores_the_option_names_where_the_answer_names_the_class(tmp_path):
    from rootscope.corpus.templates import CONDITION_OPTIONS, SYSTEM_OPTIONS

    species = dict(ITEMS[3], id="sp", options=["Zea mays (maize)", "Triticum aestivum (wheat)", "Pisum sativum (pea)"])
    system = dict(
        ITEMS[3],
        id="sy",
        kind="mc_system_type",
        options=[SYSTEM_OPTIONS[k] for k in ("heart", "tap", "fibrous")],
        label={"letter": "B", "class": "tap", "option_keys": ["heart", "tap", "fibrous"]},
    )
    condition = dict(
        ITEMS[3],
        id="co",
        kind="mc_condition",
        options=list(CONDITION_OPTIONS.values()),
        label={"letter": "A", "class": "control", "option_keys": list(CONDITION_OPTIONS)},
    )
    model = Cloze("wheat")
    rep = evaluate_vqa(_qa(tmp_path, [species, system, ITEMS[2]]), model, mc_protocol="cloze")
    assert rep["mc_protocol"] == "cloze"
    recs = {r["id"]: r for r in rep["items"]}
    assert recs["sp"]["protocol"] == "cloze" and recs["sp"]["prediction"] == "B" and recs["sp"]["correct"]
    assert recs["sp"]["answer"].endswith("consistent with the profile of Triticum aestivum (wheat)\nAnswer: B")
    stop, head, conts = model.calls[1]
    assert stop == "\n" and head == "Reasoning: these levels are consistent with the profile of "
    assert conts == ["a heart root system", "a tap root system", "a fibrous root system"]
    assert recs["sy"]["prediction"] == "A"  # no option says "wheat": the first of the tied scores
    # conditions and judgments keep the letter
    co = answer_item(model, condition)
    assert co["protocol"] == "letter" and co["prediction"] == "A" and len(model.calls) == 2
    assert recs[ITEMS[2]["id"]]["protocol"] == "letter"
    assert "MC protocol: species and root system types" in markdown_report(rep)
    letter = evaluate_vqa(_qa(tmp_path / "b", [species]), Cloze("wheat"))  # the default
    assert letter["mc_protocol"] == "letter" and letter["items"][0]["protocol"] == "letter"
    assert letter["items"][0]["prediction"] == "A"


def test_a_backend_that_cannot_score_text_is_scored_by_the_letter(tmp_path):
    qa = _qa(tmp_path, [ITEMS[3]])
    rep = evaluate_vqa(qa, Scripted({"value": "x", "other": "x"}, prefer={3: "B"}), mc_protocol="cloze")
    assert rep["items"][0]["protocol"] == "letter" and rep["mc"] == 1.0
    with pytest.raises(RootscopeError, match="unknown MC protocol"):
        evaluate_vqa(qa, Scripted({}, prefer={}), mc_protocol="best")


def test_a_classical_baseline_that_cannot_train_does_not_lose_the_models_results(tmp_path):
    """The train items hold no condition labels: the baseline is skipped, the rest is reported."""
    from rootscope.corpus.templates import CONDITION_OPTIONS

    condition = dict(
        ITEMS[3],
        id="co",
        kind="mc_condition",
        options=list(CONDITION_OPTIONS.values()),
        label={"letter": "A", "class": "control", "option_keys": list(CONDITION_OPTIONS)},
    )
    said = []
    rep = evaluate_vqa(_qa(tmp_path, [condition]), Scripted({}, prefer={5: "A"}), progress=said.append)
    assert rep["mc"] == 1.0
    assert rep["ablations"]["classical"]["mc"] is None
    assert "fewer than two condition classes" in rep["ablations"]["classical"]["error"]
    assert any("classical baseline not run" in s for s in said)
    assert "The classical baseline was not run: classical baseline: the train items give fewer" in markdown_report(rep)


def test_a_sample_per_kind_keeps_the_kinds_mix_of_parts():
    from rootscope.lm.evaluate import select

    # the corpus groups a kind's items by part; the sample must not be its first N
    items = [
        {"kind": "value", "part": p, "n": i} for i, p in enumerate(["regular"] * 6 + ["fewshot"] * 3 + ["zeroshot"] * 3)
    ]
    items += [{"kind": "compare", "part": "regular", "n": 100}]
    got = select(items, 4)
    assert [it["part"] for it in got if it["kind"] == "value"] == ["regular", "regular", "fewshot", "zeroshot"]
    assert [it["n"] for it in got] == sorted(it["n"] for it in got)  # corpus order
    assert sum(it["kind"] == "compare" for it in got) == 1
    assert select(items, None) == items
