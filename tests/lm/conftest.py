"""A tiny synthetic corpus and a tiny model, so the analyst's tests run in seconds."""

from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("trl")

LETTERS = "ABCD"


def make_pair(rng: random.Random, answer_letter: str | None = None) -> dict:
    """One MC prompt/completion in the corpus format; the answer is planted or follows the count."""
    count = rng.randint(3, 90)
    level = "low" if count < 30 else "typical" if count < 60 else "high"
    letter = answer_letter or ("A" if count < 30 else "B" if count < 60 else "C")
    prompt = (
        f"[Evidence]\nPlant. Species: not given. Levels against all reference plants (96 train plants).\n"
        f"Traits:\n- root_count = {count} ({level})\n"
        f"- depth = {rng.randint(5, 50)} cm (typical)\n\n[Observation]\nRoots are straight.\n\n"
        "[Question]\nWhich class?\nOptions:\nA) few\nB) some\nC) many\nD) none"
    )
    completion = (
        f"Evidence: root count [[root_count]] ({level}).\nReasoning: the root count is {level}.\nAnswer: {letter}"
    )
    return {"prompt": prompt, "completion": completion}


def write_corpus(folder, n_train=96, n_val=16, answer_letter=None, seed=0):
    rng = random.Random(seed)
    folder.mkdir(parents=True, exist_ok=True)
    for split, n in (("train", n_train), ("val", n_val)):
        with open(folder / f"hf_{split}.jsonl", "w") as f:
            for i in range(n):
                r = make_pair(rng, answer_letter)
                rec = {
                    "id": f"{split}-{i}",
                    "kind": "mc_species",
                    "part": "regular",
                    "prompt": r["prompt"] + "\n\n[Answer]\n",
                    "completion": r["completion"],
                }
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

    return ModelSize(
        hidden_size=64,
        num_hidden_layers=2,
        num_attention_heads=4,
        intermediate_size=128,
        max_position_embeddings=512,
        vocab_size=600,
    )


# --------------------------------------------------------------------------- trained tiny models
#
# Training a tiny model to the point where it writes the corpus format takes about a
# hundred optimizer steps (10 s on 2 idle cores, minutes on busy ones). The tests that
# only *use* such a model (generation, MC scoring, LoRA on its base) get one trained once
# and cached under pytest's cache folder (.pytest_cache/d/rootscope-tiny-lm/), keyed by a
# hash of everything the training depends on: the rootscope sources it runs, the corpus
# files, the model size and schedule, the library versions, the device and the precision.
# Any change to those trains it again; `pytest --cache-clear` (or `-p no:cacheprovider`)
# does too. Tests get a copy, so nothing they do can change the cache. The test that
# asserts that training works trains its own model in every run
# (test_train.py::quick_trained).

#: the rootscope sources train_default runs (a change to any of them retrains the cache)
TRAINING_SOURCES = ("lm", "corpus/evidence.py", "corpus/export.py", "errors.py", "batch.py")
LIBRARIES = ("torch", "transformers", "trl", "tokenizers", "datasets", "accelerate", "safetensors")
#: torch threads of the test process: on 2 shared cores one thread trains several times
#: faster than two (no oversubscription) and gives the same numbers; train.py reads it too
os.environ.setdefault("ROOTSCOPE_THREADS", "1")
torch.set_num_threads(int(os.environ["ROOTSCOPE_THREADS"]) or os.cpu_count() or 1)


def _training_key(corpus: Path, size, sched) -> str:
    import importlib.metadata as md
    import platform

    import rootscope
    from rootscope.lm.train import use_bf16

    h = hashlib.sha256()
    src = Path(rootscope.__file__).parent
    for rel in TRAINING_SOURCES:
        p = src / rel
        for f in sorted(p.rglob("*.py")) if p.is_dir() else [p]:
            h.update(str(f.relative_to(src)).encode() + b"\0" + f.read_bytes() + b"\0")
    for f in sorted(corpus.glob("hf_*.jsonl")) + sorted(corpus.glob("reference.json")):
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    versions = {}
    for lib in LIBRARIES:
        try:
            versions[lib] = md.version(lib)
        except md.PackageNotFoundError:
            versions[lib] = None
    h.update(
        json.dumps(
            {
                "size": asdict(size),
                "sched": asdict(sched),
                "versions": versions,
                "python": platform.python_version(),
                "machine": platform.machine(),
                "bf16": use_bf16(),
                "cuda": torch.cuda.is_available(),
            },
            sort_keys=True,
        ).encode()
    )
    return h.hexdigest()[:20]


def trained_model(request, tmp_path_factory, name: str, corpus: Path, size, sched) -> tuple:
    """(folder with base/ and analyst/, train_default's info) of a tiny model, trained once."""
    from rootscope.lm.train import train_default

    work = tmp_path_factory.mktemp(name)
    cache = getattr(request.config, "cache", None)
    if cache is None:  # no cache provider: train in this session only
        return work, train_default(corpus, work, size=size, sched=sched, progress=None)
    key = _training_key(corpus, size, sched)
    root = Path(cache.mkdir("rootscope-tiny-lm"))
    entry = root / f"{name}-{key}"
    if not (entry / "analyst" / "rootscope.json").is_file():
        for stale in root.glob(f".{name}-*"):  # left by a session that was killed mid-training
            if time.time() - stale.stat().st_mtime > 3600:
                shutil.rmtree(stale, ignore_errors=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
        try:
            train_default(corpus, tmp, size=size, sched=sched, progress=None)
            for old in root.glob(f"{name}-*"):  # an entry of older code: nothing will use it
                shutil.rmtree(old, ignore_errors=True)
            try:
                tmp.rename(entry)  # complete or absent, never half-written
            except OSError:  # another session got there first
                pass
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(entry, work, dirs_exist_ok=True)
    # train_default returns the analyst's rootscope.json record
    return work, json.loads((work / "analyst" / "rootscope.json").read_text())


#: the schedules of the two cached models: long enough to learn the answer format
FULL_SCHEDULE = {
    "finetune_epochs": 6,
    "batch_size": 8,
    "pretrain_lr": 3e-3,
    "finetune_lr": 3e-3,
    "warmup_steps": 5,
    "max_length": 512,
}


@pytest.fixture(scope="session")
def trained(request, tiny_corpus, tiny_size, tmp_path_factory):
    """A tiny analyst trained (2 + 6 epochs) on the tiny corpus: (folder, info)."""
    from rootscope.lm.train import Schedule

    return trained_model(
        request, tmp_path_factory, "model", tiny_corpus, tiny_size, Schedule(pretrain_epochs=2, **FULL_SCHEDULE)
    )


@pytest.fixture(scope="session")
def planted_model(request, planted_corpus, tiny_size, tmp_path_factory):
    """A tiny analyst trained (1 + 6 epochs) on the planted corpus (every answer C): its folder."""
    from rootscope.lm.train import Schedule

    out, _ = trained_model(
        request, tmp_path_factory, "planted", planted_corpus, tiny_size, Schedule(pretrain_epochs=1, **FULL_SCHEDULE)
    )
    return out
