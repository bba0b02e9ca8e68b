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
from ..corpus.fields import FIELD_NAMES, in_units, length_unit
from ..corpus.render import render
from ..corpus.verify import verify
from ..errors import RootscopeError
from .backend import Backend
from .default import default_model_dir, load_backend
from .plants import ChatPlant, read_plants
from .questions import corpus_kind, guess_kind, parse_threshold, split_options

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

    def feed(self, piece: str) -> str:
        self.pending += piece
        m = _OPEN_TAIL.search(self.pending)
        cut = m.start() if m else len(self.pending)
        ready, self.pending = self.pending[:cut], self.pending[cut:]
        return render(ready, self.item)

    def flush(self) -> str:
        rest, self.pending = self.pending, ""
        return render(rest, self.item)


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

    # ---- plants

    @property
    def plants(self) -> list:
        """The loaded plants (ChatPlant, with ``name``), in the order they were added."""
        return list(self._plants)

    def add(self, path) -> list:
        """Load the plants of a file; return their names. A bad file changes nothing."""
        new = read_plants(path, self.units)
        units = {p.units for p in self._plants + new}
        if len(units) > 1:
            raise RootscopeError(
                f"plants in different length units ({', '.join(sorted(units))}); a session's plants share one unit",
                path,
            )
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

    def _entry(self, plant: ChatPlant, index: int, ref: Reference | None, units: str) -> dict:
        values = in_units(plant.values, plant.units, units)
        if ref is None:
            fields = {f: {"value": values.get(f), "level": None} for f in FIELD_NAMES}
        else:
            fields = evidence_block(values, ref)
        return {
            "index": index,
            "plant_id": plant.name,
            "species": None,
            "species_label": None,
            "reference": ref.name if ref else None,
            "reference_label": ref.label if ref else NO_REFERENCE,
            "fields": fields,
            "observation": plant.observation,
        }

    def item(self, question: str) -> dict:
        """Return the corpus-style item (no label) of a question about every loaded plant."""
        if not self._plants:
            raise RootscopeError(NO_PLANTS_HINT)
        refs = self.reference()
        ref = refs.global_ref if refs is not None else None
        units = self._plants[0].units
        if refs is not None and length_unit(refs.units).known and length_unit(units).known:
            units = refs.units  # the model reads numbers in the unit it was trained on
        plants = [self._entry(p, i + 1, ref, units) for i, p in enumerate(self._plants)]
        question, options = split_options(question.strip())
        threshold = parse_threshold(question, units) if not options else None
        kind = guess_kind(question, len(plants), options, threshold)
        item = {
            "kind": corpus_kind(kind, question),
            "question_kind": kind,
            "units": units,
            "plants": plants,
            "question": question,
            "options": options,
            "threshold": threshold,
            "label": None,
            "profile": None,
        }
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
        return Reply(raw, render(raw, item), reasons, retried, warning)
