"""Two ablations of the VQA evaluation: truth evidence and a classical classifier.

``truth_evidence_items`` asks what skeleton errors cost. It returns copies of corpus
items whose Evidence is the simulator's truth instead of what rootscope extracted from
the scan: ``traits`` fields from the plant's truth.json, ``shape`` fields from
``corpus.extract.tree_features`` of the visible true tree (truth.rsml read by
``rootscope.dataset.load_truth``, the same visibility rule as truth.json). Levels are
recomputed against the very reference population each plant entry used (its
``reference``: a species key or "all", looked up in the corpus' reference.json), the
Observation is rewritten by the rule observer (``corpus.observation.RuleObserver``, the
builder's default) from the true tree, and the prompt is made again by
``corpus.build.prompt_text``. A field whose true value is missing (e.g. no branching
angle without laterals) keeps its extracted value and level.

Labels, thresholds and class profiles come from the truth and the train references,
not from the evidence, so they stay; only a label's ``measured_value`` (the value the
prompt shows) becomes the true value. The reference answer cites levels, so it is
written again by the builder's templates from the new evidence, and ``rendered_answer``
and ``reference_check`` (test items) follow it.

``classical_mc`` is the classical baseline: a gradient-boosting classifier on the 25
evidence numbers for the multiple-choice kinds it can answer (see its docstring).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..corpus import templates as T
from ..corpus.build import prompt_text
from ..corpus.evidence import (
    Reference,
    ReferenceSet,
    shape_values,
    traits_values,
)
from ..corpus.extract import tree_features
from ..corpus.fields import FIELD_NAMES
from ..corpus.observation import RuleObserver
from ..corpus.render import render
from ..corpus.verify import verify
from ..dataset import load_truth
from ..errors import RootscopeError

#: the multiple-choice kinds ``classical_mc`` answers, and the plant class each one asks for
MC_TARGETS = {"mc_species": "species", "mc_condition": "condition"}
MC_KINDS = tuple(MC_TARGETS)


# --------------------------------------------------------------------------- truth evidence


def truth_evidence_items(items: list, dataset, reference_path) -> list:
    """Return deep copies of ``items`` whose evidence is the simulator's truth (see module).

    ``dataset`` is the simulated data set folder (one folder per plant), ``reference_path``
    the corpus' reference.json. Each plant's truth is read once. Raises RootscopeError
    when a plant folder or its truth is missing, or an entry names an unknown reference.
    """
    dataset = Path(dataset)
    refs = read_references(reference_path)
    cache: dict = {}
    out = []
    for item in items:
        new = copy.deepcopy(item)
        for entry in new["plants"]:
            pid = entry["plant_id"]
            if pid not in cache:
                cache[pid] = true_evidence(dataset, pid)
            values, observation = cache[pid]
            entry["fields"] = relevel(entry["fields"], values, reference_of(refs, entry["reference"]))
            entry["observation"] = observation
        refresh(new)
        out.append(new)
    return out


def read_references(path) -> ReferenceSet:
    """Return the ReferenceSet of a corpus' reference.json."""
    try:
        return ReferenceSet.from_dict(json.loads(Path(path).read_text(encoding="utf-8")))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise RootscopeError(f"cannot read the reference populations ({e})", path) from None


def reference_of(refs: ReferenceSet, name: str) -> Reference:
    """Return the reference a plant entry names: "all" or a species key of ``refs``."""
    if name == "all":
        return refs.global_ref
    if name not in refs.species:
        raise RootscopeError(f"reference.json has no reference population {name!r}")
    return refs.species[name]


def true_evidence(dataset: Path, plant_id: str) -> tuple:
    """Return ({field: true value or None}, rule observation of the true tree) of a plant."""
    plant_dir = dataset / plant_id
    if not plant_dir.is_dir():
        raise RootscopeError(f"no folder for plant {plant_id} in the data set", plant_dir)
    try:
        truth, tree, _ = load_truth(plant_dir)
    except (OSError, ValueError) as e:
        raise RootscopeError(f"cannot read the truth of plant {plant_id} ({e})", plant_dir) from None
    features = tree_features(tree)
    observation = RuleObserver().observe({"traits": truth, "features": features})
    return {**traits_values(truth), **shape_values(features)}, observation


def relevel(fields: dict, values: dict, reference: Reference) -> dict:
    """Return ``fields`` with every known value of ``values`` and its level against ``reference``."""
    out = {}
    for name, old in fields.items():
        v = values.get(name)
        out[name] = dict(old) if v is None else {"value": v, "level": reference.level(name, v)}
    return out


def refresh(item: dict) -> None:
    """Bring what an item derives from its evidence up to date: shown value, answer, prompt."""
    label = item["label"]
    if "measured_value" in label:
        shown = item["plants"][(label.get("plant") or 1) - 1]["fields"][label["field"]]
        label["measured_value"] = shown["value"]
    item["answer"] = reference_answer(item)
    item["rendered_answer"] = render(item["answer"], item)
    if "reference_check" in item:
        item["reference_check"] = verify(item["answer"], item)
    item["prompt"] = prompt_text(item)


def reference_answer(item: dict) -> str:
    """Return the builder's reference answer of an item from its (current) evidence."""
    kind, label = item["kind"], item["label"]
    fields = item["plants"][0]["fields"]
    answers: dict[str, Callable[[], str]] = {
        "value": lambda: T.value_answer(
            item["plants"][(label["plant"] or 1) - 1]["fields"], label["field"], label["plant"]
        ),
        "judgment": lambda: T.judgment_answer(fields, label["field"], item["threshold"]["op"], label["answer"], None),
        "compare": lambda: T.compare_answer(item["plants"], label["field"], label["direction"], _true_order(label)),
        "mc_species": lambda: T.class_answer(fields, _profile(item), item["options"][_position(item)], label["letter"]),
        "mc_system_type": lambda: T.class_answer(
            fields,
            _profile(item),
            f"a {label['class']} root system",
            label["letter"],
            rationale=T.SYSTEM_RATIONALE.get(label["class"]),
        ),
        "mc_condition": lambda: T.condition_answer(fields, label["class"], label["letter"]),
        "inference": lambda: T.inference_answer(fields, label["condition"]),
    }
    if kind not in answers:
        raise RootscopeError(f"unknown item kind {kind!r}")
    return answers[kind]()


def _true_order(label: dict) -> list:
    """Plant indices of a compare item sorted by true value, the answer first."""
    truth = {int(k): v for k, v in label["true_values"].items()}
    sign = -1 if label["direction"] == "max" else 1
    return sorted(truth, key=lambda k: sign * truth[k])


def _profile(item: dict) -> dict:
    return (item.get("profile") or {}).get("fields", {})


def _position(item: dict) -> int:
    return T.LETTERS.index(item["label"]["letter"])


# --------------------------------------------------------------------------- classical baseline


def classical_mc(train_items: list, test_items: list, *, seed: int = 0) -> dict:
    """Return the accuracy of a gradient-boosting classifier on the MC test items.

    The classical baseline of the evaluation: one ``HistGradientBoostingClassifier`` per
    kind, on the 25 evidence field values of a plant (NaN where a value is missing):

    - ``mc_species`` learns the plant's species (``species`` of the plant entries);
    - ``mc_condition`` learns its growth condition, known from the labels of the train
      items about it (``mc_condition`` class, ``inference`` condition): exactly the
      condition information the language model is trained on, so a plant that only
      appears in value or compare pairs has no condition row.

    Training rows: every distinct plant of the train items (any kind) once. For a test
    item the classifier's probability of each option's class (``label.option_keys``)
    is compared and the most probable option chosen; a class never seen in training
    has probability 0, and ties go to the earlier option.

    Left out: ``judgment`` asks whether a shown value is above or below a shown
    threshold, a direct comparison with nothing to learn; ``mc_system_type`` is the
    zero-shot kind: the model gets no system-type label in training, so a classifier
    trained on those labels would not be a fair comparison (and without them it has no
    classes). Value, compare and inference items are not multiple choice.

    Returns ``{"mc": accuracy over both kinds, "n", "by_kind": {kind: {"mc", "n"}},
    "by_part": {part: {"mc", "n"}}, "kinds": MC_KINDS, "predictions": {item id: letter}}``;
    ``mc`` is None where ``n`` is 0. Needs scikit-learn.
    """
    rows = _train_rows(train_items)
    predictions, results = {}, []
    for kind, target in MC_TARGETS.items():
        items = [it for it in test_items if it["kind"] == kind]
        if not items:
            continue
        probs = _class_probabilities(rows, target, np.vstack([_features(it["plants"][0]) for it in items]), seed)
        for it, p in zip(items, probs, strict=True):
            letter = T.LETTERS[int(np.argmax([p.get(k, 0.0) for k in it["label"]["option_keys"]]))]
            predictions[it["id"]] = letter
            results.append((kind, it["part"], letter == it["label"]["letter"]))
    return {
        **_accuracy([r[2] for r in results]),
        "by_kind": {k: _accuracy([r[2] for r in results if r[0] == k]) for k in MC_KINDS},
        "by_part": {
            part: _accuracy([r[2] for r in results if r[1] == part]) for part in sorted({r[1] for r in results})
        },
        "kinds": list(MC_KINDS),
        "predictions": predictions,
    }


def _features(entry: dict) -> np.ndarray:
    """The 25 evidence values of a plant entry, NaN where missing."""
    vals = [entry["fields"].get(name, {}).get("value") for name in FIELD_NAMES]
    return np.array([np.nan if v is None else v for v in vals], dtype=float)


def _train_rows(items: list) -> dict:
    """Return {plant_id: {"x", "species", "condition" (None when no label says)}}."""
    rows: dict = {}
    for it in items:
        for entry in it["plants"]:
            rows.setdefault(entry["plant_id"], {"x": _features(entry), "species": entry["species"], "condition": None})
        pid = it["plants"][0]["plant_id"]
        if it["kind"] == "mc_condition":
            rows[pid]["condition"] = it["label"]["class"]
        elif it["kind"] == "inference":
            rows[pid]["condition"] = it["label"]["condition"]
    return rows


def _class_probabilities(rows: dict, target: str, x: np.ndarray, seed: int) -> list:
    """Return one {class: probability} per row of ``x`` from a classifier of ``target``
    fitted on the train rows that know it."""
    try:  # scikit-learn (the [lm] extra; threadpoolctl comes with it) only for this baseline
        from sklearn.ensemble import HistGradientBoostingClassifier
        from threadpoolctl import threadpool_limits
    except ImportError:
        raise RootscopeError("the classical baseline needs scikit-learn (pip install scikit-learn)") from None
    known = [r for r in rows.values() if r[target] is not None]
    y = [r[target] for r in known]
    if len(set(y)) < 2:
        raise RootscopeError(f"classical baseline: the train items give fewer than two {target} classes")
    # a few hundred rows: OpenMP threads only cost time (20x on a busy machine)
    X = np.vstack([r["x"] for r in known])
    keep = ~np.all(np.isnan(X), axis=0)  # a field no train plant has tells nothing
    with threadpool_limits(1):
        clf = HistGradientBoostingClassifier(random_state=seed).fit(X[:, keep], y)
        proba = clf.predict_proba(np.asarray(x)[:, keep])
    return [dict(zip(clf.classes_, p, strict=True)) for p in proba]


def _accuracy(hits: list) -> dict:
    return {"mc": sum(hits) / len(hits) if hits else None, "n": len(hits)}
