"""The consistency filter: does an answer say only true things about its own evidence?

The paper's automatic filtering, made exact. ``verify(answer, item)`` reads the answer
text (a generated training pair's or, later, a model's) against the item's evidence
block, options, threshold, label and class profile, and returns the reasons it fails,
most basic first (empty list: consistent). Reasons:

- ``bad_format``: no "Evidence:" part first, or it cites no field.
- ``missing_conclusion``: no "Answer:" part, or a conclusion it cannot read.
- ``unknown_reference``: a ``[[...]]`` that names no field of the evidence (a typo, a
  field without a value, ``[[field]]`` in a several-plant prompt, a plant that is not
  there, ``[[threshold]]`` without a threshold).
- ``label_mismatch``: a citation after another field's label (``the root count
  [[total_length]]``), or an Evidence line whose parts are not each one citation after
  its own label (``maximum root radius [[max_depth]]``; ``corpus.labels``).
- ``number_outside_reference``: a digit outside references and the names of the
  item's plants (``plant 7`` in an item of two plants is a number).
- ``level_contradiction``: a level word after a reference, ``[[f]] (high)``, that is not
  the level the evidence gives that field (or is not a level word).
- ``comparison_false``: a stated comparison ``[[a]] > [[b]]`` (also <, >=, <=, =; chains)
  that does not hold on the evidence values; a judgment whose True/False disagrees with
  the evidence value against the threshold; a compare conclusion that is not the
  extreme plant on the evidence.
- ``read_contradiction``: the answer cites a read (``[[species_read]]``, ...) but concludes
  something other than what that read ranks first, and its reasoning does not say why
  ("despite the read" / "although the read").
- ``conclusion_not_label``: the conclusion differs from the label.
- ``conclusion_unsupported``: a class conclusion (species, system, condition) that the
  evidence levels do not support (its profile, see ``support``).

A pair is rejected when the list is not empty; ``tally`` counts rejections by their
first reason and by every reason.

An item without a label (``label`` None: a question asked in ``rootscope chat``) gets
only the checks that need none: ``conclusion_not_label``, ``conclusion_unsupported``
and the compare conclusion against the extreme plant (its field and direction come from
the label) are skipped; a judgment's True/False is still checked against its threshold.
"""

from __future__ import annotations

import re
from collections import Counter

from .evidence import LEVELS
from .labels import mismatched
from .render import REF_RE, lookup, parse_ref
from .templates import (
    CONCLUSION_KEYWORDS,
    LETTERS,
    consistent_direction,
    consistent_index,
)

REASONS = (
    "bad_format",
    "missing_conclusion",
    "unknown_reference",
    "label_mismatch",
    "number_outside_reference",
    "level_contradiction",
    "comparison_false",
    "read_contradiction",
    "conclusion_not_label",
    "conclusion_unsupported",
)
_READ_EXCUSE = re.compile(r"\b(despite|although|even though)\b[^.]*\bread\b", re.IGNORECASE)

_REF = r"\[\[(?:plant_\d+\.)?[a-z][a-z0-9_]*\]\]"
_LEVEL_CLAIM = re.compile(rf"({_REF})\s*\(([^()]*)\)")
_CHAIN = re.compile(rf"{_REF}(?:\s*(?:>=|<=|>|<|=)\s*{_REF})+")
_CHAIN_PART = re.compile(rf"({_REF})|(>=|<=|>|<|=)")
_EPS = 1e-9


def _split(answer: str):
    """Return (evidence part, reasoning+rest, conclusion text or None)."""
    m = re.search(r"(?im)^\s*answer\s*:\s*(.*)$", answer)
    conclusion = m.group(1).strip() if m else None
    body = answer[: m.start()] if m else answer
    return body, conclusion


def _compare(a: float, op: str, b: float) -> bool:
    tol = _EPS * max(1.0, abs(a), abs(b))
    return {">": a > b + tol, "<": a < b - tol, ">=": a >= b - tol, "<=": a <= b + tol, "=": abs(a - b) <= tol}[op]


def read_conclusion(kind: str, text: str | None, item: dict):
    """Return the conclusion of an answer as a comparable value, or None if unreadable.

    value -> (plant index, field); judgment -> bool; mc_* -> letter; compare -> plant
    index; inference -> condition key (exactly one condition's keywords must occur).
    """
    if not text:
        return None
    if kind == "value":
        m = REF_RE.search(text)
        if not m:
            return None
        plant, name = parse_ref(m)
        read = (item.get("reads") or {}).get(name) if plant is None else None
        if read is not None and read["what"] == "value":  # the value read estimates one field
            return (read.get("plant") or 1, read["field"])
        return (plant or 1, name)
    if kind == "judgment":
        m = re.match(r"\W*(true|false|yes|no)\b", text, re.IGNORECASE)
        return None if not m else m.group(1).lower() in ("true", "yes")
    if kind.startswith("mc_"):
        m = re.match(r"\W*\(?([A-Ea-e])\b", text)
        return None if not m else m.group(1).upper()
    if kind == "compare":
        m = re.search(r"plant\s*(\d+)", text, re.IGNORECASE)
        return None if not m else int(m.group(1))
    if kind == "inference":
        low = text.lower()
        hits = [c for c, kws in CONCLUSION_KEYWORDS.items() if any(k in low for k in kws)]
        if "control" in hits and len(hits) > 1 and "no stress" not in low:
            hits.remove("control")
        return hits[0] if len(hits) == 1 else None
    return None


def label_conclusion(item: dict):
    """The conclusion the label asks for, in ``read_conclusion``'s form."""
    lab, kind = item["label"], item["kind"]
    if kind == "value":
        return (lab.get("plant") or 1, lab["field"])
    if kind == "judgment":
        return bool(lab["answer"])
    if kind.startswith("mc_"):
        return lab["letter"]
    if kind == "compare":
        return int(lab["plant"])
    if kind == "inference":
        return lab["condition"]
    raise ValueError(f"unknown kind {kind!r}")


def support(item: dict) -> bool:
    """Return True when the evidence levels support the label's class profile.

    Profiles (``item["profile"]``): ``direction`` (a condition's signature: a field at a
    level on the expected side of typical supports, on the other side opposes; support
    needs supporters - opposers >= 1), ``index`` (a species' or system's typical level
    per distinctive field: within one level supports, two or more away opposes; support
    needs supporters > opposers), ``control`` (at most one signature field at a "very"
    level). No profile: nothing to check.
    """
    prof = item.get("profile")
    if not prof or not prof.get("fields"):
        return True
    fields = item["plants"][0]["fields"]
    levels = {n: fields.get(n, {}).get("level") for n in prof["fields"]}
    if prof["type"] == "control":
        return sum(1 for lv in levels.values() if lv in ("very low", "very high")) <= 1
    if prof["type"] == "direction":
        s = [consistent_direction(levels[n], d) for n, d in prof["fields"].items()]
        return sum(x > 0 for x in s) - sum(x < 0 for x in s) >= 1
    s = [consistent_index(levels[n], e) for n, e in prof["fields"].items()]
    return sum(x > 0 for x in s) > sum(x < 0 for x in s)


def verify(answer: str, item: dict) -> list:
    """Return the reasons ``answer`` is inconsistent with ``item`` (empty: it passes)."""
    reasons: list = []

    def add(r):
        if r not in reasons:
            reasons.append(r)

    text = answer or ""
    body, conclusion = _split(text)
    ev = re.match(r"\s*evidence\s*:(.*?)(?:\n|$)", body, re.IGNORECASE | re.DOTALL)
    if not ev or not REF_RE.search(ev.group(1)):
        add("bad_format")
    kind = item["kind"]
    labelled = item.get("label") is not None
    got = read_conclusion(kind, conclusion, item)
    if got is None:
        add("missing_conclusion")
    # references
    for m in REF_RE.finditer(text):
        plant, name = parse_ref(m)
        if lookup(item, plant, name) is None:
            add("unknown_reference")
    if re.search(r"\[\[(?!(?:plant_\d+\.)?[a-z][a-z0-9_]*\]\])", text):
        add("unknown_reference")  # a malformed reference
    known = {m.group(0)[2:-2] for m in REF_RE.finditer(text) if lookup(item, *parse_ref(m)) is not None}
    if mismatched(text, known):
        add("label_mismatch")
    stripped = REF_RE.sub(" ", text)
    n_plants = len(item["plants"])
    stripped = re.sub(  # "plant k" names a plant of the item; "plant 7" of two plants is a number
        r"(?i)\bplants?\s+(\d+)\b", lambda m: " " if 1 <= int(m.group(1)) <= n_plants else m.group(0), stripped
    )
    if re.search(r"\d", stripped):
        add("number_outside_reference")
    # level claims
    for m in _LEVEL_CLAIM.finditer(text):
        word = " ".join(m.group(2).lower().split())
        rm = REF_RE.match(m.group(1))
        plant, name = parse_ref(rm)
        e = lookup(item, plant, name)
        if e is None:
            continue  # already unknown_reference
        if word in LEVELS or word in ("very-low", "very-high"):
            if e["level"] is not None and word.replace("-", " ") != e["level"]:
                add("level_contradiction")
        elif any(w in word for w in ("low", "high", "typical", "average", "medium", "normal")):
            add("level_contradiction")
    # stated comparisons
    for m in _CHAIN.finditer(text):
        toks = _CHAIN_PART.findall(m.group(0))
        vals, ops = [], []
        for r, op in toks:
            if r:
                p, n = parse_ref(REF_RE.match(r))
                e = lookup(item, p, n)
                vals.append(None if e is None or e["value"] is None else float(e["value"]))
            else:
                ops.append(op)
        for a, op, b in zip(vals, ops, vals[1:], strict=False):
            if a is not None and b is not None and not _compare(a, op, b):
                add("comparison_false")
    # the conclusion against the evidence itself
    if got is not None and kind == "judgment" and item.get("threshold"):
        t = item["threshold"]
        plant = item["label"].get("plant") if labelled else None
        e = lookup(item, plant if len(item["plants"]) > 1 else None, t["field"])
        if e is not None:
            holds = _compare(float(e["value"]), t["op"], float(t["value"]))
            if holds != got:
                add("comparison_false")
    if got is not None and kind == "compare" and labelled:
        name, direction = item["label"]["field"], item["label"]["direction"]
        by_plant: dict[int, float] = {}
        for k in range(1, len(item["plants"]) + 1):
            e = lookup(item, k, name)
            if e is not None:
                by_plant[k] = float(e["value"])
        if got in by_plant:
            best = max(by_plant.values()) if direction == "max" else min(by_plant.values())
            others = [v for k, v in by_plant.items() if k != got]
            strict = all(_compare(by_plant[got], ">" if direction == "max" else "<", v) for v in others)
            if by_plant[got] != best or not strict:
                add("comparison_false")
    if got is not None and not _READ_EXCUSE.search(text):
        for m in REF_RE.finditer(text):
            plant, name = parse_ref(m)
            e = lookup(item, plant, name)
            if e is not None and e["kind"] == "read" and not _agrees(kind, got, e["read"]):
                add("read_contradiction")
    if got is not None and labelled and got != label_conclusion(item):
        add("conclusion_not_label")
    if (
        got is not None
        and labelled
        and got == label_conclusion(item)
        and kind in ("mc_species", "mc_system_type", "mc_condition", "inference")
        and not support(item)
    ):
        add("conclusion_unsupported")
    if (
        kind.startswith("mc_")
        and got is not None
        and item.get("options")
        and LETTERS.index(got) >= len(item["options"])
    ):
        add("missing_conclusion")
    return sorted(reasons, key=REASONS.index)


def _agrees(kind: str, got, read: dict) -> bool:
    """Does a conclusion (``read_conclusion``'s form) agree with a read's likeliest entry?
    A read of another question (a species read cited in a condition answer) always does."""
    top = read["ranked"][0]
    what = read["what"]
    if kind.startswith("mc_") and top.get("letter"):
        return got == top["letter"]
    if kind == "judgment" and what == "boolean":
        return got == top["key"]
    if kind == "compare" and what == "plant":
        return got == top["key"]
    if kind == "inference" and what == "condition":
        return got == top["key"]
    return True


def tally(results) -> dict:
    """Return {"checked", "passed", "rejected", "by_reason" (first reason), "all_reasons"}."""
    first: Counter[str] = Counter()
    every: Counter[str] = Counter()
    n = passed = 0
    for reasons in results:
        n += 1
        if not reasons:
            passed += 1
            continue
        first[reasons[0]] += 1
        every.update(reasons)
    return {
        "checked": n,
        "passed": passed,
        "rejected": n - passed,
        "by_reason": {r: first[r] for r in REASONS if first[r]},
        "all_reasons": {r: every[r] for r in REASONS if every[r]},
    }
