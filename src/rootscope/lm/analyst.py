"""The analyst session: plants, a backend and a reference population (``Analyst``).

An ``Analyst`` session holds plants and answers questions about them the way the
Evidence-First corpus asks them:

- ``add(path)`` loads plants with ``plants.read_plants`` (a scan, an RSML file, a
  ``NAME.traits.json`` or a traits CSV).
- ``item(question)`` builds a corpus-style item of every loaded plant, with no label:
  the kind is guessed from the question (``questions.guess_kind``, kept as
  ``question_kind``; ``kind`` is the corpus kind the model and the verifier read,
  ``questions.corpus_kind``: a ``level`` question is a judgment or a value), options are
  read from it (``A) ... B) ...``) and a judgment's threshold too (``questions.parse_threshold``).
- ``ask(question)`` builds the prompt with ``corpus.build.prompt_text``, streams the
  model's answer with every ``[[...]]`` reference rendered to its value and unit as soon
  as it closes (``StreamRenderer``), and checks it with ``corpus.verify.verify``. An
  answer that fails is generated once more (temperature 0.7); when that fails too it
  comes back (a ``Reply``) with a ``warning`` naming the reasons.

Levels are against a reference population: the one given, else the ``reference.json``
of the backend's model directory (the corpus' train plants), else none, and the
evidence then shows values without levels. The species of a user's plant is not known,
so levels are against the reference's global population. A session's plants share one
length unit; when the reference records its own (``reference.json`` ``units``), a plant
measured in another unit (a scan in mm against a corpus in cm) is converted to it
(``corpus.fields.in_units``), so that its levels are right and the model reads numbers
of the size it was trained on.

``rootscope.lm.chat.run_chat`` is the terminal loop around a session.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..corpus.build import prompt_text
from ..corpus.evidence import Reference, ReferenceSet, evidence_block
from ..corpus.fields import FIELD_BY_NAME, FIELD_NAMES, in_units, length_unit
from ..corpus.reads import CONDITION_NAMES, LENGTH_FEATURES, SYSTEM_NAMES, ReadModel, item_reads, plant_features
from ..corpus.render import format_value, render
from ..corpus.verify import verify
from ..errors import RootscopeError
from ..units import Units
from .backend import Backend
from .default import default_model_dir, load_backend
from .plants import ChatPlant, read_plants
from .questions import TOPIC_CLASSES, asked_class, class_test, corpus_kind, parse_threshold, plant_named, read_question

#: the model's answer budget (the longest corpus answers, four-plant compares, fit well)
MAX_NEW_TOKENS = 384
#: the temperature of the one regeneration after a failed check
RETRY_TEMPERATURE = 0.7
#: the reference label of a session without a reference population
NO_REFERENCE = "no reference population"
NO_PLANTS_HINT = "No plants loaded yet: /add FILE (a scan, an RSML file, a NAME.traits.json or a traits CSV) first."


@dataclass
class Reply:
    """An answer: ``raw`` as generated, ``text`` rendered, the verifier's ``reasons``."""

    raw: str
    text: str
    reasons: list = field(default_factory=list)  # empty: the answer passed the check
    retried: bool = False
    warning: str | None = None


def _prompt(item: dict) -> str:
    """The corpus prompt of an item; a field without a level shows its value alone."""
    return re.sub(r"^(- \S+ = .*) \(None\)$", r"\1", prompt_text(item), flags=re.MULTILINE)


# --------------------------------------------------------------------------- streaming

#: the end of a text that may still become a reference: "[", "[[", "[[plant_1.wid", "[[width]"
_OPEN_TAIL = re.compile(r"\[(?:\[[a-z0-9_.]*\]?)?$")


class StreamRenderer:
    """Renders streamed text, holding back a reference until it closes.

    ``feed(piece)`` returns the text that can be shown now, with every complete reference
    replaced by its value and unit (``corpus.render.render``); ``flush()`` the rest at the
    end. The pieces joined equal ``render`` of the whole text.
    """

    def __init__(self, item: dict):
        self.item = item
        self.pending = ""
        self.text = ""

    def feed(self, piece: str) -> str:
        self.text += piece
        self.pending += piece
        m = _OPEN_TAIL.search(self.pending)
        cut = m.start() if m else len(self.pending)
        ready, self.pending = self.pending[:cut], self.pending[cut:]
        return render(ready, self.item)

    def flush(self) -> str:
        """Return the rest, and the option's name after a bare option letter at the end."""
        rest, self.pending = self.pending, ""
        return render(rest, self.item) + option_name(self.text, self.item)


_LETTER_END = re.compile(r"(?im)^\s*answer\s*:\s*\(?([A-E])\)?\s*$")


_FIELD_END = re.compile(r"(?im)^\s*answer\s*:\s*\[\[(?:plant_(\d+)\.)?([a-z][a-z0-9_]*)\]\]\s*$")


def option_name(raw: str, item: dict) -> str:
    """Return what a bare conclusion names, for the reader: " (<option>)" after an option
    letter of the item, " (<field's label>)" after a lone field of a question that names
    none ("What makes this root system different?" -> "Answer: 1 (first-order roots)");
    else ""."""
    last = raw.rstrip().splitlines()[-1] if raw.strip() else ""
    m = _LETTER_END.search(last)
    opts = item.get("options") or []
    if m and "ABCDE".index(m.group(1).upper()) < len(opts):
        return f" ({opts['ABCDE'.index(m.group(1).upper())]})"
    f = _FIELD_END.search(last)
    if f is None or item.get("value_of") or item.get("kind") != "value" or f.group(2) not in FIELD_BY_NAME:
        return ""
    of = f" of plant {f.group(1)}" if f.group(1) and len(item["plants"]) > 1 else ""
    return f" ({FIELD_BY_NAME[f.group(2)].label}{of})"


# --------------------------------------------------------------------------- the session


def _load_reference(path) -> ReferenceSet:
    try:
        return ReferenceSet.from_dict(json.loads(Path(path).read_text(encoding="utf-8")))
    except OSError as e:
        raise RootscopeError(f"cannot read the reference population ({e.strerror or e})", path) from None
    except (ValueError, KeyError, TypeError) as e:
        raise RootscopeError(f"not a reference.json of a corpus ({type(e).__name__}: {e})", path) from None


def _unique(name: str, taken: set) -> str:
    out, k = name, 2
    while out in taken:
        out, k = f"{name}_{k}", k + 1
    return out


#: the read a question about each topic is answered from
#: words that say a level question asks for "more than typical" (else "less than typical")
_LOW_WORDS = re.compile(r"\b(shallow|short|narrow|small|few|low|thin|fine|sparse|straight|light|little)\b", re.I)


def level_polarity(question: str) -> str:
    """Return "<" for a level question about a low value ("Are the roots thin?"), else ">"."""
    return "<" if _LOW_WORDS.search(question) else ">"


def _state_threshold(item: dict) -> None:
    """A level question without a threshold read ("Is the branching concentrated near the
    surface?") is judged against the reference median: say so in the question, in the
    corpus's words, so that the model and the decoder see the number the verifier checks
    (``[[threshold]]``), and keep the threshold as it is written."""
    t = item["threshold"]
    words = "above" if t["op"] == ">" else "below"
    stated = format_value(t["field"], t["value"], item["units"])
    label = FIELD_BY_NAME[t["field"]].label
    question = f"{item['question']} Is the measured {label} {words} {stated}, the reference median?"
    parsed = parse_threshold(question, item["units"])
    if parsed is not None and parsed["field"] == t["field"] and parsed["op"] == t["op"]:
        item["question"], item["threshold"] = question, {**t, "value": float(parsed["value"])}


def _read_options(model: ReadModel, entry: dict, what: str, k: int = 4) -> tuple:
    """Return (options, (what, keys)): the read's likeliest classes of a plant, as options."""
    z = model.standardise({n: (float("nan") if v is None else v) for n, v in entry["read_features"].items()})
    probs = model.class_probabilities(z, what)
    keys = [c for c in sorted(probs, key=lambda c: -probs[c]) if c is not None][:k]
    return [model_label(model, what, c) for c in keys], (what, keys)


def model_label(model: ReadModel, what: str, key) -> str:
    if what == "species":
        return model.species_labels.get(key, str(key))
    return {"system": SYSTEM_NAMES, "condition": CONDITION_NAMES}[what].get(key, str(key))


def _converted(plant: ChatPlant, to: str) -> ChatPlant:
    """Return the plant with its values (and read features) in length unit ``to``."""
    if length_unit(plant.units) == length_unit(to) or not (length_unit(plant.units).known and length_unit(to).known):
        return plant
    factor = Units.parse(length_unit(plant.units)).factor(length_unit(to))
    extra = plant.read_extra
    if extra:
        extra = {k: v * factor if k in LENGTH_FEATURES and v is not None else v for k, v in extra.items()}
    return ChatPlant(
        plant.name,
        plant.source,
        str(length_unit(to)),
        in_units(plant.values, plant.units, to),
        plant.observation,
        extra,
        converted_from=str(plant.units),
    )


class Analyst:
    """A chat session: loaded plants, a backend and a reference population (see the module).

    ``backend`` None loads the default one (``load_backend()``) on the first question.
    ``reference`` is a ReferenceSet, a path to a reference.json, or None for the model
    directory's reference.json when there is one. ``units`` ("mm", "cm", "m") sets the
    length unit of scans and RSML files over what they say (``rootscope skeleton --units``).
    """

    def __init__(
        self,
        backend: Backend | None = None,
        reference: ReferenceSet | str | Path | None = None,
        units: str | None = None,
    ):
        self.backend = backend
        self.units = units
        self._plants: list = []
        self._reference = _load_reference(reference) if isinstance(reference, (str, Path)) else reference
        self._reference_resolved = reference is not None
        self._reads: ReadModel | None = None
        self._reads_resolved = False

    # ---- plants

    @property
    def plants(self) -> list:
        """The loaded plants (ChatPlant, with ``name``), in the order they were added."""
        return list(self._plants)

    def add(self, path, name: str | None = None) -> list:
        """Load the plants of a file; return their names. A bad file changes nothing.

        ``name`` names the file's plant (``name_2``... for a file of several). A session's
        plants share one length unit: a plant in another known unit is converted to the
        first plant's (a scan in mm beside a traits file in cm); a plant whose unit is
        unknown cannot be, and is refused beside plants in a known unit (and vice versa).
        """
        new = read_plants(path, self.units)
        if name:
            for k, p in enumerate(new):
                p.name = name if len(new) == 1 else f"{name}_{k + 1}"
        target = self._plants[0].units if self._plants else new[0].units if new else None
        if target is not None:
            unknown = [p for p in self._plants + new if not length_unit(p.units).known]
            if unknown and len(unknown) < len(self._plants) + len(new):
                raise RootscopeError(
                    f"the length unit of {', '.join(p.name for p in unknown[:3])} is unknown and the other plants' "
                    "is not: they cannot be compared (give the unit: rootscope chat --units, or "
                    "rootscope skeleton --units)",
                    path,
                )
            new = [_converted(p, target) for p in new]
        taken = {p.name for p in self._plants}
        for p in new:
            p.name = _unique(p.name, taken)
            taken.add(p.name)
        self._plants += new
        return [p.name for p in new]

    def remove(self, name: str) -> None:
        """Drop the plant called ``name``."""
        for i, p in enumerate(self._plants):
            if p.name == name:
                del self._plants[i]
                return
        loaded = ", ".join(p.name for p in self._plants) or "none"
        raise RootscopeError(f"no plant named {name!r} (loaded: {loaded})")

    # ---- model and reference

    def _model_dir(self) -> Path | None:
        if self.backend is not None:
            d = getattr(self.backend, "model_dir", None)
            return Path(d) if d is not None else None
        try:
            return default_model_dir()
        except RootscopeError:
            return None

    @property
    def model_name(self) -> str:
        """The model's name: its directory's, else the backend's."""
        d = self._model_dir()
        if d is not None:
            return d.name
        if self.backend is None:
            return "the default analyst (not installed)"
        return str(getattr(self.backend, "model", None) or self.backend.name)

    def reference(self) -> ReferenceSet | None:
        """The reference population levels are against (None: no levels)."""
        if not self._reference_resolved:
            d = self._model_dir()
            path = d / "reference.json" if d is not None else None
            self._reference = _load_reference(path) if path is not None and path.is_file() else None
            self._reference_resolved = True
        return self._reference

    def _backend(self) -> Backend:
        if self.backend is None:
            try:
                self.backend = load_backend()
            except ImportError as e:
                raise RootscopeError(f"the analyst needs the [lm] extra: pip install 'rootscope[lm]' ({e})") from None
        return self.backend

    # ---- items

    def read_model(self) -> ReadModel | None:
        """The calibrated reads of the model's corpus (``reads.json`` beside it; None: no reads)."""
        if not self._reads_resolved:
            d = self._model_dir()
            path = d / "reads.json" if d is not None else None
            if path is not None and path.is_file():
                try:
                    self._reads = ReadModel.from_dict(json.loads(path.read_text(encoding="utf-8")))
                except (OSError, ValueError, KeyError, TypeError) as e:
                    raise RootscopeError(f"not a reads.json of a corpus ({type(e).__name__}: {e})", path) from None
            self._reads_resolved = True
        return self._reads

    def _entry(self, plant: ChatPlant, index: int, ref: Reference | None, units: str) -> dict:
        values = in_units(plant.values, plant.units, units)
        if ref is None:
            fields = {f: {"value": values.get(f), "level": None} for f in FIELD_NAMES}
        else:
            fields = evidence_block(values, ref)
        factor = Units.parse(length_unit(plant.units)).factor(length_unit(units))
        extra = {k: v * factor if k in LENGTH_FEATURES else v for k, v in (plant.read_extra or {}).items()}
        features = plant_features(values, extra)
        return {
            "index": index,
            "plant_id": plant.name,
            "species": None,
            "species_label": None,
            "reference": ref.name if ref else None,
            "reference_label": ref.label if ref else NO_REFERENCE,
            "fields": fields,
            "observation": plant.observation,
            "read_features": {k: (v if v == v else None) for k, v in features.items()},
        }

    def item(self, question: str) -> dict:
        """Return the corpus-style item (no label) of a question about every loaded plant.

        The question is read by ``questions.read_question``: its options, kind, field,
        threshold and superlative decide which reads the prompt carries. A yes/no question
        about a level ("Is this root system deep?") is a judgment against the reference's
        median; a question about the species, root-system type or condition without
        options gets the read's likeliest classes as its options; with several plants,
        "which plant was drought-stressed?" (a class asked of one of them,
        ``questions.asked_class``) gets a comparison read of each plant's probability of
        that class, and "are both plants tap-rooted?" (``questions.class_test``) a judgment
        with a class read of the chance that it holds. A level question without a threshold
        read states the reference median it is judged against (``_state_threshold``).
        """
        if not self._plants:
            raise RootscopeError(NO_PLANTS_HINT)
        refs = self.reference()
        ref = refs.global_ref if refs is not None else None
        units = self._plants[0].units
        if refs is not None and length_unit(refs.units).known and length_unit(units).known:
            units = refs.units  # the model reads numbers in the unit it was trained on
        plants = [self._entry(p, i + 1, ref, units) for i, p in enumerate(self._plants)]
        q = read_question(question, len(plants), units)
        question, options, kind, threshold = q["question"], q["options"], q["kind"], q["threshold"]
        option_classes = q["option_classes"] if options else None
        model = self.read_model()
        if kind == "level" and q["field"] and ref is not None and threshold is None:
            median = ref.quantile(q["field"], 0.5)
            if median is not None:
                threshold = {
                    "value": median,
                    "kind": FIELD_BY_NAME[q["field"]].kind,
                    "field": q["field"],
                    "op": level_polarity(question),
                }
        if not options and q["topic"] in TOPIC_CLASSES and model is not None and len(plants) == 1:
            options, option_classes = _read_options(model, plants[0], TOPIC_CLASSES[q["topic"]])
            kind = f"mc_{q['topic']}"
        asked_of_all = class_test(question, q["topic"], len(plants)) if not options and model is not None else None
        if asked_of_all is not None:
            kind = "judgment"  # "Are both plants tap-rooted?": True or False, by the class read
        kind = corpus_kind(kind, question)
        plant_k = plant_named(question, len(plants))
        item = {
            "kind": kind,
            "question_kind": q["kind"],
            "units": units,
            "plants": plants,
            "question": question,
            "options": options,
            "threshold": threshold,
            "label": None,
            "profile": None,
            "option_classes": option_classes,
            "value_of": (q["field"], plant_k) if kind == "value" and q["field"] else None,
            "compare": (q["field"], q["superlative"])
            if kind == "compare" and q["field"] and q["superlative"]
            else None,
            "compare_class": asked_class(question, q["topic"]) if kind == "compare" and len(plants) > 1 else None,
            "class_test": asked_of_all,
        }
        item["reads"] = item_reads(item, model) if model is not None else {}
        if threshold is not None and q["threshold"] is None and "threshold_read" not in item["reads"]:
            _state_threshold(item)
        item["prompt"] = _prompt(item)
        return item

    def evidence_text(self) -> str:
        """Return the [Evidence] block the model sees."""
        prompt = self.item("")["prompt"]
        return prompt[: prompt.index("\n\n[Observation]")]

    # ---- answers

    def _generate(self, item: dict, temperature: float, on_text: Callable | None) -> str:
        stream = StreamRenderer(item)
        pieces = []
        for piece in self._backend().generate(item["prompt"], max_new_tokens=MAX_NEW_TOKENS, temperature=temperature):
            pieces.append(piece)
            shown = stream.feed(piece)
            if shown and on_text:
                on_text(shown)
        rest = stream.flush()
        if rest and on_text:
            on_text(rest)
        return "".join(pieces)

    def ask(self, question: str, on_text: Callable[[str], None] | None = None) -> Reply:
        """Answer a question about the loaded plants, streaming the rendered text to ``on_text``.

        An answer that fails the check is generated once more at ``RETRY_TEMPERATURE``;
        ``on_text`` gets a line saying so between the two.
        """
        item = self.item(question)
        raw = self._generate(item, 0.0, on_text)
        reasons = verify(raw, item)
        retried = bool(reasons)
        if retried:
            if on_text:
                on_text(f"\n(the answer failed the evidence check: {', '.join(reasons)}; answering again)\n")
            raw = self._generate(item, RETRY_TEMPERATURE, on_text)
            reasons = verify(raw, item)
        warning = f"the answer failed the evidence check twice ({', '.join(reasons)})" if reasons else None
        return Reply(raw, render(raw, item) + option_name(raw, item), reasons, retried, warning)
