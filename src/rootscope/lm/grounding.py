"""Grounded decoding: the analyst cites only what its prompt holds, and copies its levels.

A small model copies its evidence imperfectly: on the 210 test items of docs/vqa.md the
shipped analyst (free decoding) wrote a level word after a citation that was not the
evidence's level in 135 answers, and cited a field the prompt does not have (a trait
without its ``plant_k.`` prefix in a several-plant prompt, a field name of its own) in 32.
Both are copying errors, not decisions, so the decoder prevents them, the way grammar-
constrained decoding keeps a model's JSON valid:

- inside ``[[...]]`` only the names the prompt defines can be written: its trait lines
  (``- plant_2.depth = 43.4 cm (typical)``), its reads (``species_read: ...``), and
  ``threshold`` when the question states a number;
- after a cited field that has a level, ``[[depth]] (`` can only go on with that level
  and ``)``: ``[[depth]] (typical)``;
- a loop (the same run of tokens written twice) ends the reasoning: the decoder writes
  ``Answer:`` so that the model concludes instead of repeating itself to the token limit.

Everything else (which fields to cite, the reasoning, the conclusion) stays the model's:
the constraint only removes continuations that would misquote the prompt. At each step
the model's likeliest token is kept when the text it makes is still valid; else the next
likeliest valid one among the top ``TOP_K`` (a sampled token that is not valid is
replaced the same way), else the one token that goes on with the name or level, and
when there is none the step is left free. ``Grammar.from_prompt`` returns None for a prompt
without evidence (nothing to ground), so such prompts decode freely.
"""

from __future__ import annotations

import re
from bisect import bisect_left
from dataclasses import dataclass, field

_NAME = r"(?:plant_\d+\.)?[a-z][a-z0-9_]*"
_FIELD_LINE = re.compile(rf"(?m)^- ({_NAME}) = [^\n]*?(?:\(([a-z ]+)\))?[ \t]*$")
_READ_LINE = re.compile(r"(?m)^([a-z][a-z0-9_]*_read): ")
_QUESTION = re.compile(r"\[Question\]\s*(.*?)(?:\[Answer\]|\Z)", re.DOTALL)
_LAST_REF = re.compile(rf"\[\[({_NAME})\]\]([^\[]*)\Z")
_LEVEL_TAIL = re.compile(r"\A\s*\(([^()\n]*)(\)?)")
#: the line that holds the conclusion
ANSWER_MARKER = "Answer:"
#: the likeliest tokens tried, in order, before a step is left free
TOP_K = 64
#: a run of this many tokens written a second time is a loop
LOOP_WINDOW = 24


@dataclass
class Grammar:
    """What a prompt lets its answer cite: reference name -> its level (None: no level)."""

    levels: dict
    names: list = field(init=False)

    def __post_init__(self):
        self.names = sorted(self.levels)

    @classmethod
    def from_prompt(cls, prompt: str) -> Grammar | None:
        """Read the names a prompt defines (its evidence and reads); None if it has none."""
        levels: dict = {}
        for m in _FIELD_LINE.finditer(prompt):
            levels[m.group(1)] = m.group(2)
        for m in _READ_LINE.finditer(prompt):
            levels[m.group(1)] = None
        if not levels:
            return None
        q = _QUESTION.search(prompt)
        if q and re.search(r"\d", q.group(1)):
            levels["threshold"] = None
        return cls(levels)

    def valid(self, text: str) -> bool:
        """Is ``text`` (the answer so far) a valid start: every reference in its last
        ``[[...]]`` a prompt name (or the start of one), and the level written after it
        (or its start) the evidence's level?"""
        i = text.rfind("[[")
        if i < 0:
            return True
        rest = text[i + 2 :]
        j = rest.find("]]")
        if j < 0:  # inside a reference
            return any((n + "]]").startswith(rest) for n in self.names)
        name = rest[:j]
        if name not in self.levels:
            return False
        level = self.levels[name]
        m = _LEVEL_TAIL.match(rest[j + 2 :])
        if level is None or not m:
            return True
        word, closed = m.group(1), m.group(2)
        if closed:
            return word == level
        return level.startswith(word)

    def forced(self, text: str) -> str | None:
        """The text that must follow ``text`` when there is exactly one way on (the rest
        of an unambiguous name or of a level), else None."""
        i = text.rfind("[[")
        if i < 0:
            return None
        rest = text[i + 2 :]
        j = rest.find("]]")
        if j < 0:
            ends = [n + "]]" for n in self.names if (n + "]]").startswith(rest)]
            return ends[0][len(rest) :] if len(ends) == 1 else None
        level = self.levels.get(rest[:j])
        m = _LEVEL_TAIL.match(rest[j + 2 :])
        if level is None or not m or m.group(2) or not level.startswith(m.group(1)):
            return None
        return level[len(m.group(1)) :] + ")"


def has_loop(ids: list, window: int = LOOP_WINDOW) -> bool:
    """Do the last ``window`` tokens of ``ids`` occur earlier in it as well?"""
    if len(ids) < 2 * window:
        return False
    tail = ids[-window:]
    first = tail[0]
    for k in range(len(ids) - 2 * window + 1):
        if ids[k] == first and ids[k : k + window] == tail:
            return True
    return False


class TokenPieces:
    """Each token's text, and the tokens whose text starts a given string."""

    def __init__(self, tokenizer):
        n = len(tokenizer)
        self.pieces = tokenizer.batch_decode([[i] for i in range(n)])
        self.order = sorted(range(n), key=lambda i: self.pieces[i])
        self.sorted = [self.pieces[i] for i in self.order]
        self.exact: dict = {}
        for i, p in enumerate(self.pieces):
            self.exact.setdefault(p, []).append(i)

    def starting(self, text: str) -> list:
        """Tokens that write ``text`` or a start of it (longest first), then the rest of
        those that begin with it."""
        ids = []
        for k in range(len(text), 0, -1):
            ids.extend(self.exact.get(text[:k], ()))
        lo = bisect_left(self.sorted, text)
        hi = bisect_left(self.sorted, text + "\U0010ffff")
        ids.extend(i for i in self.order[lo:hi] if i not in ids)
        return ids


_PIECES: dict = {}


def token_pieces(tokenizer) -> TokenPieces:
    """The (cached) ``TokenPieces`` of a tokenizer."""
    key = id(tokenizer)
    if key not in _PIECES:
        _PIECES[key] = TokenPieces(tokenizer)
    return _PIECES[key]


class Grounding:
    """The decoding state of one answer: its grammar, and the answer text so far."""

    def __init__(self, grammar: Grammar, tokenizer):
        self.grammar = grammar
        self.tokenizer = tokenizer
        self.pieces = token_pieces(tokenizer)
        self.concluding = False  # a loop was found: ``Answer:`` is being written

    def pick(self, text: str, ids: list, ranked) -> int | None:
        """Return the token to write after ``text`` (the answer so far, from tokens
        ``ids``), trying ``ranked`` (token ids, likeliest first) in order; None: the
        step is free (take the model's choice)."""
        if not self.concluding and ANSWER_MARKER not in text and has_loop(ids):
            self.concluding = True
        if self.concluding:
            tail = "\n" + ANSWER_MARKER
            done = next((k for k in range(len(tail), 0, -1) if text.endswith(tail[:k])), 0)
            if done == len(tail) or ANSWER_MARKER in text:
                self.concluding = False
                return None
            return self._first(tail[done:])
        pieces = self.pieces.pieces
        for k, t in enumerate(ranked):
            if self.grammar.valid(text + pieces[int(t)]):
                return None if k == 0 else int(t)
        rest = self.grammar.forced(text)
        return self._first(rest) if rest else None

    def _first(self, text: str) -> int | None:
        """The token that writes the longest start of ``text`` (None: no token does)."""
        ids = self.pieces.starting(text)
        return ids[0] if ids else None

    def allows(self, text: str, token: int) -> bool:
        """May ``token`` follow ``text``?"""
        return self.grammar.valid(text + self.pieces.pieces[token])
