"""Prompt formats: how a model sees a corpus prompt.

Every path that prompts a model (training, ``rootscope chat``, ``rootscope evaluate
vqa``) builds the *corpus* prompt of ``corpus.build.prompt_text``: ``[Evidence]``,
``[Observation]``, ``[Question]``. A model directory's ``rootscope.json`` names the
format the model was trained on (``prompt_format``); ``format_prompt`` turns the corpus
prompt into it, so the rest of rootscope never needs to know.

``corpus`` (the default for any model rootscope did not train)
    the corpus prompt as written; what OpenAI fine-tuning and a user's own model get.

``compact`` (rootscope's default analyst)
    the same evidence in about half the tokens, for a model trained from scratch in
    minutes, whose training time is spent in proportion to the prompt's length:

    - the question (with its options) comes first, so every evidence line is read
      knowing what is asked (a causal model's later tokens see the earlier ones only);
    - each trait is one line, ``name value level`` (``root_count 25 very low``): no
      units (they never change within a corpus, and answers carry numbers only through
      references, which rootscope renders with the unit), no section headers;
    - the reference a plant's levels come from is shortened to its name;
    - the ``[Observation]`` block is left out: it words the evidence's shape fields,
      which the lines already hold.

    No number, level, species or option is dropped: every ``[[field]]`` an answer can
    cite has its line. The ``[Reads]`` block is left out too: the compact model was
    trained before reads existed.

``chat`` (rootscope's default analyst: a pretrained instruct model)
    the model's own chat template (ChatML: ``<|im_start|>role ... <|im_end|>``): a short
    system message that states the answer format, then one user message with the
    compact evidence lines, the ``[Reads]`` lines and, last, the question with its
    options; the answer is the assistant's message. The question comes last, as
    instruct models are trained to read it, and so that the evidence of a chat session
    is a prefix that does not change between its questions.
"""

from __future__ import annotations

import re

from ..errors import RootscopeError

FORMATS = ("corpus", "compact", "chat")
#: what a model sees after the prompt (``corpus.export.hf_record``)
ANSWER_SUFFIX = "\n\n[Answer]\n"
#: the chat format's system message
SYSTEM = (
    "You are rootscope's root-phenotyping analyst. Answer from the evidence in three lines: "
    "Evidence: the fields you use, cited as [[name]] with their level; Reasoning; Answer. Never write "
    "a number: cite its field. The reads are calibrated probabilities; cite them as [[name]] too."
)
#: where the chat format's answer starts (the assistant's turn), and how it ends
CHAT_ANSWER = "<|im_start|>assistant\n"
CHAT_END = "<|im_end|>"

_HEADS = ("[Evidence]\n", "[Reads]\n", "[Observation]\n", "[Question]\n")
_PLANT_RE = re.compile(r"^Plant( \d+)?\. Species: (.*?)\.(?: Levels against (.*?)\.)?$")
_LINE_RE = re.compile(r"^- (\S+) = (.*?)(?: \((very low|low|typical|high|very high)\))?$")
_SECTION_RE = re.compile(r"^(Traits|Roots per order|Shape):$")


def sections(prompt: str) -> dict:
    """Split a corpus prompt into its ``evidence``, ``observation`` and ``question`` text
    (each may be missing: a ``no_evidence`` prompt has no evidence)."""
    text = prompt.removesuffix(ANSWER_SUFFIX)
    marks = sorted((text.find(h), h) for h in _HEADS if text.find(h) >= 0)
    if not marks or marks[-1][1] != "[Question]\n":
        raise RootscopeError("not a corpus prompt: no [Question] block at its end")
    out = {}
    for n, (at, head) in enumerate(marks):
        end = marks[n + 1][0] if n + 1 < len(marks) else len(text)
        out[head.strip("[]\n").lower()] = text[at + len(head) : end].strip("\n")
    return out


def _reference_name(label: str) -> str:
    """'all reference plants (350 train plants ...)' -> 'all plants'; 'Zea mays (40 ...)' -> 'Zea mays'."""
    name = label.split(" (")[0]
    return "all plants" if name.startswith("all reference plants") else name


def compact_evidence(evidence: str) -> str:
    """Return the compact lines of a corpus ``[Evidence]`` block."""
    lines = []
    for raw in evidence.splitlines():
        line = raw.strip()
        if not line or _SECTION_RE.match(line):
            continue
        m = _PLANT_RE.match(line)
        if m:
            k, species, ref = m.groups()
            head = f"Plant{k or ''}: species {species}"
            lines.append(head + (f", levels against {_reference_name(ref)}" if ref else ""))
            continue
        m = _LINE_RE.match(line)
        if not m:
            raise RootscopeError(f"not an evidence line of a corpus prompt: {line!r}")
        name, value, level = m.groups()
        number = value.split(" ")[0]
        lines.append(f"{name} {number}" + (f" {level}" if level else ""))
    return "\n".join(lines)


def to_compact(prompt: str) -> str:
    """Return the ``compact`` form of a corpus prompt (without the answer suffix)."""
    s = sections(prompt)
    text = "[Question]\n" + s["question"]
    if "evidence" in s:
        text += "\n\n[Evidence]\n" + compact_evidence(s["evidence"])
    else:  # the no_evidence ablation: the observation is all it has of the plant
        text += "\n\n[Observation]\n" + s.get("observation", "")
    return text


def to_chat(prompt: str) -> str:
    """Return the ``chat`` form of a corpus prompt, up to and including the assistant's turn."""
    s = sections(prompt)
    parts = []
    if "evidence" in s:
        parts.append(compact_evidence(s["evidence"]))
    else:  # the no_evidence ablation: the observation is all it has of the plant
        parts.append("Observation: " + s.get("observation", ""))
    if s.get("reads"):
        parts.append("Reads:\n" + s["reads"])
    parts.append("Question: " + s["question"])
    user = "\n\n".join(parts)
    return f"<|im_start|>system\n{SYSTEM}{CHAT_END}\n<|im_start|>user\n{user}{CHAT_END}\n" + CHAT_ANSWER


def check_format(fmt: str) -> str:
    if fmt not in FORMATS:
        raise RootscopeError(f"unknown prompt format {fmt!r} (one of {', '.join(FORMATS)})")
    return fmt


def format_prompt(prompt: str, fmt: str = "corpus", suffix: str = ANSWER_SUFFIX) -> str:
    """Return what a model trained on ``fmt`` sees for a corpus prompt: the prompt in its
    format, then the answer suffix. A prompt that already ends in the suffix keeps one."""
    check_format(fmt)
    body = prompt.removesuffix(suffix)
    if fmt == "chat":  # the chat template ends in the assistant's turn: no suffix
        return to_chat(body.removesuffix(ANSWER_SUFFIX))
    if fmt == "compact":
        body = to_compact(body)
    return body + suffix
