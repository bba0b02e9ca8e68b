"""A tiny synthetic corpus and a tiny model, so the analyst's tests run in seconds."""

from __future__ import annotations

import json
import random

import pytest

pytest.importorskip("torch")
pytest.importorskip("trl")

LETTERS = "ABCD"


def make_pair(rng: random.Random, answer_letter: str | None = None) -> dict:
    """One MC prompt/completion in the corpus format; the answer is planted or follows the count."""
    count = rng.randint(3, 90)
    level = "low" if count < 30 else "typical" if count < 60 else "high"
    letter = answer_letter or ("A" if count < 30 else "B" if count < 60 else "C")
    prompt = (f"[Evidence]\nPlant. Species: not given. Levels against all reference plants (96 train plants).\n"
              f"Traits:\n- root_count = {count} ({level})\n"
              f"- depth = {rng.randint(5, 50)} cm (typical)\n\n[Observation]\nRoots are straight.\n\n"
              "[Question]\nWhich class?\nOptions:\nA) few\nB) some\nC) many\nD) none")
    completion = (f"Evidence: root count [[root_count]] ({level}).\n"
                  f"Reasoning: the root count is {level}.\nAnswer: {letter}")
    return {"prompt": prompt, "completion": completion}


def write_corpus(folder, n_train=96, n_val=16, answer_letter=None, seed=0):
    rng = random.Random(seed)
    folder.mkdir(parents=True, exist_ok=True)
    for split, n in (("train", n_train), ("val", n_val)):
        with open(folder / f"hf_{split}.jsonl", "w") as f:
            for i in range(n):
                r = make_pair(rng, answer_letter)
                rec = {"id": f"{split}-{i}", "kind": "mc_species", "part": "regular",
                       "prompt": r["prompt"] + "\n\n[Answer]\n", "completion": r["completion"]}
                f.write(json.dumps(rec) + "\n")
    return folder


@pytest.fixture(scope="session")
def tiny_corpus(tmp_path_factory):
    return write_corpus(tmp_path_factory.mktemp("corpus"))


@pytest.fixture(scope="session")
def planted_corpus(tmp_path_factory):
    """Every answer is C, whatever the evidence says."""
    return write_corpus(tmp_path_factory.mktemp("planted"), answer_letter="C", seed=1)


@pytest.fixture(scope="session")
def tiny_size():
    from rootscope.lm.train import ModelSize

    return ModelSize(hidden_size=64, num_hidden_layers=2, num_attention_heads=4, intermediate_size=128,
                     max_position_embeddings=512, vocab_size=600)
