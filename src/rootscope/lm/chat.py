"""Chat with the analyst about your own plants (``rootscope chat [FILE ...]``).

An ``Analyst`` session holds plants and answers questions about them the way the
Evidence-First corpus asks them:

- ``add(path)`` loads plants: a scan in any format ``rootscope.io`` reads (skeletonized
  with the settings of ``rootscope skeleton``, then traits and shape features as the
  corpus extractor computes them, and the rule-based Observation), an RSML file (one
  plant per ``<plant>``), a ``NAME.traits.json`` written by ``rootscope skeleton`` (read
  from the ``NAME.rsml`` beside it when there is one, for the full evidence) or a traits
  CSV written by ``rootscope traits`` (one plant per row). A traits file alone has no
  skeleton, so its shape fields are not measured: they show as ``n/a`` (nothing is made
  up) and its Observation says that it is not available.
- ``item(question)`` builds a corpus-style item of every loaded plant, with no label:
  the kind is guessed from the question (``guess_kind``), options are read from it
  (``A) ... B) ...``) and a judgment's threshold too (``parse_threshold``).
- ``ask(question)`` builds the prompt with ``corpus.build.prompt_text``, streams the
  model's answer with every ``[[...]]`` reference rendered to its value and unit as soon
  as it closes (``StreamRenderer``), and checks it with ``corpus.verify.verify``. An
  answer that fails is generated once more (temperature 0.7); when that fails too it
  comes back with a ``warning`` naming the reasons.

Levels are against a reference population: the one given, else the ``reference.json``
of the backend's model directory (the corpus' train plants), else none, and the
evidence then shows values without levels. The species of a user's plant is not known,
so levels are against the reference's global population. A session's plants share one
length unit; when the reference records its own (``reference.json`` ``units``), a plant
measured in another unit (a scan in mm against a corpus in cm) is converted to it, so
that its levels are right and the model reads numbers of the size it was trained on.

``run_chat`` is the terminal loop around a session.
"""

from __future__ import annotations

import csv
import json
import re
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from ..corpus.build import prompt_text
from ..corpus.evidence import (
    Reference,
    ReferenceSet,
    evidence_block,
    extracted_values,
    traits_values,
)
from ..corpus.fields import FIELD_BY_NAME, FIELD_NAMES, FIELDS
from ..corpus.render import render
from ..corpus.templates import LETTERS
from ..corpus.verify import verify
from ..errors import RootscopeError
from ..skeleton import SkeletonConfig, skeletonize
from .backend import Backend

#: the model's answer budget (the longest corpus answers, four-plant compares, fit well)
MAX_NEW_TOKENS = 384
#: the temperature of the one regeneration after a failed check
RETRY_TEMPERATURE = 0.7
#: the Observation of a plant loaded from a traits file (it has no skeleton to describe)
NO_OBSERVATION = "Not available: the plant was loaded from a traits file, without its skeleton."
#: the reference label of a session without a reference population
NO_REFERENCE = "no reference population"
COMMANDS = "/evidence, /add FILE, /plants, /remove NAME, /help, /quit"
NO_PLANTS_HINT = ("No plants loaded yet: /add FILE (a scan, an RSML file, a NAME.traits.json "
                  "or a traits CSV) first.")
HELP = """Ask any question about the loaded plants, for example:
  What is the total root length?
  True or false: the maximum depth is greater than 20 cm.
  Which plant has the most roots?
  Which root system type is this? A) tap B) fibrous
Commands:
  /evidence     show the evidence the model sees
  /add FILE     load a scan, an RSML file, a NAME.traits.json or a traits CSV
  /plants       list the loaded plants
  /remove NAME  drop a plant
  /help         this text
  /quit         leave (Ctrl-D and Ctrl-C too)"""


@dataclass
class ChatPlant:
    """One plant of a session: its evidence values and Observation."""

    name: str
    source: str  # the file it came from
    units: str
    values: dict  # field -> value; None (or absent) when not measured
    observation: str


@dataclass
class Reply:
    """An answer: ``raw`` as generated, ``text`` rendered, the verifier's ``reasons``."""

    raw: str
    text: str
    reasons: list = field(default_factory=list)  # empty: the answer passed the check
    retried: bool = False
    warning: str | None = None


# --------------------------------------------------------------------------- loading files


def skeleton_config() -> SkeletonConfig:
    """Return the settings of ``rootscope skeleton`` without options (its defaults)."""
    return SkeletonConfig()


def _tree_plant(name: str, source: Path, tree) -> ChatPlant:
    """A plant measured on a root tree like the corpus extractor: traits, shape, Observation."""
    from ..corpus.extract import traits_record
    from ..corpus.observation import RuleObserver

    rec = traits_record(tree)
    return ChatPlant(name, str(source), tree.units or "unknown", extracted_values(rec),
                     RuleObserver().observe(rec))


def _traits_plant(name: str, source: Path, traits: dict) -> ChatPlant:
    """A plant of a Traits.to_dict()-like dict: traits fields only."""
    try:
        values = traits_values(traits)
    except (TypeError, ValueError) as e:
        raise RootscopeError(f"a trait is not a number ({e})", source) from None
    return ChatPlant(name, str(source), str(traits.get("units") or "unknown"), values, NO_OBSERVATION)


def _read_scan(path: Path, units: str | None) -> list:
    from .. import load

    cloud = load(path, units=units)
    try:
        sk = skeletonize(cloud, skeleton_config())
    except RootscopeError as e:
        if e.path:
            raise
        raise RootscopeError(str(e), path) from None
    except Exception as e:  # noqa: BLE001 - a bug must not end the session; report it as such
        raise RootscopeError(f"internal error while skeletonizing ({type(e).__name__}: {e})",
                             path) from None
    return [_tree_plant(path.stem, path, sk.tree)]


def _read_rsml(path: Path, units: str | None) -> list:
    from ..io import read_rsml_plants

    trees = [t for t in read_rsml_plants(path) if len(t)]
    plants = []
    for k, tree in enumerate(trees):
        if units:
            tree.units = units
        plants.append(_tree_plant(path.stem if len(trees) == 1 else f"{path.stem}_{k + 1}", path, tree))
    return plants


def _read_traits_json(path: Path) -> list:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise RootscopeError(f"cannot read file ({e})", path) from None
    except ValueError as e:
        raise RootscopeError(f"not valid JSON ({e})", path) from None
    if not isinstance(data, dict) or "root_count" not in data:
        raise RootscopeError("not a traits file written by `rootscope skeleton` (no root_count)", path)
    name = path.name[:-len(".traits.json")] if path.name.endswith(".traits.json") else path.stem
    rsml = path.with_name(f"{name}.rsml")
    if path.name.endswith(".traits.json") and rsml.is_file():
        # `rootscope skeleton` wrote the tree beside it: the full evidence, shape included
        plants = _read_rsml(rsml, str(data.get("units")) if data.get("units") else None)
        if len(plants) == 1:
            plants[0].name, plants[0].source = name, str(path)
            return plants
    return [_traits_plant(name, path, data)]


def _csv_header(path: Path) -> list:
    try:
        with open(path, newline="", encoding="utf-8") as f:
            return next(csv.reader(f), [])
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise RootscopeError(f"cannot read file ({e})", path) from None


#: the whole-plant trait columns of a traits CSV that are evidence fields
_TRAIT_COLUMNS = {f.name for f in FIELDS if f.source == "traits" and f.group == "traits"}


def _csv_traits(row: dict, line: int, path: Path) -> dict:
    """Return the Traits.to_dict()-like dict of one traits CSV row."""
    traits: dict = {"units": row.get("units") or "unknown", "count_per_order": {}}
    for key, cell in row.items():
        m = re.fullmatch(r"count_order_(\d+)", key or "")
        if not m and key not in _TRAIT_COLUMNS:
            continue
        cell = (cell or "").strip()
        try:
            value = float(cell) if cell else None
        except ValueError:
            raise RootscopeError(f"line {line}: {key} is not a number ({cell!r})", path) from None
        if m:  # an order column a row leaves empty: the plant has no root of that order
            traits["count_per_order"][m.group(1)] = int(value or 0)
        else:
            traits[key] = value
    return traits


def _read_traits_csv(path: Path) -> list:
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise RootscopeError(f"cannot read the traits CSV ({e})", path) from None
    if not rows:
        raise RootscopeError("the traits CSV has no rows", path)
    plants = []
    for i, row in enumerate(rows):
        name = Path(row.get("file") or f"{path.stem}_{i + 1}").stem
        plants.append(_traits_plant(name, path, _csv_traits(row, i + 2, path)))
    return plants


def read_plants(path, units: str | None = None) -> list:
    """Return the plants in a file (see the module notes); RootscopeError names the file.

    ``units`` is the length unit of a scan's or RSML file's coordinates when given (as
    ``rootscope skeleton --units``); traits files state their own.
    """
    from ..io import SUPPORTED_EXTENSIONS

    path = Path(path)
    if not path.is_file():
        raise RootscopeError("file does not exist" if not path.exists() else "is not a file", path)
    ext = path.suffix.lower()
    if ext == ".json":
        return _read_traits_json(path)
    if ext == ".rsml":
        return _read_rsml(path, units)
    if ext == ".csv" and "root_count" in _csv_header(path):
        return _read_traits_csv(path)
    if ext in SUPPORTED_EXTENSIONS:
        return _read_scan(path, units)
    raise RootscopeError(f"unknown file type {ext or '(none)'}: give a scan "
                         f"({', '.join(SUPPORTED_EXTENSIONS)}), an .rsml file, a NAME.traits.json "
                         "or a traits .csv", path)


# --------------------------------------------------------------------------- questions

_OPTION = re.compile(r"(?:^|(?<=[\s,;:]))\(?([A-E])\)\s*")
_JUDGMENT = re.compile(r"\b(true or false|would you say)\b", re.IGNORECASE)
_COMPARE = re.compile(r"\b(which (plant|root system|one)|compare)\b", re.IGNORECASE)
_INFERENCE = re.compile(r"\b(infer|suggests?|environment|stress|soil|grown under|growth condition)\b",
                        re.IGNORECASE)
_OPS = ((">", re.compile(r">|\b(greater|more|exceeds?|above|larger|higher|beyond|over)\b",
                         re.IGNORECASE)),
        ("<", re.compile(r"<|\b(less|below|under|smaller|lower|fewer|short of)\b", re.IGNORECASE)))
_NUMBER = re.compile(r"(-?\d+(?:\.\d+)?)\s*(mm|cm|m)?(?![a-z])", re.IGNORECASE)
_METRES = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
#: how a field kind's value scales with the length unit (length^power)
_UNIT_POWER = {"length": 1, "volume": 3, "density": -2, "per_length": -1}


def unit_factor(kind: str, units: str | None, to: str | None) -> float:
    """Return the factor that takes a value of field kind ``kind`` from length unit
    ``units`` to ``to`` (mm, cm, m); 1 when either unit is unknown or the kind has none."""
    if units in _METRES and to in _METRES and kind in _UNIT_POWER:
        return (_METRES[units] / _METRES[to]) ** _UNIT_POWER[kind]
    return 1.0


def in_units(values: dict, units: str, to: str | None) -> dict:
    """Return field values converted from length unit ``units`` to ``to`` (see ``unit_factor``)."""
    return {name: v if v is None or name not in FIELD_BY_NAME
            else v * unit_factor(FIELD_BY_NAME[name].kind, units, to)
            for name, v in values.items()}


def split_options(question: str) -> tuple:
    """Return (question, options) of a line like ``Which type? A) tap B) fibrous``.

    Options are ``A)`` (or ``(A)``) markers in order from A, at least two; otherwise the
    options are None and the question is the line.
    """
    marks = list(_OPTION.finditer(question))
    if len(marks) < 2 or "".join(m.group(1) for m in marks) != LETTERS[:len(marks)]:
        return question, None
    ends = [m.start() for m in marks[1:]] + [len(question)]
    options = [question[m.end():e].strip(" ,;") for m, e in zip(marks, ends)]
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

    def __init__(self, backend: Backend | None = None, reference: ReferenceSet | str | Path | None = None,
                 units: str | None = None):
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
            raise RootscopeError(f"plants in different length units ({', '.join(sorted(units))}); "
                                 "a session's plants share one unit", path)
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
        from .default import default_model_dir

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
            from .default import load_backend

            try:
                self.backend = load_backend()
            except ImportError as e:
                raise RootscopeError(f"the analyst needs the [lm] extra: pip install 'rootscope[lm]' "
                                     f"({e})") from None
        return self.backend

    # ---- items

    def _entry(self, plant: ChatPlant, index: int, ref: Reference | None, units: str) -> dict:
        values = in_units(plant.values, plant.units, units)
        if ref is None:
            fields = {f: {"value": values.get(f), "level": None} for f in FIELD_NAMES}
        else:
            fields = evidence_block(values, ref)
        return {"index": index, "plant_id": plant.name, "species": None, "species_label": None,
                "reference": ref.name if ref else None,
                "reference_label": ref.label if ref else NO_REFERENCE,
                "fields": fields, "observation": plant.observation}

    def item(self, question: str) -> dict:
        """Return the corpus-style item (no label) of a question about every loaded plant."""
        if not self._plants:
            raise RootscopeError(NO_PLANTS_HINT)
        refs = self.reference()
        ref = refs.global_ref if refs is not None else None
        units = self._plants[0].units
        if refs is not None and refs.units in _METRES and units in _METRES:
            units = refs.units  # the model reads numbers in the unit it was trained on
        plants = [self._entry(p, i + 1, ref, units) for i, p in enumerate(self._plants)]
        question, options = split_options(question.strip())
        threshold = parse_threshold(question, units) if not options else None
        kind = guess_kind(question, len(plants), options, threshold)
        item = {"kind": kind, "units": units, "plants": plants, "question": question,
                "options": options, "threshold": threshold,
                "label": None, "profile": None}
        item["prompt"] = _prompt(item)
        return item

    def evidence_text(self) -> str:
        """Return the [Evidence] block the model sees."""
        prompt = self.item("")["prompt"]
        return prompt[:prompt.index("\n\n[Observation]")]

    # ---- answers

    def _generate(self, item: dict, temperature: float, on_text: Callable | None) -> str:
        stream = StreamRenderer(item)
        pieces = []
        for piece in self._backend().generate(item["prompt"], max_new_tokens=MAX_NEW_TOKENS,
                                              temperature=temperature):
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


# --------------------------------------------------------------------------- the terminal loop


def _add(analyst: Analyst, path: str, say: Callable) -> None:
    try:
        names = analyst.add(path)
    except RootscopeError as e:
        say(f"error: {e}")
        return
    say(f"added {', '.join(names)} from {path}")


def _list_plants(analyst: Analyst) -> str:
    if not analyst.plants:
        return NO_PLANTS_HINT
    return "\n".join(f"{p.name}  ({p.units}, from {p.source})" for p in analyst.plants)


def _command(analyst: Analyst, line: str, say: Callable) -> bool:
    """Run a /command; return False when the session ends."""
    cmd, _, arg = line.partition(" ")
    arg = arg.strip()
    if cmd in ("/quit", "/exit"):
        return False
    if cmd == "/help":
        say(HELP)
    elif cmd == "/plants":
        say(_list_plants(analyst))
    elif cmd == "/evidence":
        say(analyst.evidence_text() if analyst.plants else NO_PLANTS_HINT)
    elif cmd == "/add":
        if arg:
            _add(analyst, arg, say)
        else:
            say("usage: /add FILE")
    elif cmd == "/remove":
        try:
            analyst.remove(arg)
            say(f"removed {arg}")
        except RootscopeError as e:
            say(f"error: {e}")
    else:
        say(f"unknown command {cmd}; commands: {COMMANDS}")
    return True


def _answer(analyst: Analyst, question: str, out: TextIO, say: Callable) -> None:
    if not analyst.plants:
        say(NO_PLANTS_HINT)
        return
    if analyst.backend is None:
        say("(loading the model...)")

    def show(text: str) -> None:
        out.write(text)
        out.flush()

    try:
        reply = analyst.ask(question, on_text=show)
    except RootscopeError as e:
        say(f"error: {e}")
        return
    say()
    if reply.warning:
        say(f"warning: {reply.warning}")


def banner(analyst: Analyst) -> str:
    """Return the first lines of a chat: model, plants, commands."""
    names = ", ".join(p.name for p in analyst.plants)
    plants = f"{len(analyst.plants)} plant(s) loaded: {names}" if names else "no plants loaded"
    return (f"rootscope chat with {analyst.model_name}; {plants}.\n"
            f"Ask a question, or: {COMMANDS}")


def run_chat(analyst: Analyst, files: Iterable = (), *, input_fn: Callable[[str], str] = input,
             out: TextIO | None = None) -> int:
    """Run the terminal chat: load ``files``, then answer lines until /quit, EOF or Ctrl-C.

    Each file that cannot be loaded is reported and skipped. ``out`` defaults to the
    current ``sys.stdout``. Returns the exit status, 0.
    """
    out = out or sys.stdout

    def say(text: str = "") -> None:
        print(text, file=out, flush=True)

    try:
        for f in files:
            _add(analyst, str(f), say)
        say(banner(analyst))
        while True:
            try:
                line = input_fn("> ").strip()
            except EOFError:
                say()
                return 0
            if not line:
                continue
            if line.startswith("/"):
                if not _command(analyst, line, say):
                    return 0
            else:
                _answer(analyst, line, out, say)
    except KeyboardInterrupt:
        say()
        return 0
