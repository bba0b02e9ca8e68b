"""Build the Evidence-First QA corpus of a simulated data set (``rootscope qa build``).

Pipeline: extract every scan (cached, ``extract``) -> reference populations from the
train split -> one evidence block and one observation per plant -> candidate pairs of
seven kinds per split -> the consistency filter on train and val -> selection -> files.
``build_corpus`` runs these steps: ``load_plants`` reads the plants, a ``CorpusBuilder``
holds their evidence and makes one item of a kind at a time, ``_Draw`` draws each
split's items from it, and ``export.write_corpus_files`` writes them. ``prompt_text`` is
the user prompt of an item (the analyst's chat builds its prompts with it too).

Splits follow the data set's manifest (70/20/10 within every species x condition
cell), so no plant's scan appears in two splits.

Few-shot and zero-shot parts (chosen deterministically; ``choose_parts``):

- zero-shot species: ``ZERO_SHOT_SPECIES`` (crypsis_aculeata, medicago_truncatula: one
  fibrous, one tap) get no training pair at all: their plants are left out of the
  training and validation pairs, of the reference populations (so their levels are
  against the global reference, and the prompt says so) and of the training options.
- zero-shot kind: ``ZERO_SHOT_KIND`` (mc_system_type) has no training pair.
- few-shot species: ``FEW_SHOT_SPECIES`` (vicia_faba, hordeum_vulgare, glycine_max) get
  k in 1..5 training pairs each (k drawn from the seed), single-plant pairs about their
  plants; their train plants still form their reference population (they were
  measured; they are only rarely asked about) and their names can be distractors.
- few-shot kind: ``FEW_SHOT_KIND`` (judgment) gets k in 1..5 training pairs, about
  plants of regular species.

A data set without those species (e.g. the ``small`` preset) takes the others in a
seeded order: two zero-shot and three few-shot species when it has at least 8 species,
one of each when it has 3 to 7, none below. Validation pairs are regular only; test
items of every part are tagged ``part`` = zeroshot (any zero-shot species or the zero-shot
kind), else fewshot (any few-shot species or kind), else regular.

Training and validation pairs pass the consistency filter (``verify``); rejections are
counted by reason. Test items are not filtered (that would keep only the easy ones):
they carry the ground-truth label from the simulator, and their reference answer's
check result is recorded as ``reference_check``.

Prompts: the species is named (and levels are against its reference) in mc_condition
and inference prompts and in half of the value and judgment prompts; it is not named in
mc_species, mc_system_type and compare prompts (compared plants may be of different
species; levels against the global reference). A quarter of the value prompts show two
plants and ask about one; compare prompts show 2-4. Multiple-choice items have 4-5
options (species, system type) or all five conditions; the answer position is uniform
within each option count (a fresh shuffled cycle of positions per option count).
Judgment thresholds are the 25/50/75 % quantiles of the shown reference, rounded to two
significant digits; labels compare the *true* value with them.

Selection: ``CANDIDATES_PER_PLANT`` candidates per regular train (val) plant and kind and
``COMPARE_GROUPS_PER_PLANT`` compare groups per plant are generated with varied phrasings,
fields and option orders, exact duplicates dropped, filtered, and then drawn by
``KIND_WEIGHTS`` (a kind short of candidates gives its share to the others) so that the
regular pairs and the few-shot pairs add up to ``n_train``.

Test items per test plant: 3 value, 3 judgment, 1 mc_species, 2 mc_system_type,
1 mc_condition, 1 inference, plus one compare group of 2-4 test plants per test plant;
on the benchmark preset (60 test plants) that gives well over 100 items in each part.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..dataset import read_manifest
from ..errors import RootscopeError
from ..io.writers import check_writable_dir
from ..simulation.species import SPECIES
from . import templates as T
from .evidence import (
    LEVELS,
    ReferenceSet,
    build_references,
    evidence_block,
    evidence_text,
    extracted_values,
    traits_values,
)
from .export import write_corpus_files, write_stats
from .extract import extract_dataset, skeleton_fingerprint
from .fields import FIELD_BY_NAME, FIELD_NAMES, TRUTH_FIELDS
from .observation import RuleObserver, skeleton_png
from .reads import ReadModel, item_reads, plant_features, reads_block
from .render import format_value, render
from .verify import tally, verify

ZERO_SHOT_SPECIES = ("crypsis_aculeata", "medicago_truncatula")
FEW_SHOT_SPECIES = ("vicia_faba", "hordeum_vulgare", "glycine_max")
ZERO_SHOT_KIND = "mc_system_type"
FEW_SHOT_KIND = "judgment"
#: shares of the regular training kinds (the few-shot kind and species come on top)
KIND_WEIGHTS = {"value": 0.22, "compare": 0.22, "mc_species": 0.16, "mc_condition": 0.20, "inference": 0.20}
#: candidates per regular train/val plant and kind (selection then meets the quotas)
CANDIDATES_PER_PLANT = {"value": 8, "mc_species": 5, "mc_condition": 6, "inference": 6}
COMPARE_GROUPS_PER_PLANT = 7
#: test items per test plant and kind
TEST_PER_PLANT = {"value": 3, "judgment": 3, "mc_species": 1, "mc_system_type": 2, "mc_condition": 1, "inference": 1}
TEST_COMPARE_GROUPS_PER_PLANT = 1

SYSTEM_PROMPT = (
    "You are rootscope's root phenotyping analyst. Each request gives measured Evidence "
    "(fields with value, unit and level against a reference population), an Observation of "
    "the root system's shape and a Question. Answer Evidence-First, in three lines: "
    "'Evidence:' cites the relevant fields as [[field]] (one plant) or [[plant_k.field]] "
    "(several plants), each followed by its level in parentheses; 'Reasoning:' explains, "
    "writing comparisons as [[a]] > [[b]] and a judgment's threshold as [[threshold]]; "
    "'Answer:' gives the conclusion (a field reference, True or False, an option letter, "
    "plant k, or the condition). Never write a number: cite the field instead."
)


@dataclass
class Plant:
    """One plant with what the corpus needs: labels, extracted and true values."""

    plant_id: str
    species: str
    species_label: str
    system: str
    condition: str
    split: str
    units: str
    values: dict  # extracted field values
    truth: dict  # true values of the traits fields
    record: dict  # the extracted record
    observation: str = ""

    @property
    def read_features(self) -> dict:
        """The reads' classifier features (``reads.plant_features``), None for a missing one."""
        f = plant_features(self.values, self.record.get("read_features"))
        return {k: (v if math.isfinite(v) else None) for k, v in f.items()}


@dataclass
class Parts:
    zero_species: tuple
    few_species: tuple
    zero_kind: str
    few_kind: str
    few_species_pairs: dict  # species -> k (1..5)
    few_kind_pairs: int

    def to_dict(self) -> dict:
        return {
            "zeroshot_species": list(self.zero_species),
            "fewshot_species": list(self.few_species),
            "zeroshot_kind": self.zero_kind,
            "fewshot_kind": self.few_kind,
            "fewshot_species_pairs": dict(self.few_species_pairs),
            "fewshot_kind_pairs": self.few_kind_pairs,
        }


def _h(*parts) -> int:
    return int.from_bytes(hashlib.sha256(":".join(map(str, parts)).encode()).digest()[:8], "little")


def _rng(seed: int, *stream) -> np.random.Generator:
    return np.random.default_rng(_h("qa", seed, *stream))


def choose_parts(species: list, seed: int = 0) -> Parts:
    """Return the few-shot and zero-shot choices for the data set's species (see module)."""
    sp = sorted(set(species))
    n = len(sp)
    n_zero, n_few = (2, 3) if n >= 8 else (1, 1) if n >= 3 else (0, 0)
    rest = sorted(sp, key=lambda s: _h("parts", seed, s))
    zero = [s for s in ZERO_SHOT_SPECIES if s in sp][:n_zero]
    zero += [s for s in rest if s not in zero and s not in FEW_SHOT_SPECIES][: n_zero - len(zero)]
    few = [s for s in FEW_SHOT_SPECIES if s in sp and s not in zero][:n_few]
    few += [s for s in rest if s not in zero and s not in few][: n_few - len(few)]
    return Parts(
        tuple(zero),
        tuple(few),
        ZERO_SHOT_KIND,
        FEW_SHOT_KIND,
        {s: 1 + _h("few", seed, s) % 5 for s in few},
        1 + _h("fewkind", seed) % 5,
    )


# --------------------------------------------------------------------------- loading


def load_plants(dataset, progress: Callable | None = None, workers: int = 1, reuse_stale: bool = False) -> tuple:
    """Return ({plant_id: Plant}, {plant_id: error}) after extracting every scan (cached)."""
    dataset = Path(dataset)
    if not dataset.is_dir():
        raise RootscopeError("no such data set folder", dataset)
    rows = read_manifest(dataset)
    if not rows:
        raise RootscopeError("data set has no finished plants", dataset)
    recs = extract_dataset(
        dataset,
        rows,
        workers=workers,
        reuse_stale=reuse_stale,
        progress=(lambda pid, rec: progress(pid, rec)) if progress else None,
    )
    plants, failed = {}, {}
    for r in rows:
        pid = r["plant_id"]
        rec = recs[pid]
        if "error" in rec:
            failed[pid] = rec["error"]
            continue
        try:
            truth = json.loads((dataset / r["truth_json"]).read_text())
            meta = json.loads((dataset / r["meta"]).read_text())
        except (OSError, ValueError) as e:
            failed[pid] = f"cannot read truth/meta ({e})"
            continue
        name = meta.get("species_name") or r["species"]
        common = meta.get("common_name")
        plants[pid] = Plant(
            pid,
            r["species"],
            f"{name} ({common})" if common else name,
            r.get("system") or meta.get("system", ""),
            r["condition"],
            r["split"],
            rec.get("units") or truth.get("units", "unknown"),
            extracted_values(rec),
            traits_values(truth),
            rec,
        )
    return plants, failed


# --------------------------------------------------------------------------- the builder


def _round2(v: float, kind: str) -> float:
    if kind == "count":
        return float(max(1, round(v)))
    if v == 0:
        return 0.0
    e = int(np.floor(np.log10(abs(v)))) - 1
    return float(round(v / 10**e) * 10**e)


class _Positions:
    """Balanced answer positions: each cycle is a fresh permutation of 0..n-1."""

    def __init__(self, rng):
        self.rng = rng
        self.queue: dict = {}

    def next(self, n: int) -> int:
        q = self.queue.setdefault(n, [])
        if not q:
            q.extend(int(x) for x in self.rng.permutation(n))
        return q.pop()


class CorpusBuilder:
    """Makes items (rich records) from the loaded plants; see ``build_corpus``."""

    def __init__(self, plants: dict, parts: Parts, seed: int = 0, observer=None, dataset=None, png_dir=None):
        self.plants = plants
        self.parts = parts
        self.seed = seed
        self.units = next(iter(plants.values())).units if plants else "unknown"
        ref_plants = {
            pid: p.values for pid, p in plants.items() if p.split == "train" and p.species not in parts.zero_species
        }
        if not ref_plants:
            raise RootscopeError("no train plants to build the reference population from")
        names = {p.species: p.species_label for p in plants.values()}
        self.refs: ReferenceSet = build_references(
            ref_plants,
            {pid: plants[pid].species for pid in ref_plants},
            names,
            units=self.units if self.units != "unknown" else None,
        )
        self.species_labels = names
        self.reads = self._fit_reads()
        self._blocks: dict = {}
        self.species_profiles = self._profiles(lambda p: p.species)
        self.system_profiles = self._profiles(lambda p: p.system)
        for p in plants.values():
            p.observation = self._observe(p, observer, dataset, png_dir)

    # ---- reads

    def _fit_reads(self) -> ReadModel:
        """Fit the reads on the train plants of the training species (never the zero-shot
        ones): their extracted features, their labels, and measured-vs-true pairs."""
        rows = []
        for p in self.plants.values():
            if p.split != "train" or p.species in self.parts.zero_species:
                continue
            feats = {k: (float("nan") if v is None else v) for k, v in p.read_features.items()}
            pairs = {
                f: (p.values[f], p.truth[f])
                for f in TRUTH_FIELDS
                if p.values.get(f) is not None and p.truth.get(f) is not None
            }
            rows.append(
                {"features": feats, "species": p.species, "system": p.system, "condition": p.condition, "pairs": pairs}
            )
        systems = {p.species: p.system for p in self.plants.values()}
        labels = {s: (SPECIES[s].name if s in SPECIES else s.replace("_", " ")) for s in systems}
        return ReadModel.fit(rows, systems, labels, seed=self.seed)

    # ---- evidence

    def _observe(self, p: Plant, observer, dataset, png_dir) -> str:
        """The plant's observation; an image observer gets the skeleton PNG (drawn into
        ``png_dir``, never into the data set)."""
        obs = observer or RuleObserver()
        png = None
        if getattr(obs, "name", "") != "rules" and dataset is not None:
            out = Path(png_dir) if png_dir else Path(dataset) / p.plant_id
            out.mkdir(parents=True, exist_ok=True)
            png = skeleton_png(Path(dataset) / p.plant_id, out / f"{p.plant_id}.png")
        return obs.observe(p.record, png)

    def block(self, p: Plant, species_given: bool) -> tuple:
        ref = self.refs.for_species(p.species if species_given else None)
        key = (p.plant_id, ref.name)
        if key not in self._blocks:
            self._blocks[key] = evidence_block(p.values, ref)
        label = ref.label
        if species_given and ref.name == "all":
            label += " (no reference population for this species)"
        return self._blocks[key], ref, label

    def _profiles(self, key) -> dict:
        groups: dict = {}
        for p in self.plants.values():
            if p.split == "train" and p.species not in self.parts.zero_species:
                groups.setdefault(key(p), []).append(p)
        out = {}
        for g, ps in groups.items():
            prof = {}
            for f in FIELD_NAMES:
                idx = [
                    LEVELS.index(self.block(p, False)[0][f]["level"])
                    for p in ps
                    if self.block(p, False)[0][f]["level"] is not None
                ]
                if len(idx) >= 3:
                    med = math.floor(float(np.median(idx)) + 0.5)
                    if abs(med - 2) >= 1:
                        prof[f] = med
            out[g] = prof
        return out

    def plant_entry(self, p: Plant, index: int, species_given: bool) -> dict:
        fields, ref, label = self.block(p, species_given)
        return {
            "index": index,
            "plant_id": p.plant_id,
            "species": p.species,
            "species_label": p.species_label if species_given else None,
            "reference": ref.name,
            "reference_label": label,
            "fields": fields,
            "observation": p.observation,
            "read_features": p.read_features,
        }

    # ---- items

    def _item(
        self,
        kind: str,
        plants: list,
        question: str,
        answer: str,
        label: dict,
        *,
        options=None,
        threshold=None,
        profile=None,
        option_classes=None,
        compare=None,
        value_of=None,
    ) -> dict:
        item = {
            "kind": kind,
            "units": self.units,
            "plants": plants,
            "question": question,
            "options": options,
            "threshold": threshold,
            "label": label,
            "profile": profile,
            "option_classes": option_classes,
            "compare": compare,
            "value_of": value_of,
        }
        # the reads come from what the question says: its options, threshold, field and
        # plant (the same that lm.questions reads from a chat question)
        item["reads"] = item_reads(item, self.reads)
        read = T.KIND_READ.get(kind)
        item["answer"] = T.cite_read(answer, read, item["reads"].get(read)) if read else answer
        item["prompt"] = prompt_text(item)
        item["rendered_answer"] = render(item["answer"], item)
        return item

    def value(
        self, p: Plant, rng, species_given: bool, other: Plant | None = None, name: str | None = None
    ) -> dict | None:
        names = [f for f in TRUTH_FIELDS if p.values.get(f) is not None and p.truth.get(f) is not None]
        if not names:
            return None
        name = name or names[int(rng.integers(len(names)))]
        if other is not None:
            k = int(rng.integers(2)) + 1
            ps = [p, other] if k == 1 else [other, p]
            entries = [self.plant_entry(q, i + 1, species_given) for i, q in enumerate(ps)]
            plant = k
        else:
            entries, plant = [self.plant_entry(p, 1, species_given)], None
        q = T.VALUE_Q[int(rng.integers(len(T.VALUE_Q)))].format(label=FIELD_BY_NAME[name].label, of=T._of(plant))
        ans = T.value_answer(entries[(plant or 1) - 1]["fields"], name, plant)
        return self._item(
            "value",
            entries,
            q,
            ans,
            {"field": name, "plant": plant, "true_value": p.truth[name], "measured_value": p.values[name]},
            value_of=(name, plant),
        )

    def judgment(self, p: Plant, rng, species_given: bool) -> dict | None:
        names = [
            f
            for f in TRUTH_FIELDS
            if f not in ("count_order_3", "count_order_4")
            and p.values.get(f) is not None
            and p.truth.get(f) is not None
        ]
        if not names:
            return None
        name = names[int(rng.integers(len(names)))]
        entry = self.plant_entry(p, 1, species_given)
        ref = self.refs.for_species(p.species if species_given else None)
        kind = FIELD_BY_NAME[name].kind
        q = ref.quantile(name, float(rng.choice([0.25, 0.5, 0.75])))
        if q is None:
            return None
        thr = _round2(q, kind)
        truth = p.truth[name]
        if truth == thr:
            return None
        op = ">" if rng.integers(2) == 0 else "<"
        holds = truth > thr if op == ">" else truth < thr
        phr = T.JUDGMENT_Q[op]
        question = phr[int(rng.integers(len(phr)))].format(
            label=FIELD_BY_NAME[name].label, of=T._of(None), thr=format_value(name, thr, self.units)
        )
        ans = T.judgment_answer(entry["fields"], name, op, holds, None)
        return self._item(
            "judgment",
            [entry],
            question,
            ans,
            {"answer": bool(holds), "field": name, "true_value": truth, "measured_value": p.values[name]},
            threshold={"value": thr, "kind": kind, "field": name, "op": op},
        )

    def mc_species(self, p: Plant, rng, pos: _Positions, pool: list) -> dict:
        entry = self.plant_entry(p, 1, False)
        n_opt = int(rng.choice([4, 5]))
        others = [s for s in pool if s != p.species]
        distract = [others[i] for i in rng.permutation(len(others))[: n_opt - 1]]
        k = pos.next(len(distract) + 1)
        keys = T.options_with_answer(p.species, distract, k)
        options = [self.species_labels.get(s) or _species_label(s) for s in keys]
        letter = T.LETTERS[k]
        prof = self.species_profiles.get(p.species, {})
        ans = T.class_answer(entry["fields"], prof, p.species_label, letter)
        q = T.SPECIES_Q[int(rng.integers(len(T.SPECIES_Q)))]
        return self._item(
            "mc_species",
            [entry],
            q,
            ans,
            {"letter": letter, "class": p.species, "option_keys": keys},
            options=options,
            profile={"type": "index", "fields": prof} if prof else None,
            option_classes=("species", keys),
        )

    def mc_system(self, p: Plant, rng, pos: _Positions) -> dict:
        entry = self.plant_entry(p, 1, False)
        n_opt = int(rng.choice([4, 5]))
        other_sys = [s for s in ("tap", "fibrous") if s != p.system]
        extra = [T.SYSTEM_DISTRACTORS[i] for i in rng.permutation(len(T.SYSTEM_DISTRACTORS))]
        distract = (other_sys + extra)[: n_opt - 1]
        distract = [distract[i] for i in rng.permutation(len(distract))]
        k = pos.next(len(distract) + 1)
        keys = T.options_with_answer(p.system, distract, k)
        letter = T.LETTERS[k]
        prof = self.system_profiles.get(p.system, {})
        ans = T.class_answer(
            entry["fields"], prof, f"a {p.system} root system", letter, rationale=T.SYSTEM_RATIONALE.get(p.system)
        )
        q = T.SYSTEM_Q[int(rng.integers(len(T.SYSTEM_Q)))]
        return self._item(
            "mc_system_type",
            [entry],
            q,
            ans,
            {"letter": letter, "class": p.system, "option_keys": keys},
            options=[T.SYSTEM_OPTIONS.get(s, s) for s in keys],
            profile={"type": "index", "fields": prof} if prof else None,
            option_classes=("system", keys),
        )

    def mc_condition(self, p: Plant, rng, pos: _Positions) -> dict:
        entry = self.plant_entry(p, 1, True)
        others = [c for c in T.CONDITION_OPTIONS if c != p.condition]
        distract = [others[i] for i in rng.permutation(len(others))]
        k = pos.next(len(distract) + 1)
        keys = T.options_with_answer(p.condition, distract, k)
        letter = T.LETTERS[k]
        ans = T.condition_answer(entry["fields"], p.condition, letter)
        q = T.CONDITION_Q[int(rng.integers(len(T.CONDITION_Q)))]
        return self._item(
            "mc_condition",
            [entry],
            q,
            ans,
            {"letter": letter, "class": p.condition, "option_keys": keys},
            options=[T.CONDITION_OPTIONS.get(c, c) for c in keys],
            profile=T.condition_profile(p.condition),
            option_classes=("condition", keys),
        )

    def inference(self, p: Plant, rng) -> dict:
        entry = self.plant_entry(p, 1, True)
        ans = T.inference_answer(entry["fields"], p.condition)
        q = T.INFERENCE_Q[int(rng.integers(len(T.INFERENCE_Q)))]
        return self._item(
            "inference", [entry], q, ans, {"condition": p.condition}, profile=T.condition_profile(p.condition)
        )

    def compare(self, group: list, rng) -> dict | None:
        names = [
            f
            for f in T.SUPERLATIVES
            if all(q.values.get(f) is not None and q.truth.get(f) is not None for q in group)
            and len({q.truth[f] for q in group}) == len(group)
        ]
        if not names:
            return None
        name = names[int(rng.integers(len(names)))]
        direction = "max" if rng.integers(2) == 0 else "min"
        entries = [self.plant_entry(q, i + 1, False) for i, q in enumerate(group)]
        truth = {i + 1: q.truth[name] for i, q in enumerate(group)}
        order = sorted(truth, key=lambda k: -truth[k] if direction == "max" else truth[k])
        sup = T.SUPERLATIVES[name][0 if direction == "max" else 1]
        phr = T.COMPARE_Q[int(rng.integers(len(T.COMPARE_Q)))]
        q = phr.format(sup=sup, n=len(group), label=FIELD_BY_NAME[name].label)
        ans = T.compare_answer(entries, name, direction, order)
        return self._item(
            "compare",
            entries,
            q,
            ans,
            {
                "plant": order[0],
                "field": name,
                "direction": direction,
                "true_values": {str(k): v for k, v in truth.items()},
            },
            compare=(name, direction),
        )


def _species_label(key: str) -> str:
    try:
        s = SPECIES[key]
        return f"{s.name} ({s.common_name})"
    except Exception:  # noqa: BLE001 - any other key shows as it is
        return key.replace("_", " ")


def prompt_text(item: dict) -> str:
    """Return the user prompt of an item: [Evidence], [Observation], [Question] (+ options)."""
    multi = len(item["plants"]) > 1
    blocks = "\n\n".join(evidence_text(p, item["units"], multi) for p in item["plants"])
    if multi:
        obs = "\n".join(f"Plant {p['index']}: {p['observation']}" for p in item["plants"])
    else:
        obs = item["plants"][0]["observation"]
    text = f"[Evidence]\n{blocks}\n\n"
    if item.get("reads"):
        fmt = lambda name, v: format_value(name, v, item["units"])  # noqa: E731
        text += f"[Reads]\n{reads_block(item['reads'], fmt)}\n\n"
    text += f"[Observation]\n{obs}\n\n[Question]\n{item['question']}"
    if item.get("options"):
        text += "\nOptions:\n" + "\n".join(f"{T.LETTERS[i]}) {o}" for i, o in enumerate(item["options"]))
    return text


def _part(item: dict, parts: Parts) -> str:
    sp = {p["species"] for p in item["plants"]}
    if item["kind"] == parts.zero_kind or sp & set(parts.zero_species):
        return "zeroshot"
    if item["kind"] == parts.few_kind or sp & set(parts.few_species):
        return "fewshot"
    return "regular"


def _quota(avail: dict, n: int, weights: dict) -> dict:
    """Split n over kinds by weight (largest remainder), capped by what is available;
    what a capped kind cannot take goes to the others by their weights."""
    take = {k: 0 for k in avail}
    active = [k for k in avail if avail[k] > 0 and weights.get(k, 0) > 0]
    left = n
    while left > 0 and active:
        w = sum(weights[k] for k in active)
        raw = {k: left * weights[k] / w for k in active}
        alloc = {k: int(raw[k]) for k in active}
        for k in sorted(active, key=lambda k: -(raw[k] - alloc[k]))[: left - sum(alloc.values())]:
            alloc[k] += 1
        given = 0
        for k in active:
            a = min(alloc[k], avail[k] - take[k])
            take[k] += a
            given += a
        left -= given
        active = [k for k in active if take[k] < avail[k]]
        if given == 0:
            break
    return take


@dataclass
class BuildResult:
    out_dir: Path
    stats: dict
    files: dict = field(default_factory=dict)


def _dedupe(items: list) -> list:
    seen, out = set(), []
    for it in items:
        key = (it["prompt"], it["answer"])
        if key not in seen:
            seen.add(key)
            out.append(it)
    return out


def build_corpus(
    dataset,
    out_dir,
    n_train: int = 5000,
    n_val: int | None = None,
    seed: int = 0,
    workers: int = 1,
    observer=None,
    progress: Callable | None = None,
    reuse_stale: bool = False,
) -> BuildResult:
    """Build the QA corpus of a data set into ``out_dir``; return the files and statistics.

    ``progress(stage, done, total)`` is called during extraction (stage "extract", once
    per plant) and once per later stage. ``observer`` defaults to the rule-based one.
    ``reuse_stale`` reuses extractions made by another version of the skeleton code.
    Writes train/val/test.jsonl (rich records), openai_train/val.jsonl, hf_train/val/test.jsonl,
    reference.json, stats.json and card.md.

    The steps: ``_extract`` (every scan, cached), a ``CorpusBuilder`` over the plants,
    ``_Draw`` (the train, val and test items), ``_tag`` (ids, splits, parts), the files.
    """
    t0 = time.perf_counter()
    if n_train < 1:
        raise RootscopeError(f"--n-train must be at least 1, got {n_train}")
    dataset = Path(dataset)
    if not dataset.is_dir():
        raise RootscopeError("no such data set folder", dataset)
    out = check_writable_dir(out_dir)

    plants, failed = _extract(dataset, progress, workers, reuse_stale)
    fp = skeleton_fingerprint()
    stale = sorted(pid for pid, p in plants.items() if p.record.get("skeleton_fingerprint") != fp)
    t_extract = time.perf_counter() - t0
    parts = choose_parts([p.species for p in plants.values()], seed)
    b = CorpusBuilder(plants, parts, seed=seed, observer=observer, dataset=dataset, png_dir=out / "png")
    if progress:
        progress("generate", 0, 1)
    by_split = _by_split(plants)
    draw = _Draw(b, parts, seed)
    train, few_items = draw.train(by_split["train"], n_train)
    n_val = n_train // 5 if n_val is None else n_val
    val = draw.val(by_split["val"], n_val)
    test = draw.test(by_split["test"])
    _tag(train, val, test, parts, few_items)

    if progress:
        progress("write", 0, 1)
    info = {
        "dataset": str(dataset),
        "seed": seed,
        "n_train_requested": n_train,
        "n_val_requested": n_val,
        "parts": parts.to_dict(),
        "checks": draw.checks,
        "failed_plants": failed,
        "skeleton_fingerprint": fp,
        "stale_extractions": stale,
        "n_plants": {s: len(v) for s, v in by_split.items()},
        "references": {"global": b.refs.global_ref.n, "species": {k: v.n for k, v in b.refs.species.items()}},
        "seconds": {"extract": round(t_extract, 1)},
        "system_prompt": SYSTEM_PROMPT,
        "units": b.units,
    }
    info["reads"] = b.reads.info
    files, stats = write_corpus_files(
        out, {"train": train, "val": val, "test": test}, b.refs, info, reads=b.reads.to_dict()
    )
    stats["seconds"]["total"] = round(time.perf_counter() - t0, 1)
    write_stats(out, stats)
    return BuildResult(out, stats, files)


def _extract(dataset: Path, progress: Callable | None, workers: int, reuse_stale: bool) -> tuple:
    """``load_plants`` with ``progress("extract", done, total)`` after each plant."""
    total = len(read_manifest(dataset))
    done = [0]

    def on_plant(pid, rec):
        done[0] += 1
        if progress:
            progress("extract", done[0], total)

    return load_plants(dataset, on_plant, workers=workers, reuse_stale=reuse_stale)


def _by_split(plants: dict) -> dict:
    """Return {"train", "val", "test": [Plant]} in the plants' order."""
    by_split: dict = {"train": [], "val": [], "test": []}
    for p in plants.values():
        if p.split in by_split:
            by_split[p.split].append(p)
    return by_split


class _Draw:
    """Draws the items of each split from a CorpusBuilder (see the module: candidates,
    the consistency filter, selection by ``KIND_WEIGHTS``, the few-shot parts, the test
    items) and keeps the filter's tallies in ``checks``, in the order they were made."""

    def __init__(self, builder: CorpusBuilder, parts: Parts, seed: int):
        self.b = builder
        self.parts = parts
        self.seed = seed
        self.checks: dict = {}
        all_species = sorted({p.species for p in builder.plants.values()})
        known = [s for s in all_species if s not in parts.zero_species]
        # the species a multiple-choice question may offer: at least five, padded with the
        # simulator's other species
        self.pool_train = known + [s for s in _extra_species() if s not in all_species][: max(0, 5 - len(known))]
        self.pool_test = (
            all_species + [s for s in _extra_species() if s not in all_species][: max(0, 5 - len(all_species))]
        )

    def regular(self, ps: list) -> list:
        """The plants of regular species (neither zero-shot nor few-shot)."""
        return [p for p in ps if p.species not in self.parts.zero_species and p.species not in self.parts.few_species]

    def candidates(self, ps: list, split: str) -> list:
        """Train or val candidates: the regular kinds about regular plants, deduplicated."""
        b = self.b
        rng = _rng(self.seed, split, "cand")
        pos = _Positions(_rng(self.seed, split, "pos"))
        items = []
        for p in ps:
            for _ in range(CANDIDATES_PER_PLANT["value"]):
                other = ps[int(rng.integers(len(ps)))] if rng.random() < 0.25 and len(ps) > 1 else None
                it = b.value(p, rng, bool(rng.integers(2)), other if other is not p else None)
                if it:
                    items.append(it)
            items += [b.mc_species(p, rng, pos, self.pool_train) for _ in range(CANDIDATES_PER_PLANT["mc_species"])]
            items += [b.mc_condition(p, rng, pos) for _ in range(CANDIDATES_PER_PLANT["mc_condition"])]
            items += [b.inference(p, rng) for _ in range(CANDIDATES_PER_PLANT["inference"])]
        if len(ps) >= 2:
            for _ in range(COMPARE_GROUPS_PER_PLANT * len(ps)):
                n = int(rng.integers(2, min(4, len(ps)) + 1))
                g = [ps[i] for i in rng.permutation(len(ps))[:n]]
                it = b.compare(g, rng)
                if it:
                    items.append(it)
        return _dedupe(items)

    def filtered(self, items: list, name: str) -> list:
        """The items whose answer passes ``verify``; the tally goes to ``checks[name]``."""
        res = [verify(it["answer"], it) for it in items]
        self.checks[name] = tally(res)
        by_kind: dict = {}
        for it, r in zip(items, res, strict=True):
            by_kind.setdefault(it["kind"], []).append(r)
        self.checks[name]["by_kind"] = {k: tally(v) for k, v in sorted(by_kind.items())}
        return [it for it, r in zip(items, res, strict=True) if not r]

    def select(self, items: list, n: int, split: str) -> list:
        """Draw n items by ``KIND_WEIGHTS`` (``_quota``), grouped by kind."""
        rng = _rng(self.seed, split, "select")
        groups: dict = {}
        for it in items:
            groups.setdefault(it["kind"], []).append(it)
        take = _quota({k: len(v) for k, v in groups.items()}, n, KIND_WEIGHTS)
        out = []
        for k in sorted(groups):
            v = groups[k]
            out += [v[i] for i in sorted(rng.permutation(len(v))[: take.get(k, 0)])]
        return out

    def train(self, ps: list, n_train: int) -> tuple:
        """Return (the shuffled training pairs, the few-shot ones among them)."""
        b, parts = self.b, self.parts
        train_c = self.filtered(self.candidates(self.regular(ps), "train"), "train")
        # few-shot species: single-plant pairs of the regular kinds about their train plants
        few_sp_items = []
        rng_f = _rng(self.seed, "fewshot")
        pos_f = _Positions(_rng(self.seed, "fewshot", "pos"))
        for s in parts.few_species:
            cand = []
            for p in (q for q in ps if q.species == s):
                cand += [
                    b.value(p, rng_f, True),
                    b.mc_species(p, rng_f, pos_f, self.pool_train),
                    b.mc_condition(p, rng_f, pos_f),
                    b.inference(p, rng_f),
                ]
            cand = self.filtered([c for c in cand if c], f"train_fewshot_{s}")
            k = parts.few_species_pairs[s]
            few_sp_items += [cand[i] for i in sorted(rng_f.permutation(len(cand))[:k])]
        # few-shot kind: judgment pairs about regular train plants
        jc = [b.judgment(p, rng_f, bool(rng_f.integers(2))) for p in self.regular(ps)]
        jc = self.filtered([c for c in jc if c], "train_fewshot_kind")
        few_kind_items = [jc[i] for i in sorted(rng_f.permutation(len(jc))[: parts.few_kind_pairs])]
        n_regular = max(0, n_train - len(few_sp_items) - len(few_kind_items))
        train = self.select(train_c, n_regular, "train") + few_sp_items + few_kind_items
        rng_s = _rng(self.seed, "train", "shuffle")
        return [train[i] for i in rng_s.permutation(len(train))], few_sp_items + few_kind_items

    def val(self, ps: list, n_val: int) -> list:
        """Return the validation pairs: regular only, filtered and selected like train's."""
        return self.select(self.filtered(self.candidates(self.regular(ps), "val"), "val"), n_val, "val")

    def test(self, ps: list) -> list:
        """Return the test items: every part, unfiltered, ground-truth labels, each with its
        reference answer's check as ``reference_check``."""
        b = self.b
        rng_t = _rng(self.seed, "test", "cand")
        pos_t = _Positions(_rng(self.seed, "test", "pos"))
        drawn: list[dict | None] = []  # None: a draw that found no item
        for p in ps:
            names = [f for f in TRUTH_FIELDS if p.values.get(f) is not None and p.truth.get(f) is not None]
            for i in rng_t.permutation(len(names))[: TEST_PER_PLANT["value"]]:
                drawn.append(b.value(p, rng_t, bool(rng_t.integers(2)), name=names[i]))
            for _ in range(TEST_PER_PLANT["judgment"]):
                drawn.append(b.judgment(p, rng_t, bool(rng_t.integers(2))))
            drawn += [b.mc_species(p, rng_t, pos_t, self.pool_test) for _ in range(TEST_PER_PLANT["mc_species"])]
            drawn += [b.mc_system(p, rng_t, pos_t) for _ in range(TEST_PER_PLANT["mc_system_type"])]
            drawn += [b.mc_condition(p, rng_t, pos_t) for _ in range(TEST_PER_PLANT["mc_condition"])]
            drawn += [b.inference(p, rng_t) for _ in range(TEST_PER_PLANT["inference"])]
        if len(ps) >= 2:
            for _ in range(TEST_COMPARE_GROUPS_PER_PLANT * len(ps)):
                n = int(rng_t.integers(2, min(4, len(ps)) + 1))
                drawn.append(b.compare([ps[i] for i in rng_t.permutation(len(ps))[:n]], rng_t))
        test: list[dict] = _dedupe([t for t in drawn if t])
        test_checks = [verify(it["answer"], it) for it in test]
        for it, r in zip(test, test_checks, strict=True):
            it["reference_check"] = r
        self.checks["test_reference_answers"] = tally(test_checks)
        return test


def _tag(train: list, val: list, test: list, parts: Parts, few_items: list) -> None:
    """Give every item its ``id``, ``split`` and ``part`` (few-shot train pairs are "fewshot")."""
    few_ids = {id(it) for it in few_items}
    for split, items in (("train", train), ("val", val), ("test", test)):
        for i, it in enumerate(items):
            it["id"] = f"{split}-{i:05d}"
            it["split"] = split
            it["part"] = "regular" if split != "test" else _part(it, parts)
            if split == "train" and id(it) in few_ids:
                it["part"] = "fewshot"


def _extra_species() -> list:
    return list(SPECIES)
