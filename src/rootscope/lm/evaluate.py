"""``rootscope evaluate vqa``: the paper's Tables II-V on the corpus test split.

Protocol
--------
- **MC** (multiple choice): the kinds with a closed set of answers, ``mc_species``,
  ``mc_system_type``, ``mc_condition`` (option letters) and ``judgment`` (True/False).
  Protocol ``letter`` (the default): the model writes its own Evidence and Reasoning
  lines, then every choice is scored as the continuation of ``Answer:`` by its
  log-likelihood (``Backend.choose``); the likeliest is the prediction. Protocol
  ``cloze`` (the "cloze formulation" of evaluation harnesses): for species and root
  system types the model writes its Evidence line, the fixed words with which the
  corpus answer names its class follow ("these levels are consistent with the profile
  of"), and each option's own name is scored there (``Backend.cloze``); conditions and
  judgments keep the letter (``cloze_options``). It is not the default: for the shipped
  model it measures the names' prior, not the reading of the evidence (the model before
  fine-tuning scores the same; ``docs/vqa.md``). Backends that cannot score text, such
  as the OpenAI API, are scored by the letter.
- **DA** (direct answer): ``value``, ``compare`` and ``inference``. The model generates
  the whole answer greedily; the conclusion is rendered and compared with the truth:
  a value within 10 % of the true value, ``plant k`` equal to the true plant, a
  condition by normalised match of its name (the corpus's condition keywords).
- **Traceable**: an answer whose every number comes from a cited evidence field (the
  verifier finds no ``unknown_reference`` and no ``number_outside_reference``).

Ablations (each optional but ``classical``, which needs only the corpus):
``no_finetune`` (the model before fine-tuning), ``no_evidence`` (a model trained and
tested without the Evidence block: its references cannot be rendered, so it can only
get a value right by luck of a neighbouring reference -- it cannot), ``truth_evidence``
(the same model, the evidence taken from the simulator's truth instead of the
extracted traits), ``classical`` (gradient boosting on the evidence numbers).

``ceiling`` scores the corpus's own reference answers with the same protocol: on DA it
is what a perfect reader of the extracted evidence gets, so it shows the share of the
miss that belongs to the skeleton, not to the language model.
"""

from __future__ import annotations

import copy
import math
import re
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..corpus import templates as T
from ..corpus.export import read_jsonl
from ..corpus.render import REF_RE, lookup, parse_ref, render
from ..corpus.verify import read_conclusion, verify
from ..errors import RootscopeError
from . import ablations
from .backend import Backend, Choice, cut_at_marker
from .train import strip_evidence

MC_KINDS = ("mc_species", "mc_system_type", "mc_condition", "judgment")
DA_KINDS = ("value", "compare", "inference")
PARTS = ("regular", "fewshot", "zeroshot")
VALUE_TOLERANCE = 0.10
MC_PROTOCOLS = ("letter", "cloze")
_ANSWER_LINE = re.compile(r"(?im)^\s*answer\s*:\s*(.*)$")


def read_items(qa_dir, split: str = "test", limit: int | None = None) -> list:
    """Return the rich corpus records of a split (``<split>.jsonl``)."""
    path = Path(qa_dir) / f"{split}.jsonl"
    if not path.is_file():
        raise RootscopeError(f"{path}: not found (build the corpus with `rootscope qa build`)")
    items = read_jsonl(path)
    return items[:limit] if limit else items


def select(items: list, limit_per_kind: int | None) -> list:
    """Return at most ``limit_per_kind`` items of each kind, in corpus order: evenly spaced
    through that kind's items, so a sample keeps the kind's mix of regular, few-shot and
    zero-shot items (the corpus groups them, so the first N would not)."""
    if not limit_per_kind:
        return items
    by_kind: dict = defaultdict(list)
    for i, it in enumerate(items):
        by_kind[it["kind"]].append(i)
    keep: set = set()
    for idx in by_kind.values():
        if len(idx) <= limit_per_kind:
            keep.update(idx)
        else:
            keep.update(idx[(j * len(idx)) // limit_per_kind] for j in range(limit_per_kind))
    return [it for i, it in enumerate(items) if i in keep]


# --------------------------------------------------------------------------- scoring


def choices_of(item: dict) -> list:
    """Return the answer choices of an MC item (option letters, or True/False)."""
    if item["kind"] == "judgment":
        return ["True", "False"]
    return [T.LETTERS[i] for i in range(len(item["options"]))]


def truth_choice(item: dict) -> int:
    """Return the index of the correct choice of an MC item."""
    if item["kind"] == "judgment":
        return 0 if item["label"]["answer"] else 1
    return choices_of(item).index(item["label"]["letter"])


def conclusion(answer: str) -> str | None:
    m = _ANSWER_LINE.search(answer or "")
    return m.group(1).strip() if m else None


def _number(text: str) -> float | None:
    m = re.search(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?", text.replace(",", ""))
    return float(m.group(0)) if m else None


def da_correct(item: dict, answer: str) -> bool:
    """Is the conclusion of a generated ``answer`` right (see the module docstring)?"""
    concl = conclusion(answer)
    if concl is None:
        return False
    kind, lab = item["kind"], item["label"]
    if kind == "value":
        m = REF_RE.search(concl)
        if m:
            plant, name = parse_ref(m)
            e = lookup(item, plant, name)
            value = None if e is None or e["value"] is None else float(e["value"])  # a class read: no value
        else:
            value = _number(concl)
        true = float(lab["true_value"])
        if value is None or not math.isfinite(value):
            return False
        return abs(value - true) <= VALUE_TOLERANCE * max(abs(true), 1e-12)
    got = read_conclusion(kind, concl, item)
    if kind == "compare":
        return got == int(lab["plant"])
    if kind == "inference":
        return got == lab["condition"]
    if kind == "judgment":
        return got == bool(lab["answer"])
    if kind.startswith("mc_"):
        return got == lab["letter"]
    raise RootscopeError(f"unknown kind {kind!r}")


def traceable(item: dict, answer: str) -> bool:
    """True when every number of the rendered answer comes from a cited evidence field."""
    return _traceable(verify(answer, item))


def _traceable(reasons: list) -> bool:
    return "unknown_reference" not in reasons and "number_outside_reference" not in reasons


def consistent(answer: str, item: dict) -> bool:
    """Does the answer say only true things about its own evidence? The verifier as chat
    runs it, without the label: what it cites exists, its levels, comparisons and reads'
    ranks are the evidence's, and it concludes in the question's form. The whole verifier
    adds two checks of the label: the conclusion is the label (``conclusion_not_label``), and
    the evidence levels support the label's class profile (``conclusion_unsupported``, a
    property of the item that the corpus's own reference answers fail too)."""
    return not verify(answer, {**item, "label": None})


def without_evidence(item: dict) -> dict:
    """Return a copy of ``item`` whose prompt and fields hold no evidence (``no_evidence``)."""
    it = copy.deepcopy(item)
    it["prompt"] = strip_evidence(it["prompt"])
    for p in it["plants"]:
        p["fields"] = {}
    return it


def without_reads(item: dict) -> dict:
    """Return a copy of ``item`` whose prompt has no [Reads] block and which has no reads
    (``no_reads``: the fine-tuned model reading the evidence numbers alone)."""
    it = copy.deepcopy(item)
    it["prompt"] = strip_reads(it["prompt"])
    it["reads"] = {}
    return it


def strip_reads(prompt: str) -> str:
    """Return a corpus prompt without its [Reads] block."""
    i = prompt.find("[Reads]\n")
    if i < 0:
        return prompt
    j = prompt.find("\n\n[", i)
    return prompt[:i] + (prompt[j + 2 :] if j >= 0 else "")


def reads_answer(item: dict) -> str:
    """Return the answer the reads alone give (``classical``: the calibrated classifiers
    and the error model, no language model): the likeliest entry of the kind's read."""
    name = T.KIND_READ.get(item["kind"])
    read = (item.get("reads") or {}).get(name) if name else None
    if item["kind"] == "value":
        f, plant = item["label"]["field"], item["label"].get("plant")
        cite = f"[[{name}]]" if read is not None else T.ref(f, plant)
        return f"Evidence: {cite}.\nAnswer: {cite}"
    if read is None:
        return "Evidence: none.\nAnswer: none"
    top = read["ranked"][0]
    concl = {
        "judgment": str(top["key"]),
        "compare": f"plant {top['key']}",
        "inference": T.CONCLUSIONS.get(top["key"], str(top["key"])),
    }.get(item["kind"], top.get("letter") or "")
    return f"Evidence: [[{name}]].\nAnswer: {concl}"


def reads_alone(items: list) -> dict:
    """Return the summary of the reads' own answers on the items (the ``classical`` row)."""
    return summarize([answer_item(ReferenceAnswer(reads_answer(it)), it) for it in items])


def cloze_options(item: dict) -> tuple | None:
    """Return (stop, head, continuations) of an MC item for ``Backend.cloze``, or None for
    a kind whose answer names no class (``judgment``, ``mc_condition``) or an option the
    corpus answer does not name.

    ``mc_condition`` answers name the condition only in its rationale sentence; scored
    there (after the model's first reasoning sentence) the default model chose 0.20 of
    the validation items right against 0.23 by the letter, so it keeps the letter.
    """
    kind, options = item["kind"], item.get("options") or []
    if kind == "mc_species":
        return "\n", f"Reasoning: {T.PROFILE_HEAD}", list(options)
    if kind == "mc_system_type":
        keys = {text: key for key, text in T.SYSTEM_OPTIONS.items()}
        if not all(o in keys for o in options):
            return None
        return "\n", f"Reasoning: {T.PROFILE_HEAD}", [f"a {keys[o]} root system" for o in options]
    return None


def answer_item(backend: Backend, item: dict, max_new_tokens: int = 192, protocol: str = "letter") -> dict:
    """Answer one item and score it: the per-item record of the JSON report.

    MC uses ``protocol`` (see the module docstring), or ``letter`` where the kind has no
    cloze form or the backend cannot score text; the record says which.
    """
    rec = {"id": item["id"], "kind": item["kind"], "part": item["part"]}
    t0 = time.perf_counter()
    if item["kind"] in MC_KINDS:
        ch = choices_of(item)
        spec = cloze_options(item) if protocol == "cloze" else None
        c = backend.cloze(item["prompt"], *spec, max_new_tokens=max_new_tokens) if spec else None
        if c is not None and spec is not None:  # c only comes from a spec
            answer, used = f"{c.prefix}{spec[2][c.best]}\nAnswer: {ch[c.best]}", "cloze"
        else:
            c = backend.choose(item["prompt"], ch, max_new_tokens=max_new_tokens)
            answer, used = f"{c.prefix} {ch[c.best]}", "letter"
        rec.update(
            mode="mc",
            protocol=used,
            prediction=ch[c.best],
            truth=ch[truth_choice(item)],
            correct=c.best == truth_choice(item),
            scores=[round(s, 3) if math.isfinite(s) else None for s in c.scores],
        )
    else:
        answer = backend.complete(item["prompt"], max_new_tokens=max_new_tokens)
        rec.update(mode="da", correct=da_correct(item, answer))
    reasons = verify(answer, item)
    rec.update(
        answer=answer,
        rendered=render(answer, item),
        traceable=_traceable(reasons),
        consistent=consistent(answer, item),
        reasons=reasons,
        seconds=round(time.perf_counter() - t0, 3),
    )
    return rec


def _record(item: dict, answer: str, scores: list | None, seconds: float) -> dict:
    """The per-item record of an answer generated in a batch (see ``answer_item``)."""
    rec = {"id": item["id"], "kind": item["kind"], "part": item["part"]}
    if item["kind"] in MC_KINDS:
        ch = choices_of(item)
        best = max(range(len(ch)), key=lambda i: scores[i]) if scores else 0
        rec.update(
            mode="mc",
            protocol="letter",
            prediction=ch[best],
            truth=ch[truth_choice(item)],
            correct=best == truth_choice(item),
            scores=[round(s, 3) if math.isfinite(s) else None for s in (scores or [])],
        )
    else:
        rec.update(mode="da", correct=da_correct(item, answer))
    reasons = verify(answer, item)
    rec.update(
        answer=answer,
        rendered=render(answer, item),
        traceable=_traceable(reasons),
        consistent=consistent(answer, item),
        reasons=reasons,
        seconds=round(seconds, 3),
    )
    return rec


def answer_items_batched(
    backend,
    items: list,
    batch_size: int = 16,
    max_new_tokens: int = 192,
    progress: Callable | None = None,
    label: str = "",
) -> list:
    """Answer items in batches of similar prompt length (``LocalBackend.answer_batch``);
    return their records in item order."""
    order = sorted(range(len(items)), key=lambda i: len(items[i]["prompt"]))
    records: dict = {}
    t0 = time.perf_counter()
    for start in range(0, len(order), batch_size):
        idx = order[start : start + batch_size]
        batch = [items[i] for i in idx]
        t1 = time.perf_counter()
        outs = backend.answer_batch(
            [it["prompt"] for it in batch],
            [choices_of(it) if it["kind"] in MC_KINDS else None for it in batch],
            max_new_tokens=max_new_tokens,
        )
        each = (time.perf_counter() - t1) / len(batch)
        for i, it, (answer, scores) in zip(idx, batch, outs, strict=True):
            records[i] = _record(it, answer, scores, each)
        if progress:
            done = [records[i] for i in records]
            progress(
                f"{label} {len(records)}/{len(items)}  accuracy so far {_acc(done):.3f}  "
                f"{time.perf_counter() - t0:.0f} s"
            )
    return [records[i] for i in range(len(items))]


def _acc(recs: list) -> float | None:
    return round(sum(r["correct"] for r in recs) / len(recs), 4) if recs else None


def summarize(records: list) -> dict:
    """Return MC/DA accuracy overall, per part and per kind, with counts."""
    mc = [r for r in records if r["mode"] == "mc"]
    da = [r for r in records if r["mode"] == "da"]
    out: dict[str, Any] = {"mc": _acc(mc), "da": _acc(da), "n_mc": len(mc), "n_da": len(da)}
    for part, key in (("fewshot", "fewshot"), ("zeroshot", "zeroshot"), ("regular", "regular")):
        out[f"mc_{key}"] = _acc([r for r in mc if r["part"] == part])
        out[f"da_{key}"] = _acc([r for r in da if r["part"] == part])
        out[f"n_mc_{key}"] = sum(r["part"] == part for r in mc)
        out[f"n_da_{key}"] = sum(r["part"] == part for r in da)
    by_kind: dict[str, dict] = {}
    for kind in MC_KINDS + DA_KINDS:
        rs = [r for r in records if r["kind"] == kind]
        if rs:
            mode = "mc" if kind in MC_KINDS else "da"
            by_kind[kind] = {
                mode: _acc(rs),
                "n": len(rs),
                **{p: _acc([r for r in rs if r["part"] == p]) for p in PARTS},
            }
    out["by_kind"] = by_kind
    out["traceable"] = _acc([{"correct": r["traceable"]} for r in records])
    out["verifier_pass"] = _acc([{"correct": not r["reasons"]} for r in records])
    out["consistent"] = _acc([{"correct": r["consistent"]} for r in records if "consistent" in r])
    out["seconds_per_item"] = round(sum(r["seconds"] for r in records) / max(len(records), 1), 3)
    return out


def run_items(
    backend: Backend,
    items: list,
    progress: Callable | None = None,
    label: str = "",
    protocol: str = "letter",
    batch_size: int = 16,
) -> list:
    """Answer and score items: in batches where the backend can (``answer_batch``, the
    letter protocol), one by one otherwise."""
    if protocol == "letter" and batch_size > 1 and hasattr(backend, "answer_batch"):
        return answer_items_batched(backend, items, batch_size, progress=progress, label=label)
    records = []
    t0 = time.perf_counter()
    for i, it in enumerate(items, 1):
        records.append(answer_item(backend, it, protocol=protocol))
        if progress and (i % 50 == 0 or i == len(items)):
            acc = _acc(records)
            progress(f"{label} {i}/{len(items)}  accuracy so far {acc:.3f}  {time.perf_counter() - t0:.0f} s")
    return records


class ReferenceAnswer(Backend):
    """The corpus's own answer to an item, scored like a model's: the ceiling.

    A DA reference answer reads the *extracted* evidence perfectly, so it misses only
    where the skeleton's value is more than 10 % off the truth. (An MC reference answer
    is written from the label, so its MC is 1 by construction.)
    """

    name = "reference"

    def __init__(self, answer: str):
        self.answer = answer

    def generate(self, prompt, **kw):
        yield self.answer

    def choose(self, prompt, choices, **kw):
        answer = self.answer
        prefix = cut_at_marker(answer)
        got = answer[len(prefix) :].strip()
        return Choice(prefix, [0.0 if str(c) == got else -math.inf for c in choices])


def ceiling(items: list) -> dict | None:
    """Return the summary of the corpus's reference answers (None when items have none)."""
    if not items or any("answer" not in it for it in items):
        return None
    return summarize([answer_item(ReferenceAnswer(it["answer"]), it) for it in items])


def evaluate_vqa(
    qa_dir,
    backend: Backend,
    *,
    base_backend: Backend | None = None,
    no_evidence_backend: Backend | None = None,
    tiny_backend: Backend | None = None,
    no_reads: bool = True,
    dataset=None,
    limit_per_kind: int | None = None,
    progress: Callable | None = None,
    model_name: str = "",
    split: str = "test",
    mc_protocol: str = "letter",
) -> dict:
    """Evaluate ``backend`` on a corpus split (the test split unless told) with the
    ablations it is given; ``split="train"`` shows what the model learned of its own data.

    ``mc_protocol`` is ``letter`` or ``cloze`` (see the module docstring).
    """
    if mc_protocol not in MC_PROTOCOLS:
        raise RootscopeError(f"unknown MC protocol {mc_protocol!r} ({' or '.join(MC_PROTOCOLS)})")
    items = select(read_items(qa_dir, split), limit_per_kind)
    t0 = time.perf_counter()
    records = run_items(backend, items, progress, "model", mc_protocol)
    report = {
        "model": model_name,
        "qa_dir": str(qa_dir),
        "split": split,
        "n_items": len(items),
        "limit_per_kind": limit_per_kind,
        "mc_protocol": mc_protocol,
        # local models decode grounded unless --free-decoding (rootscope.lm.grounding)
        "decoding": "grounded" if getattr(backend, "grounded", False) else "free",
        **summarize(records),
        "ablations": {},
        "ceiling": ceiling(items),
    }
    abl = report["ablations"]
    if base_backend is not None:
        abl["no_finetune"] = summarize(run_items(base_backend, items, progress, "no_finetune", mc_protocol))
    if no_evidence_backend is not None:
        ne = [without_evidence(it) for it in items]
        abl["no_evidence"] = summarize(run_items(no_evidence_backend, ne, progress, "no_evidence", mc_protocol))
    if no_reads and any(it.get("reads") for it in items):
        nr = [without_reads(it) for it in items]
        abl["no_reads"] = summarize(run_items(backend, nr, progress, "no_reads", mc_protocol))
    if dataset is not None:
        truth = ablations.truth_evidence_items(items, dataset, Path(qa_dir) / "reference.json")
        abl["truth_evidence"] = summarize(run_items(backend, truth, progress, "truth_evidence", mc_protocol))
    if any(it.get("reads") for it in items):
        abl["reads_alone"] = reads_alone(items)
    if tiny_backend is not None:
        abl["tiny"] = summarize(run_items(tiny_backend, items, progress, "tiny", mc_protocol))
    if split != "train":  # the classifier learns the train split: scored on it, it says nothing
        train = read_items(qa_dir, "train")
        try:
            cl = ablations.classical_mc(train, items)
        except RootscopeError as e:  # a corpus too small for it: the models' results still stand
            abl["classical"] = {"mc": None, "da": None, "n": 0, "error": str(e)}
            if progress:
                progress(f"classical baseline not run: {e}")
        else:
            same = [r for r in records if r["kind"] in cl.get("kinds", [])]
            abl["classical"] = {
                "mc": cl["mc"],
                "da": None,
                "n": cl["n"],
                "kinds": cl.get("kinds"),
                "by_kind": cl.get("by_kind"),
                "by_part": cl.get("by_part"),
                "model_mc_same_kinds": _acc(same),
            }
    report["seconds"] = round(time.perf_counter() - t0, 1)
    report["items"] = records
    return report


# --------------------------------------------------------------------------- markdown


def _f(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def markdown_report(report: dict, command: str = "") -> str:
    """Return the report's tables in the layout of the paper's Tables II-V."""
    a = report.get("ablations", {})
    lines = ["# VQA evaluation", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    protocol = {
        "cloze": (
            "species and root system types: each option's name scored where the "
            "answer names its class; conditions and judgments: the letter"
        ),
        "letter": "the option letter scored after the model's own reasoning",
    }.get(report.get("mc_protocol", "letter"), report.get("mc_protocol"))
    lines += [
        (
            f"Model: `{report.get('model')}`; corpus `{report.get('qa_dir')}`; "
            f"{report['n_items']} {report.get('split', 'test')} items ({report['n_mc']} MC, "
            f"{report['n_da']} DA). MC protocol: {protocol}."
            + (f" Decoding: {report['decoding']}." if report.get("decoding") else "")
        ),
        "",
        "## Accuracy (Table II layout)",
        "",
        "| model | MC | DA | MC few-shot | DA few-shot | MC zero-shot | DA zero-shot |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]

    def row(name, s):
        return (
            f"| {name} | {_f(s.get('mc'))} | {_f(s.get('da'))} | {_f(s.get('mc_fewshot'))} | "
            f"{_f(s.get('da_fewshot'))} | {_f(s.get('mc_zeroshot'))} | {_f(s.get('da_zeroshot'))} |"
        )

    lines.append(row("rootscope analyst", report))
    if report.get("ceiling"):
        lines.append(row("ceiling: the corpus's reference answers", report["ceiling"]))
    labels = {
        "reads_alone": "classical: the calibrated reads alone (no language model)",
        "tiny": "tiny: the 3.6 M model trained from scratch",
    }
    for name in ("no_finetune", "no_evidence", "no_reads", "truth_evidence", "reads_alone", "tiny"):
        if name in a:
            lines.append(row(labels.get(name, name), a[name]))
    if "classical" in a and a["classical"].get("error"):
        lines += ["", f"The classical baseline was not run: {a['classical']['error']}."]
    elif "classical" in a:
        c = a["classical"]
        lines.append(
            f"| gradient boosting on the 25 evidence numbers ({', '.join(c.get('kinds') or [])}) | "
            f"{_f(c.get('mc'))} | - | - | - | - | - |"
        )
        lines += [
            "",
            (f"On the same kinds the analyst's MC is {_f(c.get('model_mc_same_kinds'))} ({c.get('n')} items)."),
        ]
    if report.get("ceiling"):
        v = report["ceiling"]["by_kind"].get("value", {}).get("da")
        lines += [
            "",
            (
                "The ceiling row scores the corpus's own answers: DA below 1 is where the skeleton's "
                f"value is more than 10 % off the truth (value items: {_f(v)}); MC reference "
                "answers are written from the label."
            ),
        ]
    lines += [
        "",
        "## Ablations (Tables IV-V layout)",
        "",
        "| variant | MC | DA | ΔMC | ΔDA |",
        "|---|---:|---:|---:|---:|",
    ]
    for name in ("no_finetune", "no_evidence", "no_reads", "truth_evidence", "tiny"):
        if name in a:
            s = a[name]
            dm = None if s["mc"] is None or report["mc"] is None else s["mc"] - report["mc"]
            dd = None if s["da"] is None or report["da"] is None else s["da"] - report["da"]
            lines.append(
                f"| {name} | {_f(s['mc'])} | {_f(s['da'])} | "
                f"{'-' if dm is None else f'{dm:+.2f}'} | {'-' if dd is None else f'{dd:+.2f}'} |"
            )
    lines += [
        "",
        "## Per kind (Table III layout)",
        "",
        "| kind | mode | n | accuracy | regular | few-shot | zero-shot |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for kind, s in report["by_kind"].items():
        mode = "mc" if "mc" in s else "da"
        lines.append(
            f"| {kind} | {mode.upper()} | {s['n']} | {_f(s[mode])} | {_f(s.get('regular'))} | "
            f"{_f(s.get('fewshot'))} | {_f(s.get('zeroshot'))} |"
        )
    lines += [
        "",
        (
            f"Answers whose every number is a cited evidence field: {_f(report.get('traceable'))}; "
            f"answers passing the whole verifier: {_f(report.get('verifier_pass'))}; "
            f"answers saying only true things about their own evidence (the verifier without the "
            f"label's checks, as in chat): {_f(report.get('consistent'))}; "
            f"{report.get('seconds_per_item')} s per item."
        ),
        "",
    ]
    return "\n".join(lines)
