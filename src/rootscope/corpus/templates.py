"""Questions and Evidence-First answers, seven kinds, several phrasings each.

Every answer has three parts, always in this order (the paper's Evidence-First format):

    Evidence: <label> [[field]] (<level>), ...
    Reasoning: <sentences; comparisons as [[a]] > [[b]]; levels as [[field]] (<level>)>
    Answer: <conclusion>

Conclusions by kind: ``value`` -> a reference ("Answer: [[max_depth]]"), ``judgment`` ->
"True"/"False", ``mc_*`` -> an option letter, ``compare`` -> "plant k", ``inference`` ->
one of ``CONCLUSIONS`` (e.g. "water deficit (drought)"). Answers contain no digits but
inside references and plant names, so every number in a rendered answer is a measured
value (``render``) and every claim is checkable (``verify``).

Labels come from metadata and truth (species, system, condition, true trait values),
while the evidence cited is the extracted one. The answer is written *for the label*:
where the extracted evidence disagrees (a comparison that holds on the true values but
not on the measured ones, a condition whose signature the measured plant does not
show) the answer states something false about its evidence, and the verifier rejects
it instead of teaching a contradiction.

Condition signatures (``SIGNATURES``) are the literature directions the simulator's
growth conditions follow (simulation/conditions.py), read as levels against the
plant's reference: drought -> deep, steep axial roots, little shallow length and few
shallow laterals (Lynch 2013, "steep, cheap and deep"); nitrogen deficit -> long axial
roots, fewer laterals, thinner roots (Gruber et al. 2013); phosphorus deficit ->
shallow, wide, many long flat laterals (topsoil foraging, Lynch & Brown 2001);
compaction -> short, thick, tortuous roots (Bengough et al. 2011).
"""

from __future__ import annotations

from .evidence import LEVELS
from .fields import FIELD_BY_NAME

KINDS = ("value", "judgment", "mc_species", "mc_system_type", "mc_condition", "compare", "inference")
LETTERS = "ABCDE"

# --------------------------------------------------------------------------- phrasings

VALUE_Q = (
    "What is the {label}{of}?",
    "Report the {label}{of}.",
    "How large is the {label}{of}?",
    "Give the measured {label}{of}.",
    "What {label} did the skeleton measure{of}?",
    "State the {label}{of} with its unit.",
    "Tell me the {label}{of}.",
    "From the scan, what is the {label}{of}?",
    "Which value does the {label}{of} take?",
)
JUDGMENT_Q = {
    ">": (
        "Is the {label}{of} greater than {thr}?",
        "True or false: the {label}{of} exceeds {thr}.",
        "Is the measured {label}{of} above {thr}?",
        "Check whether the {label}{of} is more than {thr}. True or false?",
        "Would you say the {label}{of} is larger than {thr}? Answer True or False.",
        "Decide: {label}{of} > {thr}?",
        "Is it true that the {label}{of} is higher than {thr}?",
        "Does the {label}{of} go beyond {thr}? Reply True or False.",
    ),
    "<": (
        "Is the {label}{of} less than {thr}?",
        "True or false: the {label}{of} is below {thr}.",
        "Is the measured {label}{of} under {thr}?",
        "Check whether the {label}{of} is smaller than {thr}. True or false?",
        "Would you say the {label}{of} stays below {thr}? Answer True or False.",
        "Decide: {label}{of} < {thr}?",
        "Is it true that the {label}{of} is lower than {thr}?",
        "Does the {label}{of} fall short of {thr}? Reply True or False.",
    ),
}
SPECIES_Q = (
    "Which species is this root system most likely from?",
    "Identify the species of this plant.",
    "Which plant species do these roots belong to?",
    "Based on the evidence, which species is this?",
    "The scan comes from one of the species below. Which one?",
    "What species grew this root system?",
    "Choose the most likely species for this root system.",
    "Which of these species matches the measured roots?",
)
SYSTEM_Q = (
    "What type of root system is this?",
    "Which root system type does this plant have?",
    "Classify this root system by its architecture.",
    "Is this a tap root system, a fibrous one, or another type?",
    "Which architecture best describes these roots?",
    "Based on the evidence, what kind of root system did the scan capture?",
    "Choose the root system type of this plant.",
    "How would you classify the structure of this root system?",
)
CONDITION_Q = (
    "Under which growth condition was this plant most likely grown?",
    "Which growing condition best explains this root system?",
    "What growth condition do these roots point to?",
    "Identify the most likely growth condition of this plant.",
    "Which treatment did this plant most likely receive?",
    "Given the evidence, which condition was the plant grown under?",
    "Choose the condition that fits this root morphology best.",
    "Which of these environments shaped this root system?",
)
COMPARE_Q = (
    "Which plant has {sup}?",
    "Among these plants, which one has {sup}?",
    "Compare the plants: which has {sup}?",
    "Which of the {n} plants shows {sup}?",
    "Looking at all plants, which one has {sup}?",
    "Of the plants given, which has {sup}?",
    "Which root system has {sup}?",
    "Rank the plants by {label}: which one has {sup}?",
)
INFERENCE_Q = (
    (
        "What does the morphology of this root system suggest about the soil water, nutrients "
        "or structure it grew in, and why?"
    ),
    "What can you infer about the growing environment from these roots?",
    "Does this root system show signs of water, nutrient or soil stress? Explain.",
    "Interpret this morphology: what environment does it suggest?",
    "Which environmental factor does this root architecture point to, and why?",
    "What does the shape of these roots tell us about the soil?",
    "Explain what the evidence suggests about the conditions this plant grew in.",
    "From the evidence, what stress (if any) did this root system experience?",
)

#: superlatives of compare questions: field -> (max phrase, min phrase)
SUPERLATIVES = {
    "root_count": ("the most roots", "the fewest roots"),
    "total_length": ("the greatest total root length", "the smallest total root length"),
    "longest_root_length": ("the longest single root", "the smallest longest-root length"),
    "depth": ("the longest base-to-tip path", "the shortest base-to-tip path"),
    "max_depth": ("the deepest root system", "the shallowest root system"),
    "width": ("the widest root system", "the narrowest root system"),
    "mean_branching_angle_deg": ("the widest mean branching angle", "the narrowest mean branching angle"),
    "root_density": ("the highest root density", "the lowest root density"),
    "mean_radius": ("the thickest roots", "the thinnest roots"),
    "convex_hull_volume": ("the largest convex hull volume", "the smallest convex hull volume"),
    "count_order_2": ("the most second-order roots", "the fewest second-order roots"),
}

DEFINITIONS = {
    "root_count": "the number of visible roots in the extracted skeleton, one per tip",
    "total_length": "the summed length of all root centre lines",
    "longest_root_length": "the length of the longest single root of the decomposition",
    "depth": "the longest path from the base to a root tip along the skeleton",
    "max_depth": "the vertical extent of the root system",
    "width": "the largest horizontal extent of the root system",
    "mean_branching_angle_deg": "the mean angle between a parent root and its laterals at branching",
    "root_density": "the total length per volume of the bounding box of the roots",
    "mean_radius": "the length-weighted mean radius of the roots",
    "convex_hull_volume": "the volume of the convex hull of the root centre lines",
    "count_order_1": "the number of roots that start at the base",
    "count_order_2": "the number of laterals on first-order roots",
    "count_order_3": "the number of laterals on second-order roots",
    "count_order_4": "the number of roots of fourth and higher order",
}

SYSTEM_OPTIONS = {
    "tap": "tap root system (one dominant primary root with laterals)",
    "fibrous": "fibrous root system (many seminal and crown roots of similar size)",
    "heart": "heart root system (several strong oblique roots)",
    "plate": "plate root system (flat, shallow horizontal roots)",
    "adventitious": "adventitious root system (roots from stem cuttings, no seed root)",
}
SYSTEM_DISTRACTORS = ("heart", "plate", "adventitious")

CONDITION_OPTIONS = {
    "control": "control (well watered, fertilised, loose soil)",
    "drought": "drought (water deficit)",
    "nitrogen_deficit": "nitrogen deficiency",
    "phosphorus_deficit": "phosphorus deficiency",
    "compaction": "soil compaction",
}
CONCLUSIONS = {
    "control": "no stress signature (consistent with control conditions)",
    "drought": "water deficit (drought)",
    "nitrogen_deficit": "nitrogen deficiency",
    "phosphorus_deficit": "phosphorus deficiency",
    "compaction": "soil compaction (mechanical impedance)",
}
#: keywords that identify a condition in a free-text conclusion
CONCLUSION_KEYWORDS = {
    "drought": ("drought", "water deficit", "water stress"),
    "nitrogen_deficit": ("nitrogen",),
    "phosphorus_deficit": ("phosphorus", "phosphate"),
    "compaction": ("compact", "impedance"),
    "control": ("no stress", "control"),
}
RATIONALE = {
    "drought": "Under water deficit plants invest in steep axial roots that reach deep, wet "
    "soil and spend few laterals in the dry topsoil (steep, cheap and deep).",
    "nitrogen_deficit": "Under nitrogen deficiency axial roots elongate to forage for mobile "
    "nitrate while lateral branching drops and roots get thinner.",
    "phosphorus_deficit": "Phosphate is immobile and enriched in the topsoil, so phosphorus-"
    "starved plants forage there: shallow, wide systems with many long, "
    "flat laterals.",
    "compaction": "Mechanical impedance slows elongation, thickens roots and deflects them, "
    "giving short, thick and tortuous roots.",
    "control": "None of the stress signatures stands out: the indicators stay in their usual range for the reference.",
}

#: condition -> {field: expected direction against the reference (+1 higher, -1 lower)}
SIGNATURES = {
    "drought": {
        "max_depth": +1,
        "axial_angle_deg": -1,
        "length_share_upper": -1,
        "branching_density_upper": -1,
        "longest_root_length": +1,
        "length_share_lower": +1,
    },
    "nitrogen_deficit": {
        "longest_root_length": +1,
        "depth": +1,
        "root_count": -1,
        "lateral_length_share": -1,
        "branching_density_middle": -1,
        "mean_radius": -1,
    },
    "phosphorus_deficit": {
        "max_depth": -1,
        "length_share_upper": +1,
        "root_count": +1,
        "spread_ratio": +1,
        "lateral_length_share": +1,
        "axial_angle_deg": +1,
        "branching_density_upper": +1,
    },
    "compaction": {"total_length": -1, "longest_root_length": -1, "max_depth": -1, "mean_radius": +1, "tortuosity": +1},
}
CONTROL_FIELDS = tuple(dict.fromkeys(f for s in SIGNATURES.values() for f in s))

#: phrases for a field seen higher (+1) or lower (-1) than its reference
DIRECTION_PHRASES = {
    "max_depth": ("the roots reach deep", "the system stays shallow"),
    "axial_angle_deg": ("the axial roots grow at flat angles", "the axial roots grow steeply"),
    "length_share_upper": ("root length concentrates in the topsoil", "little root length stays in the topsoil"),
    "length_share_lower": ("much root length lies in the lowest third", "little length reaches the lowest third"),
    "branching_density_upper": ("shallow laterals are dense", "few laterals branch in the topsoil"),
    "branching_density_middle": ("branching is dense", "branching is sparse"),
    "longest_root_length": ("the longest root is long", "even the longest root is short"),
    "depth": ("the base-to-tip paths are long", "the base-to-tip paths are short"),
    "root_count": ("there are many roots", "there are few roots"),
    "lateral_length_share": ("laterals carry much of the length", "laterals carry little of the length"),
    "mean_radius": ("the roots are thick", "the roots are thin"),
    "spread_ratio": ("the system is wide for its depth", "the system is narrow for its depth"),
    "total_length": ("the total length is large", "the total length is small"),
    "tortuosity": ("the roots are tortuous", "the roots are straight"),
}

#: how a species or root-system answer's reasoning names its class (``class_answer``)
PROFILE_HEAD = "these levels are consistent with the profile of "

SYSTEM_RATIONALE = {
    "tap": "a tap root system grows one dominant primary root from the seed, with laterals on it",
    "fibrous": "a fibrous system grows many seminal and crown roots of similar size from the base",
}


# --------------------------------------------------------------------------- helpers


def ref(name: str, plant: int | None = None) -> str:
    """Return the reference token of a field (of plant k when ``plant`` is given)."""
    return f"[[plant_{plant}.{name}]]" if plant else f"[[{name}]]"


def cite(name: str, level: str | None, plant: int | None = None, label: bool = True) -> str:
    """Return "<label> [[name]] (<level>)"."""
    s = ref(name, plant) + (f" ({level})" if level else "")
    return f"{FIELD_BY_NAME[name].label} {s}" if label else s


def evidence_line(cites: list) -> str:
    return "Evidence: " + ", ".join(cites) + "."


def _of(plant: int | None) -> str:
    return f" of plant {plant}" if plant else " of this plant"


def consistent_direction(level: str | None, direction: int) -> int:
    """Return +1 when the level lies on the expected side of typical, -1 opposite, 0 else."""
    if level is None:
        return 0
    d = LEVELS.index(level) - 2
    if d == 0:
        return 0
    return 1 if (d > 0) == (direction > 0) else -1


def consistent_index(level: str | None, expected: int) -> int:
    """Return +1 within one level of the expected, -1 two or more away, 0 unknown."""
    if level is None:
        return 0
    return 1 if abs(LEVELS.index(level) - expected) <= 1 else -1


def options_with_answer(correct: str, distractors: list, position: int) -> list:
    """Return the options with ``correct`` at ``position`` (distractors keep their order)."""
    opts = list(distractors)
    opts.insert(position, correct)
    return opts


# --------------------------------------------------------------------------- answers


def value_answer(fields: dict, name: str, plant: int | None) -> str:
    e = fields[name]
    return (
        evidence_line([cite(name, e["level"], plant)])
        + "\n"
        + f"Reasoning: the {FIELD_BY_NAME[name].label} is {DEFINITIONS.get(name, 'the measured value')}, "
        f"read from the extracted skeleton.\n" + f"Answer: {ref(name, plant)}"
    )


def judgment_answer(fields: dict, name: str, op: str, truth_holds: bool, plant: int | None) -> str:
    """The answer that concludes the label ``truth_holds`` (true value op threshold)."""
    e = fields[name]
    r = ref(name, plant)
    stated = op if truth_holds else {">": "<", "<": ">"}[op]
    word = {">": "above", "<": "below"}[stated]
    return (
        evidence_line([cite(name, e["level"], plant)])
        + "\n"
        + f"Reasoning: {r} {stated} [[threshold]], so the {FIELD_BY_NAME[name].label} is {word} "
        f"the threshold.\n" + f"Answer: {'True' if truth_holds else 'False'}"
    )


def compare_answer(plants: list, name: str, direction: str, true_order: list) -> str:
    """``true_order``: plant indices sorted by the true value, the answer (extreme) first."""
    cites = [f"plant {k} {ref(name, k)} ({plants[k - 1]['fields'][name]['level']})" for k in sorted(true_order)]
    cites[0] = f"{FIELD_BY_NAME[name].label} of {cites[0]}"
    op = " > " if direction == "max" else " < "
    chain = op.join(ref(name, k) for k in true_order)
    sup = SUPERLATIVES[name][0 if direction == "max" else 1]
    return (
        evidence_line(cites)
        + "\n"
        + f"Reasoning: {chain}, so plant {true_order[0]} has {sup}.\n"
        + f"Answer: plant {true_order[0]}"
    )


def _profile_cites(fields: dict, profile: dict, k: int = 3) -> list:
    """Fields to cite for a class profile: consistent, most distinctive first."""
    scored = []
    for name, exp in profile.items():
        lvl = fields.get(name, {}).get("level")
        if lvl is None:
            continue
        scored.append((consistent_index(lvl, exp), abs(exp - 2), name))
    good = sorted([s for s in scored if s[0] > 0], key=lambda s: (-s[1], FIELD_NAMES_INDEX[s[2]]))
    if good:
        return [s[2] for s in good[:k]]
    bad = sorted(scored, key=lambda s: (-s[1], FIELD_NAMES_INDEX[s[2]]))
    return [s[2] for s in bad[:2]]


FIELD_NAMES_INDEX = {n: i for i, n in enumerate(FIELD_BY_NAME)}


def class_answer(
    fields: dict,
    profile: dict,
    class_label: str,
    letter: str,
    rationale: str | None = None,
    fallback: tuple = ("root_count", "total_length"),
) -> str:
    """MC answer for a class with an index profile (species, system type)."""
    names = _profile_cites(fields, profile) if profile else []
    if not names:
        names = [n for n in fallback if fields.get(n, {}).get("level")]
    cites = [cite(n, fields[n]["level"]) for n in names]
    typical = ", ".join(f"{FIELD_BY_NAME[n].label} typically {LEVELS[profile[n]]}" for n in names if n in profile)
    if profile:
        reason = f"{PROFILE_HEAD}{class_label}" + (f": {typical}." if typical else ".")
    else:  # no reference profile (an unseen class): the levels are all there is
        reason = f"of the options, {class_label} fits these levels best."
    if rationale:
        reason = f"{reason} Also, {rationale}."
    return evidence_line(cites) + "\n" + f"Reasoning: {reason}\n" + f"Answer: {letter}"


def _signature_cites(fields: dict, condition: str, k: int = 3) -> list:
    if condition == "control":
        ok = [n for n in CONTROL_FIELDS if fields.get(n, {}).get("level") in ("low", "typical", "high")]
        ok.sort(key=lambda n: (fields[n]["level"] != "typical", FIELD_NAMES_INDEX[n]))
        return ok[:k] or list(CONTROL_FIELDS[:2])
    sig = SIGNATURES[condition]
    scored = [
        (
            consistent_direction(fields.get(n, {}).get("level"), d),
            abs(LEVELS.index(fields[n]["level"]) - 2) if fields.get(n, {}).get("level") else 0,
            n,
        )
        for n, d in sig.items()
    ]
    good = sorted([s for s in scored if s[0] > 0], key=lambda s: (-s[1], FIELD_NAMES_INDEX[s[2]]))
    if good:
        return [s[2] for s in good[:k]]
    return [n for n in sig][:2]


def condition_reasoning(fields: dict, condition: str) -> tuple:
    """Return (cited fields, reasoning sentence) for a condition from the plant's levels."""
    names = _signature_cites(fields, condition)
    parts = []
    for n in names:
        lvl = fields.get(n, {}).get("level")
        side = LEVELS.index(lvl) - 2 if lvl else 0
        if condition == "control" or side == 0:
            parts.append(f"the {FIELD_BY_NAME[n].label} {ref(n)} ({lvl}) is in the usual range")
            continue
        phrase = DIRECTION_PHRASES[n][0 if side > 0 else 1]
        parts.append(f"{phrase}, with {FIELD_BY_NAME[n].label} {ref(n)} ({lvl})")
    text = "; ".join(parts)
    return names, f"{text[0].upper()}{text[1:]}. {RATIONALE[condition]}"


def condition_answer(fields: dict, condition: str, letter: str) -> str:
    names, reason = condition_reasoning(fields, condition)
    cites = [cite(n, fields[n]["level"]) for n in names]
    return evidence_line(cites) + "\n" + f"Reasoning: {reason}\n" + f"Answer: {letter}"


def inference_answer(fields: dict, condition: str) -> str:
    names, reason = condition_reasoning(fields, condition)
    cites = [cite(n, fields[n]["level"]) for n in names]
    return evidence_line(cites) + "\n" + f"Reasoning: {reason}\n" + f"Answer: {CONCLUSIONS[condition]}"


def condition_profile(condition: str) -> dict:
    """The verifier's profile of a condition (see ``verify``)."""
    if condition == "control":
        return {"type": "control", "fields": {n: 2 for n in CONTROL_FIELDS}}
    return {"type": "direction", "fields": dict(SIGNATURES[condition])}


# --------------------------------------------------------------------------- reads

#: the read an answer of each kind cites (``cite_read``)
KIND_READ = {
    "value": "value_read",
    "mc_species": "species_read",
    "mc_system_type": "system_read",
    "mc_condition": "condition_read",
    "inference": "condition_read",
    "judgment": "threshold_read",
    "compare": "compare_read",
}
READ_LABELS = {
    "value_read": "value read",
    "species_read": "species read",
    "system_read": "root-system read",
    "condition_read": "condition read",
    "threshold_read": "threshold read",
    "compare_read": "comparison read",
    "class_read": "class read",
}


def read_top_words(read: dict) -> str:
    """Return how a reasoning names a read's likeliest entry: "(B) Lupinus albus", "True"."""
    e = read["ranked"][0]
    return (f"({e['letter']}) " if e.get("letter") else "") + str(e["label"])


def cite_read(answer: str, name: str, read: dict | None) -> str:
    """Return the answer citing the read ``name`` first in its Evidence line, and its
    Reasoning opening with what the read ranks first (nothing changes without the read)."""
    if read is None:
        return answer
    if read["what"] == "value":
        return _value_with_read(answer, name, read)
    lines = answer.split("\n")
    label = READ_LABELS[name]
    for i, line in enumerate(lines):
        if line.startswith("Evidence: "):
            lines[i] = f"Evidence: {label} [[{name}]], " + line[len("Evidence: ") :]
        elif line.startswith("Reasoning: "):
            rest = line[len("Reasoning: ") :]
            lines[i] = f"Reasoning: the {label} ranks {read_top_words(read)} first; " + rest[:1].lower() + rest[1:]
    return "\n".join(lines)


def _value_with_read(answer: str, name: str, read: dict) -> str:
    """A value answer that concludes with the value read (the measurement corrected for the
    skeleton's typical error) and says it measured the field."""
    field_ref = ref(read["field"], read.get("plant"))
    lines = answer.split("\n")
    for i, line in enumerate(lines):
        if line.startswith("Evidence: "):
            lines[i] = line.rstrip(".") + f", {READ_LABELS[name]} [[{name}]]."
        elif line.startswith("Reasoning: "):
            lines[i] = (
                line + f" The skeleton measured {field_ref}; corrected for its typical error on such "
                f"plants, the {READ_LABELS[name]} estimates [[{name}]]."
            )
        elif line.startswith("Answer: "):
            lines[i] = f"Answer: [[{name}]]"
    return "\n".join(lines)
