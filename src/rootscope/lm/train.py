"""Training: the default analyst from scratch, and fine-tuning any local causal LM with TRL.

``train_default`` makes rootscope's offline analyst in three steps, each a plain Hugging
Face artefact:

1. a byte-level BPE tokenizer trained on the corpus (``tokenizer.train_tokenizer``);
2. a small Llama-architecture model from a config, *pretrained* as a causal LM on the
   training prompts alone (question and evidence in the ``compact`` prompt format of
   ``lm.prompting``: the language of the domain, with no answer in it) -- this is the
   "model before fine-tuning" of the ``no_finetune`` ablation;
3. supervised fine-tuning on the prompt/completion pairs with TRL's ``SFTTrainer``, the
   loss on answer tokens only (``finetune``).

``finetune`` is also the command users run on a model of their own (``--base DIR``,
optionally with a PEFT LoRA adapter that is merged into the saved model). Each saved
directory has the model (safetensors), its tokenizer, ``rootscope.json`` (how rootscope
prompts it and what it was trained on), the corpus ``reference.json`` the levels of the
evidence come from, and a model card ``README.md``.

torch, transformers, datasets, TRL and PEFT (the ``[lm]`` extra) are imported inside the
functions that use them: ``rootscope.lm.cli`` imports this module for every command,
and ``strip_evidence`` and ``read_pairs`` serve the evaluation without them.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from ..corpus.export import read_jsonl
from ..errors import RootscopeError
from ..io.writers import check_writable_dir
from .backend import ANSWER_SUFFIX, MODEL_INFO, continuation_nll
from .prompting import check_format, format_prompt
from .tokenizer import train_tokenizer

_EVIDENCE_HEAD = "[Evidence]\n"
_OBSERVATION_HEAD = "[Observation]\n"


@dataclass
class ModelSize:
    """The default analyst's shape: about 3.6 M parameters, 15 MB in float32."""

    hidden_size: int = 256
    num_hidden_layers: int = 4
    num_attention_heads: int = 8
    intermediate_size: int = 704
    max_position_embeddings: int = 2048
    vocab_size: int = 4096  # the tokenizer's BPE budget; the corpus usually needs fewer


@dataclass
class Schedule:
    """Epochs, batch and learning rates of the two training stages."""

    pretrain_epochs: float = 0.15  # the prompts are templated: a short pass learns them
    finetune_epochs: float = 3.0  # compact prompts: about 23 min on 2 cores with pretraining (bf16)
    batch_size: int = 8
    pretrain_lr: float = 2e-3
    finetune_lr: float = 1e-3
    warmup_steps: int = 50
    max_length: int = 2048
    seed: int = 0


# --------------------------------------------------------------------------- data


def strip_evidence(prompt: str) -> str:
    """Return a corpus prompt without its [Evidence] block (the ``no_evidence`` ablation)."""
    i = prompt.find(_EVIDENCE_HEAD)
    j = prompt.find(_OBSERVATION_HEAD)
    if i < 0 or j < i:
        return prompt
    return prompt[:i] + prompt[j:]


def read_pairs(
    qa_dir, split: str, *, evidence: bool = True, limit: int | None = None, prompt_format: str = "corpus"
) -> list:
    """Return the prompt/completion records of ``hf_<split>.jsonl`` in a corpus folder,
    each prompt in ``prompt_format`` (``lm.prompting``) and ending in the answer suffix."""
    path = Path(qa_dir) / f"hf_{split}.jsonl"
    if not path.is_file():
        raise RootscopeError(f"{path}: not found (build the corpus with `rootscope qa build`)")
    rows = []
    for n, r in enumerate(read_jsonl(path)[:limit] if limit else read_jsonl(path), 1):
        try:
            rec = {"prompt": r["prompt"], "completion": r["completion"]}
        except (KeyError, TypeError):
            raise RootscopeError(f"{path}: record {n} has no prompt and completion") from None
        if not evidence:
            rec["prompt"] = strip_evidence(rec["prompt"])
        try:
            rec["prompt"] = format_prompt(rec["prompt"], prompt_format)
        except RootscopeError as e:
            raise RootscopeError(f"{path}: record {n}: {e}") from None
        rows.append(rec)
    if not rows:
        raise RootscopeError(f"{path}: no records")
    return rows


# --------------------------------------------------------------------------- model


def new_model(tokenizer, size: ModelSize | None = None, seed: int = 0):
    """Return a freshly initialised Llama causal LM sized by ``size`` for ``tokenizer``."""
    # the [lm] extra, imported on use (see the module notes)
    import torch
    from transformers import LlamaConfig, LlamaForCausalLM

    size = size or ModelSize()
    cfg = LlamaConfig(
        vocab_size=len(tokenizer),
        hidden_size=size.hidden_size,
        intermediate_size=size.intermediate_size,
        num_hidden_layers=size.num_hidden_layers,
        num_attention_heads=size.num_attention_heads,
        num_key_value_heads=size.num_attention_heads,
        max_position_embeddings=size.max_position_embeddings,
        tie_word_embeddings=True,
        bos_token_id=tokenizer.bos_token_id,
        eos_token_id=tokenizer.eos_token_id,
        pad_token_id=tokenizer.pad_token_id,
    )
    torch.manual_seed(seed)
    return LlamaForCausalLM(cfg)


def n_parameters(model) -> int:
    return sum(p.numel() for p in model.parameters())


def answer_loss(model, tokenizer, pairs: list) -> float:
    """Mean cross-entropy per answer token of ``pairs`` (prompt tokens carry no loss)."""
    model.eval()
    total, count = 0.0, 0
    for r in pairs:
        nll, n = continuation_nll(model, tokenizer, r["prompt"], r["completion"])
        total += nll
        count += n
    return total / max(count, 1)


# --------------------------------------------------------------------------- trainer


def _progress_callback(progress: Callable | None, label: str):
    # the [lm] extra, imported on use (see the module notes)
    from transformers import TrainerCallback

    class Printer(TrainerCallback):
        def on_log(self, args, state, control, logs=None, **kw):
            if progress and logs and "loss" in logs:
                progress(
                    f"{label} step {state.global_step}/{state.max_steps}  "
                    f"epoch {logs.get('epoch', 0):.2f}  loss {logs['loss']:.4f}"
                )

    return Printer()


def _sft(
    model,
    tokenizer,
    rows: list,
    out: Path,
    *,
    epochs: float,
    lr: float,
    sched: Schedule,
    completion_only: bool,
    progress: Callable | None,
    label: str,
    peft_config=None,
    max_steps: int | None = None,
    gradient_checkpointing: bool = True,
):
    """Run TRL's SFTTrainer on ``rows`` and return (trained model, log history, seconds).

    ``gradient_checkpointing`` (TRL's default) recomputes activations in the backward pass;
    a LoRA adapter on the top layers needs neither that nor gradients below its layers.
    """
    # the [lm] extra, imported on use (see the module notes)
    import torch
    from datasets import Dataset
    from transformers.utils import logging as hf_logging
    from trl import SFTConfig, SFTTrainer

    hf_logging.set_verbosity_error()
    if progress is not None:
        # the [lm] extra, imported on use (see the module notes)
        import datasets

        datasets.disable_progress_bars()
        hf_logging.disable_progress_bar()
    cpu = not torch.cuda.is_available()
    n = len(rows)
    steps_per_epoch = math.ceil(n / sched.batch_size)
    total = max_steps or max(1, math.ceil(steps_per_epoch * epochs))
    cfg = SFTConfig(
        output_dir=str(out / ".trainer"),
        max_steps=total,
        per_device_train_batch_size=sched.batch_size,
        learning_rate=lr,
        lr_scheduler_type="cosine",
        warmup_steps=min(sched.warmup_steps, total // 10),
        weight_decay=0.01,
        logging_steps=max(1, min(25, total // 20)),
        save_strategy="no",
        report_to="none",
        max_length=sched.max_length,
        completion_only_loss=completion_only,
        dataset_text_field="text",
        seed=sched.seed,
        use_cpu=cpu,
        bf16=use_bf16(),
        fp16=False,
        dataloader_num_workers=0,
        gradient_checkpointing=gradient_checkpointing,
        train_sampling_strategy="group_by_length",
        disable_tqdm=progress is not None,
        eos_token=tokenizer.eos_token,
    )
    trainer = SFTTrainer(
        model=model,
        args=cfg,
        train_dataset=Dataset.from_list(rows),
        processing_class=tokenizer,
        peft_config=peft_config,
        callbacks=[_progress_callback(progress, label)],
    )
    if progress is not None:
        # the [lm] extra, imported on use (see the module notes)
        from transformers.trainer_callback import PrinterCallback

        trainer.remove_callback(PrinterCallback)  # our callback prints the loss instead
    t0 = time.perf_counter()
    trainer.train()
    seconds = time.perf_counter() - t0
    shutil.rmtree(out / ".trainer", ignore_errors=True)
    history = [h for h in trainer.state.log_history if "loss" in h]
    return trainer.model, history, seconds


def _save(model, tokenizer, out: Path, info: dict, qa_dir=None) -> None:
    """Write model, tokenizer, rootscope.json, reference.json and the model card to ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    model.save_pretrained(out, safe_serialization=True)
    tokenizer.save_pretrained(out)
    (out / MODEL_INFO).write_text(json.dumps(info, indent=2) + "\n")
    if qa_dir is not None and (Path(qa_dir) / "reference.json").is_file():
        shutil.copyfile(Path(qa_dir) / "reference.json", out / "reference.json")
    (out / "README.md").write_text(model_card(info))


def _check_out(out) -> Path:
    out = Path(out)
    check_writable_dir(out)
    return out


def use_bf16() -> bool:
    """bf16 mixed precision where the hardware has it (a GPU with bf16, a CPU with AMX or
    AVX512-BF16: about twice as fast here); weights stay float32 and are saved so."""
    # the [lm] extra, imported on use (see the module notes)
    import torch

    if torch.cuda.is_available():
        return torch.cuda.is_bf16_supported()
    amx = getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)()
    avx = getattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)()
    return bool(amx or avx) and os.environ.get("ROOTSCOPE_BF16", "1") != "0"


def _torch_threads() -> None:
    # the [lm] extra, imported on use (see the module notes)
    import torch

    n = int(os.environ.get("ROOTSCOPE_THREADS", "0")) or os.cpu_count() or 1
    torch.set_num_threads(n)


def finetune(
    base,
    qa_dir,
    out,
    *,
    lora: bool = False,
    evidence: bool = True,
    sched: Schedule | None = None,
    limit: int | None = None,
    max_steps: int | None = None,
    progress: Callable | None = print,
    command: str | None = None,
    val_limit: int = 200,
    prompt_format: str | None = None,
) -> dict:
    """Fine-tune the causal LM directory ``base`` on a corpus; save it with its card to ``out``.

    Prompts are given to the model in ``prompt_format`` (``lm.prompting``): by default the
    one the base's ``rootscope.json`` records, else the corpus prompt as written.

    The loss is on answer tokens only (TRL ``completion_only_loss``). With ``lora`` a PEFT
    LoRA adapter (r=16 on the attention projections) is trained and merged into the saved
    model; the adapter is also kept in ``out/adapter``. Returns the metrics recorded in
    the card: answer-token loss on the validation pairs before and after, train loss.
    """
    # the [lm] extra, imported on use (see the module notes)
    from transformers import AutoModelForCausalLM, AutoTokenizer

    _torch_threads()
    sched = sched or Schedule()
    base = Path(base)
    if not (base / "config.json").is_file():
        raise RootscopeError(f"{base}: not a Hugging Face model directory (no config.json)")
    out = _check_out(out)
    tokenizer = AutoTokenizer.from_pretrained(base)
    if tokenizer.pad_token is None:
        tokenizer.pad_token = tokenizer.eos_token
    model = AutoModelForCausalLM.from_pretrained(base)
    base_info = {}
    if (base / MODEL_INFO).is_file():
        base_info = json.loads((base / MODEL_INFO).read_text())
    fmt = check_format(prompt_format or base_info.get("prompt_format", "corpus"))
    train = read_pairs(qa_dir, "train", evidence=evidence, limit=limit, prompt_format=fmt)
    val = read_pairs(qa_dir, "val", evidence=evidence, limit=val_limit, prompt_format=fmt)
    before = answer_loss(model, tokenizer, val)
    if progress:
        progress(f"fine-tuning {base} on {len(train)} pairs; validation answer loss before {before:.4f}")
    peft_config = None
    if lora:
        # the [lm] extra, imported on use (see the module notes)
        from peft import LoraConfig

        peft_config = LoraConfig(
            r=16,
            lora_alpha=32,
            lora_dropout=0.05,
            task_type="CAUSAL_LM",
            target_modules=["q_proj", "k_proj", "v_proj", "o_proj"],
        )
    model, history, seconds = _sft(
        model,
        tokenizer,
        train,
        out,
        epochs=sched.finetune_epochs,
        lr=sched.finetune_lr,
        sched=sched,
        completion_only=True,
        progress=progress,
        label="finetune",
        peft_config=peft_config,
        max_steps=max_steps,
    )
    if lora:
        model.save_pretrained(out / "adapter")
        model = model.merge_and_unload()
    after = answer_loss(model, tokenizer, val)
    info = {
        "name": base_info.get("name", base.name) + ("-lora" if lora else "") + "-sft",
        "answer_suffix": base_info.get("answer_suffix", ANSWER_SUFFIX),
        "prompt_format": fmt,
        "evidence": evidence,
        "stage": "fine-tuned",
        "base": str(base),
        "data": str(qa_dir),
        "train_pairs": len(train),
        "lora": lora,
        "schedule": asdict(sched),
        "command": command or " ".join(sys.argv),
        "parameters": n_parameters(model),
        "metrics": {
            "val_answer_loss_before": round(before, 4),
            "val_answer_loss_after": round(after, 4),
            "val_pairs": len(val),
            "train_loss_first": history[0]["loss"] if history else None,
            "train_loss_last": history[-1]["loss"] if history else None,
            "train_seconds": round(seconds, 1),
        },
        "history": history,
    }
    _save(model, tokenizer, out, info, qa_dir)
    if progress:
        progress(f"validation answer loss {before:.4f} -> {after:.4f}; saved {out}")
    return info


def train_default(
    qa_dir,
    out,
    *,
    evidence: bool = True,
    size: ModelSize | None = None,
    sched: Schedule | None = None,
    limit: int | None = None,
    progress: Callable | None = print,
    command: str | None = None,
    prompt_format: str = "compact",
) -> dict:
    """Train the default analyst from nothing: tokenizer, pretrained base, fine-tuned model.

    The model learns prompts in ``prompt_format``, ``compact`` unless told (about half the
    tokens of the corpus prompt: ``lm.prompting``), and records it in ``rootscope.json``.

    Writes ``out/base`` (the model before fine-tuning) and ``out/analyst`` (the model
    ``rootscope chat`` ships). Returns the fine-tuned model's info.
    """
    _torch_threads()
    size = size or ModelSize()
    sched = sched or Schedule()
    out = _check_out(out)
    fmt = check_format(prompt_format)
    t0 = time.perf_counter()
    train = read_pairs(qa_dir, "train", evidence=evidence, limit=limit, prompt_format=fmt)
    tokenizer = train_tokenizer((r["prompt"] + r["completion"] for r in train), size.vocab_size)
    model = new_model(tokenizer, size, seed=sched.seed)
    if progress:
        progress(f"tokenizer: {len(tokenizer)} tokens; model: {n_parameters(model) / 1e6:.2f} M parameters")
    texts = [{"text": r["prompt"]} for r in train]
    model, history, seconds = _sft(
        model,
        tokenizer,
        texts,
        out / "base",
        epochs=sched.pretrain_epochs,
        lr=sched.pretrain_lr,
        sched=sched,
        completion_only=False,
        progress=progress,
        label="pretrain",
    )
    name = "rootscope-analyst" + ("" if evidence else "-no-evidence")
    base_info = {
        "name": name + "-base",
        "answer_suffix": ANSWER_SUFFIX,
        "prompt_format": fmt,
        "evidence": evidence,
        "stage": "pretrained on the training prompts (no answers); not fine-tuned",
        "data": str(qa_dir),
        "train_pairs": len(train),
        "size": asdict(size),
        "schedule": asdict(sched),
        "command": command or " ".join(sys.argv),
        "parameters": n_parameters(model),
        "metrics": {
            "train_loss_first": history[0]["loss"] if history else None,
            "train_loss_last": history[-1]["loss"] if history else None,
            "train_seconds": round(seconds, 1),
        },
        "history": history,
    }
    _save(model, tokenizer, out / "base", base_info, qa_dir)
    info = finetune(
        out / "base",
        qa_dir,
        out / "analyst",
        evidence=evidence,
        sched=sched,
        limit=limit,
        progress=progress,
        command=command,
    )
    info["name"] = name
    info["size"] = asdict(size)
    info["pretrain"] = base_info["metrics"]
    info["total_seconds"] = round(time.perf_counter() - t0, 1)
    info["stage"] = "pretrained on the training prompts, then fine-tuned on the answers"
    (out / "analyst" / MODEL_INFO).write_text(json.dumps(info, indent=2) + "\n")
    (out / "analyst" / "README.md").write_text(model_card(info))
    return info


# --------------------------------------------------------------------------- model card


def model_card(info: dict) -> str:
    """Return the model card (Markdown) of a saved model from its info record."""
    m = info.get("metrics", {})
    lines = [f"# {info.get('name', 'model')}", ""]
    if info.get("name", "").startswith("rootscope-analyst"):
        lines += [
            "rootscope's offline analyst: a small Llama-architecture language model trained from",
            "scratch by rootscope on its own Evidence-First corpus (simulated root systems). It is",
            "a template answerer, not a general assistant: it writes the corpus's three-line",
            "answers (Evidence, Reasoning, Answer) and cites measured values by field reference,",
            "which rootscope renders and verifies. It knows nothing outside the corpus.",
            "",
        ]
    lines += [
        f"- stage: {info.get('stage')}",
        f"- evidence block in prompts: {'yes' if info.get('evidence', True) else 'no (ablation)'}",
        f"- prompt format: {info.get('prompt_format', 'corpus')} (rootscope.lm.prompting)",
        f"- parameters: {info.get('parameters', 0) / 1e6:.2f} M",
        f"- data: `{info.get('data')}` ({info.get('train_pairs')} training pairs)",
        f"- command: `{info.get('command')}`",
    ]
    if info.get("base"):
        lines.append(f"- base: `{info['base']}`" + (" with a merged LoRA adapter" if info.get("lora") else ""))
    lines += ["", "## Metrics", "", "| metric | value |", "|---|---:|"]
    for k, v in m.items():
        lines.append(f"| {k} | {v} |")
    if info.get("pretrain"):
        for k, v in info["pretrain"].items():
            lines.append(f"| pretrain {k} | {v} |")
    if info.get("total_seconds"):
        lines.append(f"| total seconds | {info['total_seconds']} |")
    lines += [
        "",
        "Loss is the mean cross-entropy per answer token on validation pairs (prompt",
        "tokens carry no loss). Accuracy is measured by `rootscope evaluate vqa`.",
        "",
    ]
    return "\n".join(lines)
