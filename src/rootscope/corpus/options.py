"""The answer the corpus would write for each option of a multiple-choice item.

Evaluation harnesses score a multiple-choice question by the likelihood of each option's
whole continuation, not of a letter after the model's own reasoning. For an Evidence-First
model the continuation of an option is the answer the corpus writes when that option is
right: the evidence its class profile (species, root system type) or stress signature
(growth condition) cites, the reasoning, then the letter. ``OptionAnswers`` builds those
answers from what the question and its evidence hold and the class profiles of the
reference population; it never looks at the item's answer or label of the right option.

Class profiles (``class_profiles``) are what ``CorpusBuilder`` writes into species and
system answers: per field, the median level of the class's reference plants against the
population of all reference plants, where that median is not "typical". They are
computed here from the corpus' ``reference.json``, which holds exactly those plants'
values.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable

import numpy as np

from . import templates as T
from .evidence import FIELD_NAMES, LEVELS, ReferenceSet

#: kinds whose options ``OptionAnswers`` can write
OPTION_KINDS = ("mc_species", "mc_system_type", "mc_condition", "judgment")
#: the plant count that ``build_references`` appends to a species' label
_TRAIN_PLANTS = re.compile(r" \(\d+ train plants\)$")


def level_profile(indices: dict) -> dict:
    """Return a class profile from {field: level indices of the class's plants}.

    A field is in the profile when at least 3 plants have a level there and their median
    level (rounded half up) is not "typical"; its value is that level index.
    """
    prof = {}
    for f, idx in indices.items():
        if len(idx) >= 3:
            med = math.floor(float(np.median(idx)) + 0.5)
            if abs(med - 2) >= 1:
                prof[f] = med
    return prof


def class_profiles(refs: ReferenceSet, system_of: Callable[[str], str | None]) -> dict:
    """Return {"species": {key: profile}, "system": {key: profile}} from reference values.

    Each species' reference values are levelled against the global reference; a root
    system type pools the species that ``system_of`` assigns to it.
    """
    g = refs.global_ref
    by_species = {}
    for key, ref in refs.species.items():
        by_species[key] = {f: [LEVELS.index(g.level(f, float(v))) for v in ref.values.get(f, [])]
                           for f in FIELD_NAMES}
    systems: dict = {}
    for key, idx in by_species.items():
        s = system_of(key)
        if s is None:
            continue
        pool = systems.setdefault(s, {f: [] for f in FIELD_NAMES})
        for f in FIELD_NAMES:
            pool[f].extend(idx[f])
    return {"species": {k: level_profile(v) for k, v in by_species.items()},
            "system": {k: level_profile(v) for k, v in systems.items()}}


def simulated_system(species: str) -> str | None:
    """The root system type of a simulated species (None for a species rootscope does not know)."""
    from ..simulation.species import SPECIES

    s = SPECIES.get(species)
    return s.system if s is not None else None


def species_label(key: str) -> str:
    """How the corpus names a species in its options: "Zea mays (maize)"."""
    from ..simulation.species import SPECIES

    s = SPECIES.get(key)
    return f"{s.name} ({s.common_name})" if s is not None else key.replace("_", " ")


class OptionAnswers:
    """Writes each option's answer for the MC items of one corpus (see the module docstring).

    ``profiles`` are the corpus' own (``reference.json`` records them since they were
    added); without them they are computed from the reference values
    (``class_profiles``), which gives the corpus' profiles when every species has a
    reference population of its own (``MIN_SPECIES_REFERENCE`` train plants), as in
    the ``benchmark`` preset's corpus.
    """

    def __init__(self, refs: ReferenceSet, profiles: dict | None = None,
                 system_of: Callable[[str], str | None] = simulated_system):
        if profiles is None:
            profiles = class_profiles(refs, system_of)
        self.species = {}
        for k, p in profiles["species"].items():
            # an option names a species as the data set does (the reference's label
            # without its plant count), or for a simulated species as rootscope does
            if k in refs.species:
                self.species[_TRAIN_PLANTS.sub("", refs.species[k].label)] = p
            self.species.setdefault(species_label(k), p)
        self.system = {T.SYSTEM_OPTIONS[k]: (k, p) for k, p in profiles["system"].items()
                       if k in T.SYSTEM_OPTIONS}
        self.condition = {text: key for key, text in T.CONDITION_OPTIONS.items()}

    @classmethod
    def from_reference_json(cls, path) -> OptionAnswers:
        """Return the option writer of a corpus from its ``reference.json``."""
        import json
        from pathlib import Path

        from ..errors import RootscopeError

        path = Path(path)
        try:
            d = json.loads(path.read_text())
            refs = ReferenceSet.from_dict(d)
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise RootscopeError(f"{path}: not a corpus reference file ({e})") from e
        return cls(refs, d.get("profiles"))

    def __call__(self, item: dict) -> list | None:
        """Return one answer per choice of ``item`` (options in order, or True then False),
        None for a kind or an option that has no corpus answer, and for an item without
        evidence (the ``no_evidence`` ablation): an answer cites the evidence it is given."""
        kind = item["kind"]
        if kind not in OPTION_KINDS or len(item.get("plants", [])) != 1:
            return None
        fields = item["plants"][0].get("fields")
        if not fields:
            return None
        if kind == "judgment":
            th = item.get("threshold") or {}
            name, op = th.get("field"), th.get("op")
            if name not in fields or op not in (">", "<"):
                return None
            return [T.judgment_answer(fields, name, op, holds, None) for holds in (True, False)]
        out = []
        for i, text in enumerate(item.get("options") or []):
            letter = T.LETTERS[i]
            if kind == "mc_species":
                # a species without a reference profile is answered as the corpus does
                # for an unseen class: from the levels alone
                out.append(T.class_answer(fields, self.species.get(text, {}), text, letter))
            elif kind == "mc_system_type":
                key, prof = self.system.get(text, (None, {}))
                label = f"a {key} root system" if key else text
                out.append(T.class_answer(fields, prof, label, letter,
                                          rationale=T.SYSTEM_RATIONALE.get(key)))
            else:
                if text not in self.condition:
                    return None
                out.append(T.condition_answer(fields, self.condition[text], letter))
        return out or None
