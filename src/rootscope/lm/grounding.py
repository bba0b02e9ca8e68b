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
- every citation is named by its own label (``corpus.labels``): the answer opens with
  ``Evidence: `` and that line holds only citations, each after its label (``maximum
  depth [[max_depth]] (low)``), and anywhere a citation right after a field's label is
  that field's (``the root count [[`` goes on with ``root_count``). Where the model's words
  fit no citation of the line, it goes on with the nearest one not cited yet (the label
  with the word the model wanted: ``radius`` -> ``mean root radius``). On the 210 test
  items the shipped analyst had misnamed what it cited in 64 answers (``maximum root
  radius`` before the maximum depth), which the verifier did not check then;
- a loop (the same run of tokens written twice) ends the reasoning: the decoder writes
  ``Answer:`` so that the model concludes instead of repeating itself to the token limit;
  so does a reasoning that comes within ``ANSWER_RESERVE`` tokens of the answer's budget.

Everything else (which fields to cite, the reasoning, the conclusion) stays the model's:
the constraint only removes continuations that would misquote the prompt. At each step
the model's likeliest token is kept when the text it makes is still valid; else the next
likeliest valid one among the top ``TOP_K`` (a sampled token that is not valid is
replaced the same way), else the one token that goes on with the name or level, and
when there is none the step is left free. ``Grammar.from_prompt`` returns None for a prompt
without evidence (nothing to ground), so such prompts decode freely.

The verifier's consistency rules (``corpus.verify``) are kept while decoding as well, where
the prompt states the fact (docs/vqa.md, "Grounded decoding"):

- what a read ranks first is copied: after ``the condition read ranks `` only the read's
  likeliest entry and `` first`` can follow;
- a stated comparison holds on the evidence: after ``[[a]] >`` only a right-hand side that
  makes it true (another plant's same field, or the question's ``[[threshold]]``) can be
  named, and a comparator that no such right-hand side makes true cannot be written;
- the question's read (``key_read``: the read with the options' letters, the threshold,
  comparison or value read, else the read of the question's topic) is cited first: the
  answer opens with ``Evidence: <its label> [[<it>]]`` as the corpus answers do;
- the ``Answer:`` line is one of the question's answer forms (an option letter, True or
  False, ``plant k``, a condition the read lists, a field reference) and ends the answer;
  a question without its read takes the forms of its kind as the verifier reads it (a
  field, the one it names if any; True or False, the one the evidence decides where the
  question states a threshold; ``plant k``; a condition), and where it has no forms (a
  choice without options) the line's end is the answer's end;
- only the prompt's plants can be named ("plant 3" of two plants is refused);
  when the answer cites the key read and its reasoning gives no reason to differ
  ("despite / although ... the read"), the form is the one the read ranks first.

So the language model chooses what else to cite and how to explain it, and may still
conclude against the read if it says why; a conclusion that contradicts its own cited
evidence without a word cannot be decoded.
"""

from __future__ import annotations

import re
from bisect import bisect_left
from dataclasses import dataclass, field

from ..corpus.labels import ANY_REF, base_name, forms, named_before
from ..corpus.reads import CONDITION_NAMES
from ..corpus.templates import READ_LABELS

_NAME = r"(?:plant_\d+\.)?[a-z][a-z0-9_]*"
_FIELD_LINE = re.compile(rf"(?m)^- ({_NAME}) = [^\n]*?(?:\(([a-z ]+)\))?[ \t]*$")
_QUESTION = re.compile(r"\[Question\]\s*(.*?)(?:\[Answer\]|\Z)", re.DOTALL)
_LEVEL_TAIL = re.compile(r"\A\s*\(([^()\n]*)(\)?)")
_READ_LINE = re.compile(r"(?m)^([a-z][a-z0-9_]*_read): ([^\n]*)$")
_ENTRY = re.compile(r"\A(?:\(([A-E])\) )?(.+?) (\d+\.\d\d)\Z")
_VALUE = re.compile(r"= (-?\d[\d,]*(?:\.\d+)?(?:e[-+]?\d+)?)")
_LENGTH_UNIT = re.compile(r"(?m)^- (?:plant_\d+\.)?depth = \S+ (mm|cm|m)\b")
_COMPARISON = re.compile(rf"\[\[({_NAME})\]\]\s*(>=|<=|>|<|=)\s*(?:\[\[([a-z0-9_.]*)(\]\][^\[\n]*)?)?\Z")
_READ_LABEL_RE = "|".join(map(re.escape, READ_LABELS.values()))
_RANKS = re.compile(r"\bthe (" + _READ_LABEL_RE + r") ranks ([^;\n]*)\Z")
_RANKS_END = re.compile(r"\bthe (" + _READ_LABEL_RE + r") ranks\Z")  # the words it ranks come next
_RANKS_GLUED = re.compile(r"\bthe (?:" + _READ_LABEL_RE + r") ranks[^ ;\n][^;\n]*\Z")  # "ranksplant_"
_EXCUSE = re.compile(r"\b(despite|although|even though)\b[^.]*\bread\b", re.IGNORECASE)
_PLANT_PREFIX = re.compile(r"\bplant_(\d+)\.")
_PLANT_NAME = re.compile(r"(?i)\bplants?\s+(\d+)")  # "plant 2": which plant the text names
_READ_OF_LABEL = {label: name for name, label in READ_LABELS.items()}
_TOPIC_READ = {"condition": "condition_read", "species": "species_read", "system_type": "system_read"}
#: the line that holds the conclusion
ANSWER_MARKER = "Answer:"
#: the line every answer opens with: only citations, each after its label
EVIDENCE_MARKER = "Evidence: "
#: the likeliest tokens tried, in order, before a step is left free
TOP_K = 64
#: a run of this many tokens written a second time is a loop
LOOP_WINDOW = 24
#: the tokens kept for the ``Answer:`` line: with fewer left, the answer concludes
ANSWER_RESERVE = 24


@dataclass
class Grammar:
    """What a prompt lets its answer cite: reference name -> its level (None: no level),
    and the facts the consistency rules need (values, reads, the question's read)."""

    levels: dict
    #: reference name -> its value as the prompt shows it (fields and ``threshold``)
    values: dict = field(default_factory=dict)
    #: read name -> its entries, likeliest first: (option letter or None, label)
    reads: dict = field(default_factory=dict)
    #: the read the question asks for (None: none; the forms then come from ``kind``)
    key_read: str | None = None
    #: the corpus kind the verifier reads the question as (``questions.corpus_kind``)
    kind: str | None = None
    #: the question's threshold test: (field, comparator), its value in ``values["threshold"]``
    test: tuple | None = None
    #: the field the question names (``questions.field_mention``), None if none, and the
    #: plant it names ("of plant 2"; None: none)
    asked: str | None = None
    asked_plant: int | None = None
    names: list = field(init=False)
    plants: list = field(init=False)  # the plant numbers the prompt has ([1] for one plant)

    def __post_init__(self):
        self.names = sorted(self.levels)
        self.plants = _plant_numbers(self.levels)

    @classmethod
    def from_prompt(cls, prompt: str) -> Grammar | None:
        """Read the names a prompt defines (its evidence and reads); None if it has none."""
        levels: dict = {}
        values: dict = {}
        for m in _FIELD_LINE.finditer(prompt):
            levels[m.group(1)] = m.group(2)
            v = _VALUE.search(m.group(0))
            if v:
                values[m.group(1)] = float(v.group(1).replace(",", ""))
        reads: dict = {}
        for m in _READ_LINE.finditer(prompt):
            levels[m.group(1)] = None
            entries = [_ENTRY.match(e) for e in m.group(2).split(", then ")]
            reads[m.group(1)] = [(e.group(1), e.group(2)) for e in entries if e]
        if not levels:
            return None
        q = _QUESTION.search(prompt)
        question = q.group(1).strip() if q else ""
        test = None
        if re.search(r"\d", question):
            levels["threshold"] = None
            t = _threshold(question, prompt)
            if t is not None:
                values["threshold"] = float(t["value"])
                test = (t["field"], t["op"])
        from .questions import plant_named

        n_plants = len(_plant_numbers(levels))
        kind, asked = _question_kind(question, n_plants)
        plant = plant_named(question, n_plants)
        return cls(levels, values, reads, _key_read(reads, question), kind, test, asked, plant)

    # ------------------------------------------------------------------ validity
    def valid(self, text: str) -> bool:
        """Is ``text`` (the answer so far) a valid start: its opening the key read's
        citation, every reference in its last ``[[...]]`` a prompt name (or the start of
        one), the level written after it (or its start) the evidence's level, a stated
        comparison or read rank true, and its ``Answer:`` line one of the answer forms?"""
        opening = self.opening()
        if opening and not (opening.startswith(text) or text.startswith(opening)):
            return False
        line = self._answer_line(text)
        if line is not None:
            tail, forms = line
            if forms is not None:
                if not any((" " + a).startswith(tail) for a in forms):
                    return False
            elif "\n" in tail.lstrip():  # the Answer line is the answer's last
                return False
        return (
            self._evidence_valid(text)
            and self._ref_valid(text)
            and self._comparison_valid(text)
            and self._rank_valid(text)
            and not _number_outside(text)
            and self._plants_valid(text)
        )

    def _plants_valid(self, text: str) -> bool:
        """Does every "plant k" of ``text`` name a plant of the prompt (a number still
        being written at the end: the start of one)?"""
        plants = self.plants
        for m in _PLANT_NAME.finditer(text):
            k = m.group(1)
            if m.end() == len(text):
                if not any(str(p).startswith(k) for p in plants):
                    return False
            elif int(k) not in plants:
                return False
        return True

    def _evidence_line(self, text: str):
        """Split the Evidence line written so far: (its finished parts, the part being
        written or None once the line has ended, the text before that part); None when
        ``text`` is not inside an answer's opening Evidence line."""
        if not text.startswith(EVIDENCE_MARKER):
            return None
        line, ended = text[len(EVIDENCE_MARKER) :], False
        if "\n" in line:
            line, ended = line[: line.index("\n")], True
        *done, last = line.split(", ")
        if ended:
            return [*done, last.removesuffix(".")], None, ""
        if last.endswith((",", ".")):  # half the separator, or the line's end before its newline
            return [*done, last[:-1]], "", last[-1]
        return done, last, ""

    def _ways(self, done: list, part: str) -> list:
        """The whole parts that ``part`` (the start of the next one) may become after the
        finished parts ``done``: a field not cited yet, after its label (a plant's field
        with "of plant k"), or ``plant k [[plant_k.f]]`` right after a part that cited f
        (``corpus.labels.forms``)."""
        cited, prev = set(), None
        for p in done:
            names = ANY_REF.findall(p)
            cited.update(names)
            prev = base_name(names[0])[1] if len(names) == 1 else None
        part = part.removeprefix("and ")
        ways = []
        for n in self.names:
            if n in cited:
                continue
            after = prev if prev == base_name(n)[1] else None
            ways += [f for f in forms(n, self.levels[n], after=after, plain=False) if f.startswith(part)]
        return ways

    def _evidence_valid(self, text: str) -> bool:
        """Does the answer open with "Evidence: " and its Evidence line so far consist of
        citations after their own labels (``corpus.labels``), each field once, separated
        by ", "?"""
        if not text.startswith(EVIDENCE_MARKER):
            return EVIDENCE_MARKER.startswith(text)
        done, last, _ = self._evidence_line(text)
        for k, p in enumerate(done):
            if p.removeprefix("and ") not in self._ways(done[:k], p):
                return False
        return last is None or "and ".startswith(last) or bool(self._ways(done, last))

    def _evidence_rest(self, text: str) -> str | None:
        """The rest of the Evidence line's part being written, when only one part fits."""
        split = self._evidence_line(text)
        if split is None or not split[1] or split[2]:
            return None
        done, part, _ = split
        ways = self._ways(done, part)
        part = part.removeprefix("and ")
        return ways[0][len(part) :] if len(ways) == 1 and ways[0] != part else None

    def nearest_part(self, text: str, wanted: str) -> str | None:
        """The citation an Evidence line goes on with when the model's words fit none: of
        the parts that continue it (fields not cited yet), the first whose label has the
        word the model wanted to write (``radius`` -> ``mean root radius [[mean_radius]]``),
        else the first of them; None outside the Evidence line or when nothing continues."""
        split = self._evidence_line(text)
        if split is None or split[1] is None or split[2] == ".":
            return None
        done, part, half = split
        lead = " " if half == "," else ""
        ways = [w for w in self._ways(done, part) if w != part.removeprefix("and ")]
        if not ways:
            return None
        part = part.removeprefix("and ")
        word = (part + wanted).split(" ")[-1].strip().lower() if wanted.strip() else ""
        near = [w for w in ways if word and re.search(rf"\b{re.escape(word)}", w.split(" [[")[0])]
        return lead + (near or ways)[0][len(part) :]

    def _names_after(self, before: str) -> list:
        """The names a reference may take after ``before``: those of the field whose label
        ``before`` ends with (``the root count [[`` -> root_count), else every name."""
        said = named_before(before)
        named = [n for n in self.names if base_name(n)[1] == said] if said else []
        return named or self.names

    def _ref_valid(self, text: str) -> bool:
        i = text.rfind("[[")
        if i < 0:
            return True
        rest = text[i + 2 :]
        j = rest.find("]]")
        if j < 0:  # inside a reference
            return any((n + "]]").startswith(rest) for n in self._names_after(text[:i]))
        name = rest[:j]
        if name not in self.levels or name not in self._names_after(text[:i]):
            return False
        level = self.levels[name]
        m = _LEVEL_TAIL.match(rest[j + 2 :])
        if level is None or not m:
            return True
        word, closed = m.group(1), m.group(2)
        if closed:
            return word == level
        return level.startswith(word)

    def _comparison_valid(self, text: str) -> bool:
        m = _COMPARISON.search(text)
        if not m or m.group(1) not in self.values:
            return True
        a, op, partial, closed = m.group(1), m.group(2), m.group(3), m.group(4)
        sides = self._right_sides(a)
        if not sides:
            return True  # nothing to check it against
        if closed:
            if partial not in sides:
                return True  # compared with something else: not this rule's to judge
            sides = [partial]
        elif partial is not None:
            sides = [b for b in sides if (b + "]]").startswith(partial)]
        return any(_holds(self.values[a], op, self.values[b]) for b in sides)

    def _right_sides(self, a: str) -> list:
        """What ``[[a]] > ...`` may compare ``a`` with: the same field of the other plants
        and the question's threshold."""
        field_name = a.split(".")[-1]
        sides = [n for n in self.values if n != a and n != "threshold" and n.split(".")[-1] == field_name]
        if "threshold" in self.values and a != "threshold":
            sides.append("threshold")
        return sides

    def _rank_valid(self, text: str) -> bool:
        if _RANKS_GLUED.search(text):
            return False
        m = _RANKS.search(text)
        if not m:
            return True
        said = self.rank_words(_READ_OF_LABEL[m.group(1)])
        if said is None:
            return True
        written = m.group(2)
        return said.startswith(written) or written.startswith(said)

    # ------------------------------------------------------------------ facts
    def rank_words(self, read: str) -> str | None:
        """How a reasoning says what ``read`` ranks first: "(A) Daucus carota first"."""
        entries = self.reads.get(read)
        if not entries:
            return None
        letter, label = entries[0]
        return (f"({letter}) " if letter else "") + label + " first"

    def opening(self) -> str | None:
        """The start every answer has, as every corpus answer has it: the key read cited
        first (the value read comes after the field), then the field the question names,
        where the prompt has it ("Is this root system deep?": ``Evidence: threshold read
        [[threshold_read]], maximum depth [[max_depth]] (low)``); None: neither."""
        read = self.key_read
        head = f"{READ_LABELS[read]} [[{read}]]" if read in READ_LABELS and read != "value_read" else None
        field = self._asked_part()
        if head is None and field is None:
            return None
        return EVIDENCE_MARKER + ", ".join(p for p in (head, field) if p)

    def _asked_part(self) -> str | None:
        """The Evidence part that cites the field the question names (of the plant it names,
        else of plant 1 in a several-plant prompt); None when the prompt has no such field."""
        if not self.asked:
            return None
        name = self.asked if len(self.plants) == 1 and self.asked in self.values else None
        if name is None and len(self.plants) > 1:
            k = self.asked_plant or self.plants[0]
            name = f"plant_{k}.{self.asked}" if f"plant_{k}.{self.asked}" in self.values else None
        ways = forms(name, self.levels.get(name), plain=False) if name else []
        return ways[0] if ways else None

    def answers(self, before: str = "") -> list | None:
        """The answer forms the ``Answer:`` line may take after the text ``before`` (None:
        any); only the key read's likeliest form when ``before`` cites the key read and
        gives no reason to differ."""
        key = self.key_read
        if key is None:
            return self._kind_forms()
        entries = self.reads.get(key) or []
        top: str | None
        if key == "value_read":
            forms = [f"[[{n}]]" for n in self.values if n != "threshold"] + ["[[value_read]]"]
            top = "[[value_read]]"
        elif entries and entries[0][0]:
            forms = sorted({e[0] for e in entries})
            top = entries[0][0]
        elif key == "threshold_read":
            forms, top = ["True", "False"], entries[0][1] if entries else None
        elif entries:
            forms, top = [e[1] for e in entries], entries[0][1]
        else:
            return None
        if f"[[{key}]]" in before and top in forms and not _EXCUSE.search(before):
            return [top]
        return forms

    def _kind_forms(self) -> list | None:
        """The answer forms of a question without a key read: what the verifier reads as
        a conclusion of the question's kind (``verify.read_conclusion``): a field
        reference for a value, True or False for a judgment, ``plant k`` for a
        comparison, a condition for an inference; None for a choice without options."""
        if self.kind == "value":
            fields = [n for n in self.values if n != "threshold"]
            named = [n for n in fields if self.asked and base_name(n)[1] == self.asked]
            return [f"[[{n}]]" for n in named or fields] or None  # the field the question names
        if self.kind == "judgment":
            name, op = self.test or (None, None)
            if name in self.values and "threshold" in self.values:  # the evidence decides it
                return [str(_holds(self.values[name], op, self.values["threshold"]))]
            return ["True", "False"]
        if self.kind == "compare":
            return [f"plant {k}" for k in self.plants] if len(self.plants) > 1 else None
        if self.kind == "inference":
            return list(CONDITION_NAMES.values())
        return None

    def nearest_answer(self, text: str) -> str | None:
        """Where the ``Answer:`` line has begun and still fits several forms: the rest of
        the form the answer mentioned last before it (else the first form); None
        outside that line."""
        line = self._answer_line(text)
        if line is None or not line[1]:
            return None
        tail, forms = line
        ways = [a for a in forms if (" " + a).startswith(tail)]
        if not ways:
            return None
        k = text.find(ANSWER_MARKER)
        best = max(ways, key=lambda a: (text.rfind(a, 0, k), -ways.index(a)))
        return (" " + best)[len(tail) :] or None

    def _answer_line(self, text: str) -> tuple | None:
        """(what the ``Answer:`` line holds so far, its answer forms or None for any); None
        before that line."""
        k = text.find(ANSWER_MARKER)
        return None if k < 0 else (text[k + len(ANSWER_MARKER) :], self.answers(text[:k]))

    def can_end(self, text: str) -> bool:
        """May the answer end after ``text``? Only after its ``Answer:`` line has begun
        (a whole answer form, where the question has them), and never inside a reference."""
        if text.rfind("[[") > text.rfind("]]"):
            return False
        line = self._answer_line(text)
        if line is None or not line[0].strip():
            return False  # every answer ends with its conclusion: the decoder writes "Answer:"
        tail, forms = line
        return forms is None or tail.strip() in forms

    def forced(self, text: str) -> str | None:
        """The text that must follow ``text`` when there is exactly one way on (the rest
        of the opening, of an unambiguous name, of a level, of what a read ranks first,
        of the one answer form), else None; ``END`` when only the end of answer may follow."""
        opening = self.opening()
        if opening and opening.startswith(text) and opening != text:
            return opening[len(text) :]
        line = self._answer_line(text)
        if line is not None and line[1] is not None:
            tail, forms = line
            ways = [" " + a for a in forms if (" " + a).startswith(tail)]
            if tail.strip() in forms and not any(w != tail for w in ways):
                return END
            if len(ways) == 1:
                return ways[0][len(tail) :]
            return None
        m = _RANKS_END.search(text)
        if m:
            said = self.rank_words(_READ_OF_LABEL[m.group(1)])
            return " " + said if said else None
        m = _RANKS.search(text)
        if m:
            said = self.rank_words(_READ_OF_LABEL[m.group(1)])
            if said and said.startswith(m.group(2)) and said != m.group(2):
                return said[len(m.group(2)) :]
        if not text.startswith(EVIDENCE_MARKER) and EVIDENCE_MARKER.startswith(text):
            return EVIDENCE_MARKER[len(text) :]
        rest_of_part = self._evidence_rest(text)
        if rest_of_part:
            return rest_of_part
        i = text.rfind("[[")
        if i < 0:
            return None
        rest = text[i + 2 :]
        j = rest.find("]]")
        if j < 0:
            ends = [n + "]]" for n in self._names_after(text[:i]) if (n + "]]").startswith(rest)]
            return ends[0][len(rest) :] if len(ends) == 1 else None
        level = self.levels.get(rest[:j])
        m = _LEVEL_TAIL.match(rest[j + 2 :])
        if level is None or not m or m.group(2) or not level.startswith(m.group(1)):
            return None
        return level[len(m.group(1)) :] + ")"


#: ``Grammar.forced``'s answer when only the end of the answer may follow
END = "\x00end"


def _number_outside(text: str) -> bool:
    """Does ``text`` write a digit outside its references and plant names (the verifier's
    ``number_outside_reference``; an unfinished reference at the end counts as one)?"""
    open_ref = text.rfind("[[")
    if open_ref > text.rfind("]]"):
        text = text[:open_ref]
    text = ANY_REF.sub(" ", text)
    return bool(re.search(r"\d", re.sub(r"(?i)\bplants?\s+\d+\b", " ", text)))


def _holds(a: float, op: str, b: float) -> bool:
    return {">": a > b, "<": a < b, ">=": a >= b, "<=": a <= b, "=": a == b}[op]


def _threshold(question: str, prompt: str) -> dict | None:
    """The question's threshold in the prompt's units (``questions.parse_threshold``)."""
    from .questions import parse_threshold

    unit = _LENGTH_UNIT.search(prompt)
    return parse_threshold(question, unit.group(1) if unit else "cm")


def _plant_numbers(levels: dict) -> list:
    """The plant numbers of a prompt's names (``plant_2.depth``); [1] for one plant."""
    return sorted({int(k) for k in _PLANT_PREFIX.findall(" ".join(levels))}) or [1]


def _question_kind(question: str, n_plants: int) -> tuple:
    """(the corpus kind of the question as ``Analyst.item`` reads it, the field it names);
    (None, None) without a question."""
    if not question:
        return None, None
    from .questions import corpus_kind, read_question

    q = read_question(question, n_plants)
    return corpus_kind(q["kind"], question), q["field"]


def _key_read(reads: dict, question: str) -> str | None:
    """The read that answers the question: the one with the options' letters, else the
    threshold, comparison or value read, else the read of the question's topic."""
    for name, entries in reads.items():
        if entries and entries[0][0]:
            return name
    for name in ("threshold_read", "class_read", "compare_read", "value_read"):
        if name in reads:
            return name
    if not question:
        return None
    from .questions import question_topic

    name = _TOPIC_READ.get(question_topic(question) or "")
    return name if name in reads else None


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

    def __init__(self, grammar: Grammar, tokenizer, budget: int | None = None):
        self.grammar = grammar
        self.tokenizer = tokenizer
        self.pieces = token_pieces(tokenizer)
        self.eos = tokenizer.eos_token_id
        self.budget = budget  # the answer's token budget (None: unbounded)
        self.concluding = False  # a loop was found: ``Answer:`` is being written

    def pick(self, text: str, ids: list, ranked) -> int | None:
        """Return the token to write after ``text`` (the answer so far, from tokens
        ``ids``), trying ``ranked`` (token ids, likeliest first) in order; None: the
        step is free (take the model's choice)."""
        ranked = [int(t) for t in ranked]
        if not self.concluding and ANSWER_MARKER not in text:
            wants_end = bool(ranked) and ranked[0] == self.eos and not self.grammar.can_end(text)
            running_out = self.budget is not None and len(ids) >= self.budget - ANSWER_RESERVE
            if wants_end or has_loop(ids) or running_out:
                self.concluding = True
        if self.concluding and text.rfind("[[") <= text.rfind("]]"):  # not inside a reference
            tail = "\n" + ANSWER_MARKER
            done = next((k for k in range(len(tail), 0, -1) if text.endswith(tail[:k])), 0)
            if done == len(tail) or ANSWER_MARKER in text:
                self.concluding = False
            else:
                return self._first(tail[done:])
        if ranked and "\n" in self.pieces.pieces[ranked[0]] and self.grammar.can_end(text):
            return self.eos  # the model ends its Answer line: the answer ends there
        for k, t in enumerate(ranked):
            if self.allows(text, t):
                return None if k == 0 else t
        rest = self.grammar.forced(text)
        if rest == END:
            return self.eos
        if not rest and ranked:  # an Evidence line citing what it may not: its nearest part
            rest = self.grammar.nearest_part(text, self.pieces.pieces[ranked[0]])
        if not rest:  # an Answer line that no likely token goes on with: its nearest form
            rest = self.grammar.nearest_answer(text)
        return self._first(rest) if rest else None

    def _first(self, text: str) -> int | None:
        """The token that writes the longest start of ``text`` (None: no token does)."""
        ids = self.pieces.starting(text)
        return ids[0] if ids else None

    def allows(self, text: str, token: int) -> bool:
        """May ``token`` follow ``text``?"""
        if token == self.eos:
            return self.grammar.can_end(text)
        return self.grammar.valid(text + self.pieces.pieces[token])
