"""The compact prompt keeps every value, level, species and option of the corpus prompt."""

from __future__ import annotations

import re

import pytest

from rootscope.corpus.build import prompt_text
from rootscope.corpus.evidence import LEVELS
from rootscope.corpus.fields import FIELDS
from rootscope.corpus.render import format_value
from rootscope.errors import RootscopeError
from rootscope.lm.prompting import ANSWER_SUFFIX, format_prompt, to_compact
from rootscope.lm.train import strip_evidence


def _item(n_plants: int, species_label=None, options=None) -> dict:
    plants = []
    for k in range(1, n_plants + 1):
        fields = {
            f.name: {"value": 0.0137 * (i + 1) * 10 ** (i % 4) * k, "level": LEVELS[(i + k) % 5]}
            for i, f in enumerate(FIELDS)
        }
        fields["width"] = {"value": None, "level": None}
        plants.append(
            {
                "index": k,
                "species_label": species_label,
                "reference_label": "Zea mays (40 train plants)"
                if species_label
                else "all reference plants (350 train plants of every species)",
                "fields": fields,
                "observation": f"Plant {k} roots are straight.",
            }
        )
    return {"units": "cm", "plants": plants, "question": "Which plant is deepest?", "options": options}


@pytest.mark.parametrize("n_plants", [1, 3])
def test_compact_prompt_keeps_every_value_and_level(n_plants):
    item = _item(n_plants)
    corpus = prompt_text(item)
    compact = to_compact(corpus)
    lines = compact.splitlines()
    for p in item["plants"]:
        prefix = f"plant_{p['index']}." if n_plants > 1 else ""
        for f in FIELDS:
            e = p["fields"][f.name]
            want = (
                f"{prefix}{f.name} n/a"
                if e["value"] is None
                else f"{prefix}{f.name} {format_value(f.name, e['value'], 'cm').split(' ')[0]} {e['level']}"
            )
            assert want in lines, want
    # the question leads; no units, section headers or observation remain
    assert compact.startswith("[Question]\nWhich plant is deepest?\n\n[Evidence]\n")
    assert "[Observation]" not in compact and "Traits:" not in compact
    assert not re.search(r"\d (cm|deg|%)", compact)
    assert compact.count("levels against all plants") == n_plants
    assert len(compact) < 0.75 * len(corpus)


def test_compact_prompt_keeps_species_reference_and_options():
    item = _item(1, species_label="Zea mays (maize)", options=["tap root", "fibrous"])
    compact = to_compact(prompt_text(item))
    assert "Plant: species Zea mays (maize), levels against Zea mays\n" in compact
    assert compact.startswith("[Question]\nWhich plant is deepest?\nOptions:\nA) tap root\nB) fibrous\n\n")


def test_no_evidence_prompt_keeps_its_observation():
    compact = to_compact(strip_evidence(prompt_text(_item(1))))
    assert compact == "[Question]\nWhich plant is deepest?\n\n[Observation]\nPlant 1 roots are straight."


def test_format_prompt_ends_in_one_suffix_in_either_format():
    corpus = prompt_text(_item(1))
    assert format_prompt(corpus) == corpus + ANSWER_SUFFIX
    assert format_prompt(corpus + ANSWER_SUFFIX) == corpus + ANSWER_SUFFIX
    assert format_prompt(corpus + ANSWER_SUFFIX, "compact") == to_compact(corpus) + ANSWER_SUFFIX


def test_bad_prompts_and_formats_are_named():
    with pytest.raises(RootscopeError, match="no \\[Question\\]"):
        to_compact("just some text")
    with pytest.raises(RootscopeError, match="not an evidence line"):
        to_compact("[Evidence]\nroot count is 4\n\n[Question]\nQ?")
    with pytest.raises(RootscopeError, match="unknown prompt format 'short'"):
        format_prompt(prompt_text(_item(1)), "short")
