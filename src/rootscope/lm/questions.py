"""Reading a chat question: its options, its threshold and the kind of item it asks for.

- ``split_options`` cuts ``A) ... B) ...`` options off a question;
- ``parse_threshold`` reads a judgment's field, comparison and number (a number written
  with a length unit is converted to the plants' unit with ``corpus.fields.unit_factor``);
- ``guess_kind`` names the corpus item kind the question is (value, judgment, compare,
  inference or mc_choice).
"""

from __future__ import annotations

import re

from ..corpus.fields import FIELD_BY_NAME, FIELDS, unit_factor
from ..corpus.templates import LETTERS

_OPTION = re.compile(r"(?:^|(?<=[\s,;:]))\(?([A-E])\)\s*")
_JUDGMENT = re.compile(r"\b(true or false|would you say)\b", re.IGNORECASE)
_COMPARE = re.compile(r"\b(which (plant|root system|one)|compare)\b", re.IGNORECASE)
_INFERENCE = re.compile(r"\b(infer|suggests?|environment|stress|soil|grown under|growth condition)\b",
                        re.IGNORECASE)
_OPS = ((">", re.compile(r">|\b(greater|more|exceeds?|above|larger|higher|beyond|over)\b",
                         re.IGNORECASE)),
        ("<", re.compile(r"<|\b(less|below|under|smaller|lower|fewer|short of)\b", re.IGNORECASE)))
_NUMBER = re.compile(r"(-?\d+(?:\.\d+)?)\s*(mm|cm|m)?(?![a-z])", re.IGNORECASE)


def split_options(question: str) -> tuple:
    """Return (question, options) of a line like ``Which type? A) tap B) fibrous``.

    Options are ``A)`` (or ``(A)``) markers in order from A, at least two; otherwise the
    options are None and the question is the line.
    """
    marks = list(_OPTION.finditer(question))
    if len(marks) < 2 or "".join(m.group(1) for m in marks) != LETTERS[:len(marks)]:
        return question, None
    ends = [m.start() for m in marks[1:]] + [len(question)]
    options = [question[m.end():e].strip(" ,;") for m, e in zip(marks, ends, strict=True)]
    head = re.sub(r"(?i)\s*options?\s*:?\s*$", "", question[:marks[0].start()]).strip()
    return head, options


def _field_mention(text: str) -> tuple:
    """Return (field name, span) of the longest field label or name the text mentions."""
    low = text.lower()
    best = (None, (0, 0))
    for f in FIELDS:
        for words in (f.label, f.name, f.name.replace("_", " ")):
            m = re.search(rf"\b{re.escape(words)}\b", low)
            if m and m.end() - m.start() > best[1][1] - best[1][0]:
                best = (f.name, m.span())
    return best


def parse_threshold(question: str, units: str) -> dict | None:
    """Return the threshold of a judgment question, or None when it names none.

    It needs a field (its label or name), a comparison (greater/more/above/...,
    less/below/under/..., or > and <) and a number; a number written with a length unit
    (mm, cm, m) is converted to the plants' ``units``. The result has the corpus form
    ``{"value", "kind", "field", "op"}``.
    """
    text = re.sub(r"(?i)\bplants?[\s_]*\d+", " ", question)
    name, (a, b) = _field_mention(text)
    if name is None:
        return None
    text = text[:a] + " " + text[b:]
    hits = []
    for op, rx in _OPS:
        m = rx.search(text)
        if m:
            hits.append((m.start(), op))
    num = _NUMBER.search(text)
    if not hits or num is None:
        return None
    kind = FIELD_BY_NAME[name].kind
    value = float(num.group(1))
    value *= unit_factor(kind, (num.group(2) or "").lower(), units)
    return {"value": value, "kind": kind, "field": name, "op": min(hits)[1]}


def guess_kind(question: str, n_plants: int, options, threshold) -> str:
    """Return the item kind of a question.

    Options -> ``mc_choice`` (the verifier reads an option letter from every ``mc_*``
    kind); "true or false", "would you say" or a threshold -> ``judgment``; several
    plants and "which plant/root system/one" or "compare" -> ``compare``; a question
    about the growing environment -> ``inference``; otherwise ``value``.
    """
    if options:
        return "mc_choice"
    if threshold is not None or _JUDGMENT.search(question):
        return "judgment"
    if n_plants > 1 and _COMPARE.search(question):
        return "compare"
    if _INFERENCE.search(question):
        return "inference"
    return "value"
