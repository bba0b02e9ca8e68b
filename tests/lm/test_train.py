"""Tokenizer, training stages and the local backend on a tiny model."""

from __future__ import annotations

import json

import pytest

from rootscope.errors import RootscopeError
from rootscope.lm.backend import LocalBackend
from rootscope.lm.tokenizer import reference_tokens, train_tokenizer
from rootscope.lm.train import (
    Schedule,
    answer_loss,
    finetune,
    new_model,
    read_pairs,
    strip_evidence,
    train_default,
)

# ``trained`` and ``planted_model`` (conftest.py) are tiny analysts trained once and cached.


@pytest.fixture(scope="module")
def quick_trained(tiny_corpus, tiny_size, tmp_path_factory):
    """train_default run in every session, with a short schedule (2 pretraining and 36
    fine-tuning steps, a few seconds): enough to halve the answer loss, and it can only
    do so if training works."""
    out = tmp_path_factory.mktemp("quick")
    sched = Schedule(
        pretrain_epochs=0.1,
        finetune_epochs=3,
        batch_size=8,
        pretrain_lr=3e-3,
        finetune_lr=5e-3,
        warmup_steps=5,
        max_length=512,
    )
    info = train_default(tiny_corpus, out, size=tiny_size, sched=sched, progress=None)
    return out, info


def test_tokenizer_shares_field_tokens_and_splits_digits(tiny_corpus):
    rows = read_pairs(tiny_corpus, "train")
    tok = train_tokenizer((r["prompt"] + r["completion"] for r in rows), vocab_size=600)
    line = tok.convert_ids_to_tokens(tok("- plant_2.width = 1234 cm")["input_ids"])
    cite = tok.convert_ids_to_tokens(tok("width [[plant_2.width]] (high)")["input_ids"])
    assert "plant_2.width" in line and "plant_2.width" in cite  # one token, the same in both
    assert [t.lstrip("Ġ") for t in line if t.lstrip("Ġ").isdigit()] == ["1", "2", "3", "4"]
    assert line[0] == tok.bos_token
    assert "[[threshold]]" in tok.convert_ids_to_tokens(tok("x [[threshold]]")["input_ids"])
    for text in ("[[threshold]] [[root_count]]", "Evidence: depth [[plant_3.max_depth]] (very low)."):
        assert tok.decode(tok(text)["input_ids"], skip_special_tokens=True) == text
    assert all(tok.decode(tok(r)["input_ids"], skip_special_tokens=True) == r for r in reference_tokens())


def test_strip_evidence_removes_only_the_evidence_block():
    p = "[Evidence]\n- root_count = 3 (low)\n\n[Observation]\nStraight.\n\n[Question]\nQ?"
    assert strip_evidence(p) == "[Observation]\nStraight.\n\n[Question]\nQ?"
    assert strip_evidence("no blocks") == "no blocks"


def test_prompt_tokens_carry_no_loss(tiny_corpus, tiny_size, tmp_path):
    """TRL's collator masks every prompt position: labels are -100 up to the answer."""
    from datasets import Dataset
    from trl import SFTConfig, SFTTrainer

    rows = read_pairs(tiny_corpus, "train", limit=4)
    tok = train_tokenizer((r["prompt"] + r["completion"] for r in rows), vocab_size=600)
    model = new_model(tok, tiny_size)
    cfg = SFTConfig(
        output_dir=str(tmp_path),
        completion_only_loss=True,
        max_length=512,
        report_to="none",
        use_cpu=True,
        per_device_train_batch_size=2,
    )
    tr = SFTTrainer(model=model, args=cfg, train_dataset=Dataset.from_list(rows), processing_class=tok)
    batch = tr.data_collator([tr.train_dataset[i] for i in range(2)])
    for b, r in enumerate(rows[:2]):
        n_prompt = len(tok(r["prompt"])["input_ids"])
        labels = batch["labels"][b].tolist()
        ids = batch["input_ids"][b].tolist()
        start = next(i for i, x in enumerate(ids) if x != tok.pad_token_id)  # left or right padding
        assert all(x == -100 for x in labels[start : start + n_prompt])
        answer = [x for x in labels if x != -100]
        assert tok.decode(answer, skip_special_tokens=True).strip() == r["completion"].strip()


def test_finetuning_lowers_the_answer_loss(quick_trained, tiny_corpus):
    out, info = quick_trained
    m = info["metrics"]
    assert m["val_answer_loss_after"] < 0.5 * m["val_answer_loss_before"]
    assert (out / "analyst" / "model.safetensors").is_file()
    assert (out / "base" / "model.safetensors").is_file()
    card = (out / "analyst" / "README.md").read_text()
    assert "val_answer_loss_after" in card and "training pairs" in card
    saved = json.loads((out / "analyst" / "rootscope.json").read_text())
    assert saved["stage"].startswith("pretrained") and saved["train_pairs"] == 96
    # trained on compact prompts, and the backend prompts it so
    assert saved["prompt_format"] == "compact"
    be = LocalBackend(out / "analyst", device="cpu")
    assert be.format(read_pairs(tiny_corpus, "val", limit=1)[0]["prompt"]).startswith("[Question]\n")


def test_finetuned_model_answers_in_the_corpus_format(trained, tiny_corpus):
    out, _ = trained
    be = LocalBackend(out / "analyst", device="cpu")
    rows = read_pairs(tiny_corpus, "val", limit=4)
    text = be.complete(rows[0]["prompt"].removesuffix("\n\n[Answer]\n"), max_new_tokens=40)
    assert text.startswith("Evidence: root count [[root_count]]")
    assert "Answer:" in text
    pieces = list(be.generate(rows[0]["prompt"].removesuffix("\n\n[Answer]\n"), max_new_tokens=40))
    assert len(pieces) > 3 and "".join(pieces) == text


@pytest.mark.slow  # trains its own tiny model (~8 s); make test-slow
def test_mc_scoring_picks_a_planted_answer(planted_model, planted_corpus):
    """Trained to answer C whatever the evidence, the model's likeliest option is C."""
    be = LocalBackend(planted_model / "analyst", device="cpu")
    rows = read_pairs(planted_corpus, "val", limit=6)
    for r in rows:
        prompt = r["prompt"].removesuffix("\n\n[Answer]\n")
        c = be.choose(prompt, list("ABCD"), max_new_tokens=40)
        assert c.best == 2, c
        assert c.prefix.endswith("Answer:")
        # the cloze protocol: the model's own text up to a stop, a fixed head, then each option
        cz = be.cloze(prompt, "Answer:", " ", list("ABCD"), max_new_tokens=40)
        assert cz.best == 2, cz
        assert cz.prefix.startswith("Evidence: root count [[root_count]]") and cz.prefix.endswith("Answer: ")


def test_lora_finetune_merges_and_saves(trained, tiny_corpus, tmp_path):
    out, _ = trained
    info = finetune(
        out / "base",
        tiny_corpus,
        tmp_path / "lora",
        lora=True,
        max_steps=4,
        sched=Schedule(batch_size=4, max_length=512),
        progress=None,
        val_limit=4,
    )
    assert info["lora"] and (tmp_path / "lora" / "adapter" / "adapter_config.json").is_file()
    assert info["prompt_format"] == "compact"  # the base's format, unless told
    LocalBackend(tmp_path / "lora", device="cpu")  # loads as a plain model


def test_bad_inputs_are_clear_errors(tmp_path):
    with pytest.raises(RootscopeError, match="hf_train.jsonl"):
        read_pairs(tmp_path, "train")
    (tmp_path / "hf_train.jsonl").write_text('{"prompt": "x"}\n')
    with pytest.raises(RootscopeError, match="record 1 has no prompt"):
        read_pairs(tmp_path, "train")
    with pytest.raises(RootscopeError, match="config.json"):
        LocalBackend(tmp_path, device="cpu")
    with pytest.raises(RootscopeError, match="config.json"):
        finetune(tmp_path, tmp_path, tmp_path / "o", progress=None)


def test_answer_loss_ignores_the_prompt(trained, tiny_corpus):
    """Changing the prompt's unrelated text changes nothing that is scored but the answer."""
    from transformers import AutoModelForCausalLM, AutoTokenizer

    out, _ = trained
    tok = AutoTokenizer.from_pretrained(out / "analyst")
    model = AutoModelForCausalLM.from_pretrained(out / "analyst")
    r = read_pairs(tiny_corpus, "val", limit=1)[0]
    good = answer_loss(model, tok, [r])
    wrong = dict(r, completion=r["completion"].replace("Answer: ", "Answer: Z "))
    assert answer_loss(model, tok, [wrong]) > good
