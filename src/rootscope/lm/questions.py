"""Reading a chat question: its options, its field, threshold, topic and kind.

Everything here is deterministic text matching on tables of phrases (data, below),
standard library only. What a question is understood to ask feeds the prompt and the
calibrated reads (the probability of a class, of a threshold, of the extreme plant).

Public functions (one line each; details in their docstrings):

- ``split_options(question)`` -> (question, options or None): cuts ``A) ... B) ...`` off.
- ``field_mention(text)`` -> (field name or None, (start, end)): the field a question is
  about, from ``FIELD_PHRASES`` (labels, names and a plant scientist's synonyms).
- ``comparison_of(text)`` -> ">", "<" or None: the comparison a question states.
- ``superlative_of(text)`` -> "max", "min" or None: the extreme a comparison asks for.
- ``parse_threshold(question, units)`` -> {"value", "kind", "field", "op"} or None.
- ``option_classes(options)`` -> (what, keys): what the options denote ("species",
  "system", "condition", "boolean" or None) and each option's class key.
- ``question_topic(text)`` -> "species", "system_type", "condition" or None.
- ``guess_kind(question, n_plants, options, threshold)`` -> the item kind: a corpus kind
  (``value``, ``judgment``, ``mc_species``, ``mc_system_type``, ``mc_condition``,
  ``mc_choice``, ``compare``, ``inference``) or ``level`` (a field's level against the
  reference: "Is this root system deep?").
- ``corpus_kind(kind, question)`` -> the corpus kind the model and the verifier read
  for a guessed kind (``level`` -> ``judgment`` for a yes/no question, else ``value``).
- ``read_question(question, n_plants, units)`` -> all of the above in one dict.

How a field is found (``field_mention``), best match first:

1. a reference ``[[max_depth]]`` / ``[[plant_2.max_depth]]`` or a field name written as
   an identifier (``max_depth``, ``count_order_2``);
2. a soil zone (``ZONE_PHRASES``: "topsoil", "upper third", "subsoil", ...): the zone's
   branching density when the text speaks of branching or laterals
   (``BRANCHING_WORDS``), else the zone's length share;
3. a phrase of ``FIELD_PHRASES`` (with every field's label, its name in words and the
   ``SUPERLATIVES`` phrases of the corpus added), the longest match first, the earliest
   of equally long ones; the counts by order (``OBJECT_FIELDS``: "laterals", "seminal
   roots") rank below the other fields, whose phrases name a measure ("What is the
   diameter of the seminal roots?" is about the radius).

Phrase syntax (``FIELD_PHRASES``, ``ZONE_PHRASES``, the class tables): case-insensitive
whole words; a space or hyphen matches any run of spaces and hyphens ("second order"
matches "second-order"); a word ending in "s" also matches without it ("branching
angles" matches "branching angle") and the last word may take a plural ("root counts");
``*`` ends a prefix ("compact*" matches "compaction", "compacted"); a leading ``#``
stands for a number ("# roots" finds the field in "more than 50 roots" and the span is
"roots" alone, so the number stays for the threshold).

Notes and limits: "diameter" routes to ``mean_radius`` without halving a threshold (the
field is a radius; a diameter threshold is read as given). "root angle" / "growth
angle" / "steep" mean the axial roots' angle from vertical (``axial_angle_deg``), while
"angle" / "branching angle" mean the branching angle. A bare "branching" (no third
named) is ``branching_density_middle``, the field the corpus reads as "branching is
dense / sparse" (``templates.DIRECTION_PHRASES``).
"""

from __future__ import annotations

import re
from functools import cache

from ..corpus.fields import FIELD_BY_NAME, FIELDS, unit_factor
from ..corpus.templates import (
    CONCLUSION_KEYWORDS,
    CONDITION_OPTIONS,
    LETTERS,
    SUPERLATIVES,
    SYSTEM_OPTIONS,
)
from ..simulation.species import SPECIES

# =========================================================================== data

#: field -> phrases a question may name it by (see the module for the syntax). Every
#: field's label, its name in words (``max depth``) and its SUPERLATIVES phrases (without
#: "the") are added to these; the length shares and branching densities of the thirds
#: come from ``ZONE_PHRASES``.
FIELD_PHRASES: dict = {
    "root_count": (
        "root count",
        "roots count",
        "number of roots",
        "how many roots",
        "root number",
        "number of root tips",
        "root tips",
        "how many tips",
        "tip count",
        "count the roots",
        "many roots",
        "few roots",
        "more roots",
        "fewer roots",
        "most roots",
        "fewest roots",
        "lots of roots",
        "total number of roots",
        "# roots",
        "# root tips",
    ),
    "total_length": (
        "total length",
        "total root length",
        "root length",
        "how much root",
        "length of all roots",
        "length of the roots",
        "cumulative root length",
        "summed root length",
        "overall root length",
        "combined root length",
        "how long",
        "long roots",
        "short roots",
        "longer roots",
        "shorter roots",
        "how big",
        "root system size",
        "size of the root system",
        "bigger root system",
        "smaller root system",
        "larger root system",
    ),
    "longest_root_length": (
        "longest root",
        "longest roots",
        "longest single root",
        "length of the longest root",
        "longest-root length",
        "tap root length",
        "taproot length",
        "length of the tap root",
        "length of the taproot",
        "primary root length",
        "length of the primary root",
        "main root",
        "main root length",
        "the primary root",
        "the tap root",
        "the taproot",
    ),
    "depth": (
        "hierarchical depth",
        "base-to-tip path",
        "base-to-tip paths",
        "base to tip",
        "path from the base",
        "longest path",
        "path length",
        "topological depth",
    ),
    "max_depth": (
        "maximum depth",
        "max depth",
        "rooting depth",
        "root depth",
        "depth",
        "deep",
        "deeper",
        "deepest",
        "how deep",
        "how far down",
        "vertical extent",
        "vertical reach",
        "shallow",
        "shallower",
        "shallowest",
        "reach deep",
        "depth reached",
        "root penetration",
        "penetrate",
        "deep-rooted",
        "shallow-rooted",
        "deep rooting",
        "shallow rooting",
        "deeply",
        "root* below",
        "reach* below",
        "grow* below",
        "go* below",
        "extend* below",
        "root* deeper",
    ),
    "width": (
        "horizontal width",
        "width",
        "wide",
        "wider",
        "widest",
        "spread",
        "horizontal spread",
        "lateral spread",
        "lateral extent",
        "horizontal extent",
        "narrow",
        "narrower",
        "narrowest",
        "breadth",
        "broad",
        "how far out",
        "how far sideways",
        "root system diameter",
        "diameter of the root system",
        "how wide",
        "horizontally",
        "horizontal span",
    ),
    "mean_branching_angle_deg": (
        "mean branching angle",
        "branching angles",
        "branch angles",
        "insertion angles",
        "lateral angles",
        "emergence angles",
        "angles",
        "angle between parent and lateral",
    ),
    "root_density": (
        "root density",
        "density",
        "root length density",
        "dense",
        "denser",
        "densest",
        "sparse",
        "sparser",
        "sparsest",
        "how densely",
        "rld",
    ),
    "mean_radius": (
        "mean root radius",
        "radius",
        "radii",
        "root radius",
        "diameter",
        "root diameter",
        "thick",
        "thicker",
        "thickest",
        "thickness",
        "how thick",
        "thin",
        "thinner",
        "thinnest",
        "fine",
        "finer",
        "finest",
        "coarse",
        "coarser",
        "root width",
    ),
    "convex_hull_volume": (
        "convex hull volume",
        "convex hull",
        "hull",
        "volume",
        "soil volume",
        "explored volume",
        "volume explored",
        "how much soil",
        "space occupied",
    ),
    "count_order_1": (
        "first-order roots",
        "first order",
        "1st-order roots",
        "order-1 roots",
        "primary roots",
        "seminal roots",
        "seminal",
        "crown roots",
        "nodal roots",
        "basal roots",
        "axial roots",
        "brace roots",
        "roots from the base",
        "roots that start at the base",
    ),
    "count_order_2": (
        "second-order roots",
        "second order",
        "2nd-order roots",
        "order-2 roots",
        "laterals",
        "lateral roots",
        "secondary roots",
        "first-order laterals",
        "branch roots",
        "branches",
        "number of laterals",
        "how many laterals",
        "lateral root count",
        "lateral root number",
    ),
    "count_order_3": (
        "third-order roots",
        "third order",
        "3rd-order roots",
        "order-3 roots",
        "tertiary roots",
        "laterals of laterals",
        "second-order laterals",
        "sub-laterals",
        "sublaterals",
    ),
    "count_order_4": (
        "fourth-order roots",
        "fourth order",
        "4th-order roots",
        "order-4 roots",
        "higher-order roots",
        "quaternary roots",
        "fourth and higher order",
    ),
    "spread_ratio": (
        "width-to-depth ratio",
        "width to depth",
        "width/depth",
        "width:depth",
        "width-depth ratio",
        "ratio of width to depth",
        "aspect ratio",
        "spread ratio",
        "wide for its depth",
        "wider than it is deep",
        "deeper than it is wide",
        "narrow for its depth",
        "spread out than deep",
        "more spread than deep",
        "wider than deep",
    ),
    "branching_density_middle": (
        "branching density",
        "branching",
        "branched",
        "branchiness",
        "branching intensity",
        "branching frequency",
        "lateral density",
        "laterals per",
        "inter-branch distance",
        "interbranch distance",
        "spacing of laterals",
        "lateral spacing",
    ),
    "branching_density_upper": (
        "shallow laterals",
        "shallow branching",
    ),
    "branching_density_lower": (
        "deep laterals",
        "deep branching",
    ),
    "asymmetry": (
        "asymmetry index",
        "asymmetry",
        "asymmetric",
        "asymmetrical",
        "symmetry",
        "symmetric",
        "symmetrical",
        "lopsided",
        "one-sided",
    ),
    "tortuosity": (
        "tortuosity",
        "tortuous",
        "curvy",
        "curved",
        "curvature",
        "wavy",
        "winding",
        "sinuous",
        "straight",
        "straightness",
        "wiggly",
        "twisted",
        "crooked",
        "meandering",
    ),
    "axial_angle_deg": (
        "angle of first-order roots from vertical",
        "axial angles",
        "axial root angles",
        "root angles",
        "growth angles",
        "angle from vertical",
        "angle from the vertical",
        "angle to the vertical",
        "angles from vertical",
        "steep",
        "steeply",
        "steeper",
        "steepest",
        "steepness",
        "how steep",
        "flat angles",
        "shallow angles",
        "nodal root angles",
        "seminal root angles",
        "angle of the axial roots",
        "gravitropic",
    ),
    "lateral_length_share": (
        "length share in laterals",
        "lateral length share",
        "lateral root length",
        "length in laterals",
        "share of laterals",
        "length of the laterals",
        "laterals carry",
        "length is in laterals",
        "length is in the laterals",
        "length in the laterals",
    ),
}

#: soil thirds -> phrases; a zone names the zone's length share, or its branching density
#: when the text also has a ``BRANCHING_WORDS`` word
ZONE_PHRASES: dict = {
    "upper": (
        "upper third",
        "top third",
        "topsoil",
        "top soil",
        "upper part",
        "upper layers",
        "top layers",
        "upper soil",
        "surface layers",
        "near the surface",
        "upper zone",
        "upper half",
        "shallow soil",
        "shallow layers",
    ),
    "middle": (
        "middle third",
        "mid third",
        "middle part",
        "middle layers",
        "middle zone",
        "mid-depth",
        "intermediate depth",
    ),
    "lower": (
        "lower third",
        "bottom third",
        "lowest third",
        "lower part",
        "lower layers",
        "deep layers",
        "deep soil",
        "subsoil",
        "sub-soil",
        "bottom layers",
        "lower zone",
        "lower half",
    ),
}
BRANCHING_WORDS = ("branch*", "lateral*")

#: fields whose phrases only name a class of roots (their count is meant); they rank
#: below phrases of a measure
OBJECT_FIELDS = ("count_order_1", "count_order_2", "count_order_3", "count_order_4")

#: comparisons (earliest in the text wins; "not"/"no"/"n't" just before flips it).
#: "under" and "over" count only before a number ("grown under drought" is no comparison)
COMPARISON_PHRASES: dict = {
    ">": (
        "greater",
        "more",
        "exceed*",
        "above",
        "larger",
        "higher",
        "beyond",
        "at least",
        "bigger",
        "deeper",
        "longer",
        "wider",
        "thicker",
        "denser",
        "surpass*",
        "in excess of",
        "upwards of",
        "over #",
    ),
    "<": (
        "less",
        "below",
        "smaller",
        "lower",
        "fewer",
        "short of",
        "at most",
        "shallower",
        "shorter",
        "narrower",
        "thinner",
        "sparser",
        "up to",
        "under #",
    ),
}

#: superlatives -> direction ("steepest" is the smallest angle from vertical); the
#: comparatives count when no superlative is there ("Which plant is deeper?")
SUPERLATIVE_WORDS: dict = {
    "max": (
        "most",
        "largest",
        "deepest",
        "longest",
        "widest",
        "thickest",
        "highest",
        "greatest",
        "biggest",
        "densest",
        "flattest",
        "maximal",
    ),
    "min": (
        "fewest",
        "least",
        "smallest",
        "shallowest",
        "shortest",
        "narrowest",
        "thinnest",
        "lowest",
        "sparsest",
        "steepest",
        "minimal",
    ),
}
COMPARATIVE_WORDS: dict = {
    "max": (
        "more",
        "greater",
        "larger",
        "deeper",
        "longer",
        "wider",
        "thicker",
        "higher",
        "bigger",
        "denser",
        "flatter",
    ),
    "min": ("fewer", "less", "smaller", "shallower", "shorter", "narrower", "thinner", "lower", "sparser", "steeper"),
}

#: extra names of the species (beyond the scientific name, genus, "G. epithet" and the
#: common name of ``simulation.species.SPECIES``)
SPECIES_ALIASES: dict = {
    "zea_mays": ("corn",),
    "triticum_aestivum": ("bread wheat",),
    "hordeum_vulgare": ("barley",),
    "brassica_napus": ("rapeseed", "canola", "rape"),
    "glycine_max": ("soya", "soy", "soya bean", "soybeans"),
    "lupinus_albus": ("lupin", "lupine", "lupins"),
    "medicago_truncatula": ("medic", "barrel clover"),
    "pisum_sativum": ("garden pea", "peas"),
    "vicia_faba": ("broad bean", "fava bean", "faba", "field bean"),
    "crypsis_aculeata": ("pricklegrass", "crypsis"),
    "helianthus_annuus": ("sunflowers",),
    "daucus_carota": ("carrots",),
}

#: root-system type -> words (SYSTEM_OPTIONS keys; "monocot"/"dicot" from SPECIES' groups)
SYSTEM_WORDS: dict = {
    "tap": ("tap", "taproot*", "tap-root*", "allorhiz*", "legume*"),
    "fibrous": ("fibrous", "fibrous-root*", "homorhiz*", "cereal*"),
    "heart": ("heart",),
    "plate": ("plate",),
    "adventitious": ("adventitious",),
}

#: growth condition -> words (CONCLUSION_KEYWORDS and CONDITION_OPTIONS' words are added)
CONDITION_WORDS: dict = {
    "drought": (
        "drought*",
        "water deficit",
        "water stress",
        "water-stressed",
        "dry",
        "drier",
        "water-limited",
        "water limitation",
        "water limiting",
        "limited water",
        "water shortage",
        "low water",
        "deficit irrigation",
        "osmotic",
    ),
    "nitrogen_deficit": (
        "nitrogen",
        "nitrate",
        "n deficien*",
        "n deficit",
        "n-deficien*",
        "n limit*",
        "n starv*",
        "low n",
        "n stress",
        "n-starved",
    ),
    "phosphorus_deficit": (
        "phosphorus",
        "phosphate",
        "p deficien*",
        "p deficit",
        "p-deficien*",
        "low p",
        "p starv*",
        "p limit*",
        "pi starv*",
        "p stress",
        "p-starved",
    ),
    "compaction": (
        "compact*",
        "impedance",
        "hard soil",
        "dense soil",
        "high bulk density",
        "soil strength",
        "hardpan",
        "penetration resistance",
    ),
    "control": (
        "control*",
        "no stress",
        "unstressed",
        "non-stressed",
        "well watered",
        "well-watered",
        "optimal conditions",
        "normal conditions",
        "no treatment",
        "untreated",
    ),
}

BOOLEAN_WORDS: dict = {True: ("true", "yes"), False: ("false", "no")}

#: question topics: explicit cues (regular expressions) say the topic wherever they are;
#: ``WEAK_TOPIC_CUES`` (class names) count only in a question that names no field
TOPIC_CUES: dict = {
    "species": (
        r"(?<!for its )(?<!for the )(?<!for this )(?<!for a )\bspecies\b",
        r"\bgenus\b",
        r"\b(?:what|which)\s+(?:plant|crop)\s+(?:is|was)\s+(?:this|it)\b",
        r"\b(?:what|which)\s+crops?\b",
        r"\bidentify\s+the\s+(?:plant|crop)\b",
        r"\b(?:what|which)\s+(?:kind|type|sort)\s+of\s+(?:plant|crop)\b",
    ),
    "system_type": (
        r"\broot[\s-]*system\s+(?:type|class|kind)s?\b",
        r"\b(?:type|kind|class|sort)\s+of\s+root[\s-]*system\b",
        r"\bsystem\s+type\b",
        r"\b(?:tap|fibrous)\s+or\s+(?:a\s+)?(?:tap|fibrous)\b",
        r"\bmonocot\w*",
        r"\bdicot\w*",
        r"\b(?:cereal|legume)\s+or\s+(?:a\s+)?(?:cereal|legume)\b",
        r"\b(?:is|are)\s+(?:it|this|these|they)\s+(?:a\s+|an\s+)?(?:tap|fibrous|heart|plate|adventitious)",
        r"\b(?:does|do)\s+(?:it|this|this\s+plant|the\s+plant|they)\s+have\s+(?:a\s+|an\s+)?(?:tap|fibrous)",
        r"\b(?:tap|fibrous)[\s-]*rooted\b",
        r"\bclassify\s+(?:this|the|these)\s+(?:root|structure|architecture)",
        r"\broot[\s-]*(?:system\s+)?architecture\s+type\b",
        r"\bby\s+its\s+architecture\b",
    ),
    "condition": (
        r"\bconditions?\b",
        r"\btreat\w*",
        r"\bstress\w*",
        r"\benvironment\w*",
        r"\bgr[eo]wn?\s+(?:under|in)\b",
        r"\bdeficien\w*",
        r"\bdeficit\w*",
        r"\bnutrients?\b",
        r"\babout\s+the\s+soil\b",
        r"\bstarv\w*",
        r"\bexposed\s+to\b",
        r"\bhow\s+(?:was|were)\s+(?:it|they|this\s+plant|the\s+plants?)\s+grown\b",
        r"\bsoil\s+(?:water|moisture|conditions?|structure|type|quality|fertility|nutrients?)\b",
    ),
}
#: class names (built from the tables above) plus these words
WEAK_TOPIC_WORDS: dict = {
    "system_type": (
        "tap root*",
        "taproot*",
        "fibrous",
        "heart root*",
        "plate root*",
        "adventitious",
        "architecture",
        "structure",
        "cereal*",
        "legume*",
    ),
}
#: open questions about the growing environment (-> condition topic, kind ``inference``)
INFERENCE_CUES = (
    r"\binfer\w*",
    r"\bsuggest\w*",
    r"\binterpret\w*",
    r"\bsigns?\s+of\b",
    r"\b(?:tell|tells|say|says|reveal\w*)\s+(?:us\s+|me\s+)?about\b",
    r"\bwhy\b",
    r"\bif\s+any\b",
    r"\bevidence\s+(?:of|for)\b",
    r"\bindicat\w*",
    r"\bexplain\s+what\b",
    r"\bconclu\w*",
)

#: a yes/no clause starts with one of these (after an optional "and", "so", "but", "or")
YES_NO_STARTS = (
    "is",
    "are",
    "does",
    "do",
    "did",
    "has",
    "have",
    "had",
    "was",
    "were",
    "would",
    "could",
    "can",
    "should",
    "will",
    "might",
    "may",
    "isn't",
    "aren't",
    "doesn't",
    "don't",
    "didn't",
    "wasn't",
    "true or false",
)

#: a question about a field that asks for its level without yes/no ("high or low?")
LEVEL_CUES = (
    r"\bcompar\w*\s+(?:to|with|against)\s+(?:the\s+|a\s+)?(?:reference|typical|average|normal|usual|population|expected|median)",
    r"\brelative\s+to\s+(?:the\s+|a\s+)?(?:reference|typical|average|normal|usual|population|expected|median)",
    r"\b(?:high|low|typical|normal|average)\s+or\s+(?:high|low|typical|normal|average)\b",
    r"\blevels?\b",
    r"\b(?:above|below)\s+(?:the\s+)?(?:average|typical|normal|reference|median)\b",
    r"\bthan\s+(?:usual|typical|average|normal|expected)\b",
    r"\bunusually\b",
)

#: several plants: a question that asks for one of them ("which plant", "compare")
COMPARE_CUES = (
    r"\bwhich\s+(?:plant|one|root[\s-]*system|of\b|is\b|has\b|shows\b|grows\b|roots\b)",
    r"\bwhat\s+plant\b",
    r"\bwho\b",
    r"\bcompar\w*",
    r"\brank\w*",
    r"\bdiffer\w*",
    r"\bversus\b",
    r"\bvs\b",
    r"\bbetween\s+(?:the\s+)?(?:two\s+|both\s+|these\s+)?(?:plants|root[\s-]*systems|them)\b",
)
#: several plants named together ("both plants", "the two plants")
PLANTS_TOGETHER = r"\b(?:both|the\s+two|these\s+two|these|all|the\s+other)\s+(?:plants?|root[\s-]*systems?|ones?)\b"

_MC_KIND = {"species": "mc_species", "system": "mc_system_type", "condition": "mc_condition"}
_TOPIC_MC = {"species": "mc_species", "system_type": "mc_system_type", "condition": "mc_condition"}

# =========================================================================== matching


def _word(w: str) -> str:
    if w.endswith("*"):
        return re.escape(w[:-1]) + r"\w*"
    if len(w) > 3 and w.endswith("s") and not w.endswith(("ss", "us", "is")):
        return re.escape(w[:-1]) + "s?"
    return re.escape(w)


@cache
def _phrase_rx(phrase: str) -> re.Pattern:
    """Compile a table phrase (see the module): group ``lit`` is the phrase's own span."""
    words = [w for w in re.split(r"[\s\-]+", phrase.strip().lower()) if w]
    number = words and words[0] == "#"
    if number:
        words = words[1:]
    parts = [_word(w) for w in words]
    if parts and not words[-1].endswith(("*", "s")) and words[-1][-1:].isalpha():
        parts[-1] += "(?:s|es)?"  # "root count" matches "root counts"
    body = r"[\s\-]+".join(parts)
    rx = rf"(?<![\w])(?P<lit>{body})(?![\w])"
    if number:
        rx = r"(?<![\w.])\d+(?:[.,]\d+)*\s+" + rx
    return re.compile(rx, re.IGNORECASE)


def _finditer(phrase: str, text: str):
    """Spans of a phrase's occurrences in text."""
    for m in _phrase_rx(phrase).finditer(text):
        yield m.span("lit")


def _first(phrases, text: str):
    """(start, -length, phrase) of the earliest (then longest) occurrence, or None."""
    best = None
    for p in phrases:
        for a, b in _finditer(p, text):
            key = (a, -(b - a), p)
            if best is None or key < best:
                best = key
            break
    return best


@cache
def _field_table() -> tuple:
    """((field, phrase, tier), ...): labels, names in words, superlatives and synonyms."""
    rows = []
    for f in FIELDS:
        tier = 0 if f.name in OBJECT_FIELDS else 1
        phrases = [f.label]
        if "_" in f.name:
            phrases.append(f.name.replace("_", " "))
        phrases += [re.sub(r"^the\s+", "", s) for s in SUPERLATIVES.get(f.name, ())]
        phrases += FIELD_PHRASES.get(f.name, ())
        for p in dict.fromkeys(phrases):
            rows.append((f.name, p, tier))
    return tuple(rows)


_REF = re.compile(r"\[\[(?:plant_\d+\.)?([a-z][a-z0-9_]*)\]\]")
_IDENT = re.compile(r"(?<![\w\[])([a-z][a-z0-9]*(?:_[a-z0-9]+)+)(?![\w\]])")


def field_mention(text: str) -> tuple:
    """Return (field name, (start, end)) of the field the text is about, or (None, (0, 0)).

    The best mention wins (see the module): a ``[[reference]]`` or a field name written
    as an identifier; then a soil zone ("topsoil", "lower third": the zone's length share,
    or its branching density when the text speaks of branching or laterals); then the
    longest ``FIELD_PHRASES`` phrase (labels, names, ``SUPERLATIVES`` and synonyms), the
    earliest of equally long ones, counts by order ranking below measures.
    Examples: "How many roots does this plant have?" -> root_count; "Is this root system
    deep?" -> max_depth; "the width-to-depth ratio" -> spread_ratio; "Which plant has the
    fewest second-order roots?" -> count_order_2.
    """
    text = text or ""
    best = None  # (tier, length, -start, name, span)

    def consider(tier, name, span):
        nonlocal best
        key = (tier, span[1] - span[0], -span[0], name, span)
        if best is None or key[:3] > best[:3]:
            best = key

    for rx in (_REF, _IDENT):
        for m in rx.finditer(text):
            if m.group(1) in FIELD_BY_NAME:
                consider(3, m.group(1), m.span())
    if best is None:
        zone = None
        for z, phrases in ZONE_PHRASES.items():
            for p in phrases:
                for span in _finditer(p, text):
                    if zone is None or (span[1] - span[0], -span[0]) > (zone[1][1] - zone[1][0], -zone[1][0]):
                        zone = (z, span)
        if zone is not None:
            branching = _first(BRANCHING_WORDS, text) is not None
            name = f"branching_density_{zone[0]}" if branching else f"length_share_{zone[0]}"
            consider(2, name, zone[1])
    if best is None:
        for name, phrase, tier in _field_table():
            for span in _finditer(phrase, text):
                consider(tier, name, span)
    if best is None:
        return None, (0, 0)
    return best[3], best[4]


def _blank(text: str, spans) -> str:
    """The text with the spans replaced by spaces (positions kept)."""
    chars = list(text)
    for a, b in spans:
        chars[a:b] = " " * (b - a)
    return "".join(chars)


def _label_spans(text: str) -> list:
    """Spans of field labels and soil zones (their words are no comparison: "lower third")."""
    zones = [p for ps in ZONE_PHRASES.values() for p in ps]
    return [span for p in [f.label for f in FIELDS] + zones for span in _finditer(p, text)]


_NEGATION = re.compile(r"(?:\bnot|\bno|n't|\bnever)\s+$", re.IGNORECASE)
_SYMBOL_OPS = ((">", re.compile(r">=?|≥")), ("<", re.compile(r"<=?|≤")))


def _comparison(text: str) -> str | None:
    hits = []
    for op, rx in _SYMBOL_OPS:
        m = rx.search(_REF.sub(lambda r: " " * len(r.group(0)), text))
        if m:
            hits.append((m.start(), 0, op))
    for op, phrases in COMPARISON_PHRASES.items():
        for p in phrases:
            if p.endswith(" #"):
                rx = re.compile(rf"\b{re.escape(p[:-2])}(?=\s*-?\d)", re.IGNORECASE)
                spans = [m.span() for m in rx.finditer(text)]
            else:
                spans = list(_finditer(p, text))
            for a, b in spans[:1]:
                hits.append((a, -(b - a), op))
    if not hits:
        return None
    a, _, op = min(hits)
    if _NEGATION.search(text[max(0, a - 8) : a]):
        op = {">": "<", "<": ">"}[op]
    return op


def comparison_of(text: str) -> str | None:
    """Return the comparison a text states: ">" (greater, more, above, exceeds, deeper
    than, at least, over N, ...), "<" (less, below, fewer, shallower, short of, at most,
    under N, ...) or None.

    The earliest comparison wins; "not", "no" or "n't" just before it flips it ("no more
    than 50" -> "<"). Words inside the field's own mention (the "lower" of "lower third",
    the "higher" of "fourth-order roots and higher") are skipped, unless they are the
    only comparison ("Is it deeper than 20 cm?"). A depth verb with "below" ("Does it
    root below 40 cm?") is deeper than: ">".
    """
    text = text or ""
    name, span = field_mention(text)
    blanked = _blank(text, _label_spans(text) + [span])
    op = _comparison(blanked)
    if op is None and name == "max_depth" and re.search(r"\bbelow$", text[span[0] : span[1]], re.IGNORECASE):
        return ">"  # "roots below 40 cm", "reaches below 40 cm": deeper than
    return op or _comparison(_blank(text, _label_spans(text))) or _comparison(text)


def _extreme(text: str, comparatives: bool) -> str | None:
    hits = []
    tables = [SUPERLATIVE_WORDS] + ([COMPARATIVE_WORDS] if comparatives else [])
    for rank, table in enumerate(tables):
        for d, words in table.items():
            for w in words:
                for a, b in _finditer(w, text):
                    before = text[max(0, a - 4) : a].lower()
                    after = text[b : b + 12].lower()
                    if w in ("most", "least") and (before.endswith("at ") or re.match(r"\s+(?:likely|probabl)", after)):
                        continue
                    if w in COMPARATIVE_WORDS["max"] + COMPARATIVE_WORDS["min"] and re.match(r"\s+than\s+-?\d", after):
                        continue  # a threshold, not a comparison of plants
                    hits.append((rank, a, d))
    return min(hits)[2] if hits else None


def superlative_of(text: str, comparatives: bool = True) -> str | None:
    """Return the extreme a question asks for: "max" (most, largest, deepest, longest,
    widest, thickest, highest, greatest, ...), "min" (fewest, least, smallest, shallowest,
    shortest, narrowest, thinnest, lowest, ...) or None.

    A corpus ``SUPERLATIVES`` phrase decides first ("the smallest longest-root length" ->
    min). Otherwise superlatives outside field labels win over those inside the field's
    mention ("the shortest longest root" -> min; "the longest roots" -> max), and with
    ``comparatives`` a comparative counts when no superlative is there ("Which plant is
    deeper?" -> max; "more than 50" is a threshold and does not count). "At most",
    "at least" and "most likely" are no superlatives; "steepest" is the smallest angle
    from vertical (min).
    """
    text = text or ""
    for hi, lo in SUPERLATIVES.values():
        for phrase, d in ((hi, "max"), (lo, "min")):
            if next(_finditer(re.sub(r"^the\s+", "", phrase), text), None):
                return d
    labels = _label_spans(text)
    _, span = field_mention(text)
    for comp in (False, True) if comparatives else (False,):
        for t in (_blank(text, labels + [span]), _blank(text, labels)):
            found = _extreme(t, comp)
            if found:
                return found
    return None


_PLANT = re.compile(r"\bplants?[\s_]*(\d+)", re.IGNORECASE)
_NUMBER = re.compile(
    r"(?<![\w.])(-?\d{1,3}(?:,\d{3})+(?:\.\d+)?|-?\d+(?:\.\d+)?)\s*"
    r"(?:(?:per\s+|/\s*)?(mm|cm|m|millimet(?:er|re)s?|centimet(?:er|re)s?|met(?:er|re)s?)(?![a-z]))?",
    re.IGNORECASE,
)
_UNIT_WORDS = {"mm": "mm", "cm": "cm", "m": "m"}


def _unit(word: str | None) -> str:
    w = (word or "").lower()
    if w.startswith("milli"):
        return "mm"
    if w.startswith("centi"):
        return "cm"
    if w.startswith("met"):
        return "m"
    return _UNIT_WORDS.get(w, "")


def parse_threshold(question: str, units: str | None) -> dict | None:
    """Return the threshold of a judgment question, or None when it names none.

    It needs a field (``field_mention``), a comparison (``comparison_of``) and a number
    (plant names like "plant 2" are not numbers); a number written with a length unit
    (mm, cm, m, millimetres, ...; "per cm" for a per-length field) is converted to the
    plants' ``units`` with the field kind's power (``corpus.fields.unit_factor``). The
    result has the corpus form ``{"value", "kind", "field", "op"}``. Examples: "Does this
    plant have more than 50 roots?" -> root_count > 50; "Is the total root length below
    1.2 m?" with units cm -> total_length < 120.
    """
    text = _PLANT.sub(lambda m: " " * len(m.group(0)), question or "")
    name, (a, b) = field_mention(text)
    if name is None:
        return None
    op = comparison_of(text)
    rest = _blank(text, [(a, b)] + _label_spans(text))
    rest = _REF.sub(lambda m: " " * len(m.group(0)), rest)
    num = _NUMBER.search(rest)
    if op is None or num is None:
        return None
    kind = FIELD_BY_NAME[name].kind
    value = float(num.group(1).replace(",", ""))
    value *= unit_factor(kind, _unit(num.group(2)), units)
    return {"value": value, "kind": kind, "field": name, "op": op}


# =========================================================================== options


@cache
def _class_tables() -> dict:
    """what -> {key: phrases} for option_classes (and the weak topic cues)."""
    species = {}
    for key, s in SPECIES.items():
        genus, _, epithet = s.name.partition(" ")
        species[key] = tuple(
            dict.fromkeys([s.name, key.replace("_", " "), genus, s.common_name, *SPECIES_ALIASES.get(key, ())])
        )
    system = {k: tuple(SYSTEM_WORDS.get(k, ())) + (k,) for k in SYSTEM_OPTIONS}
    for s in SPECIES.values():  # dicot -> tap, monocot -> fibrous
        system[s.system] = tuple(dict.fromkeys(system.get(s.system, ()) + (f"{s.group}*",)))
    condition = {}
    for k in CONDITION_OPTIONS:
        words = list(CONDITION_WORDS.get(k, ())) + list(CONCLUSION_KEYWORDS.get(k, ()))
        head = re.sub(r"\s*\(.*$", "", CONDITION_OPTIONS[k]).strip().lower()
        condition[k] = tuple(dict.fromkeys(words + [head]))
    boolean = {k: v for k, v in BOOLEAN_WORDS.items()}
    return {"species": species, "system": system, "condition": condition, "boolean": boolean}


_ABBREV = {
    key: re.compile(rf"(?<!\w){re.escape(s.name[0])}\.\s*{re.escape(s.name.split()[1])}(?!\w)", re.IGNORECASE)
    for key, s in SPECIES.items()
}


def plant_named(question: str, n_plants: int) -> int | None:
    """Return the plant a question names ("of plant 2") when there are several, else None."""
    m = re.search(r"\bplant\s*(\d+)\b", question or "", re.I)
    if n_plants > 1 and m and 1 <= int(m.group(1)) <= n_plants:
        return int(m.group(1))
    return None


#: a question's class topic -> what its classes are (``option_classes``' names)
TOPIC_CLASSES = {"species": "species", "system_type": "system", "condition": "condition"}
#: "which plant is / was / got ...": a question that asks which plant is of a class
_WHICH_IS = re.compile(
    r"\bwhich\s+(?:(?:of\s+(?:the|these)\s+(?:\w+\s+)?)?(?:plants?|ones?|root[\s-]*systems?)\s+|one\s+)?"
    r"(?:is|was|were|has\s+been|got|grew|received|looks|seems)\b",
    re.IGNORECASE,
)


#: words that ask how well a plant would do, not what it is or what it got
_HOW_WELL = re.compile(r"\b(?:toleran\w*|resist\w*|cope|coping|suited|better|worse|handle|survive)\b", re.IGNORECASE)


def asked_class(question: str, topic: str | None) -> tuple | None:
    """(what, class key) of a question that asks which plant is of a class ("Which plant
    was drought-stressed?" -> ("condition", "drought"); "Which one is tap-rooted?" ->
    ("system", "tap")); None for any other question ("Which plant would cope better with
    drought?" asks about the roots, not the treatment)."""
    what = TOPIC_CLASSES.get(topic or "")
    if what is None or not _WHICH_IS.search(question or "") or _HOW_WELL.search(question):
        return None
    key = _class_key(what, question)
    return None if key is None else (what, key)


_ALL_PLANTS = re.compile(r"\b(?:both|all|each|every|the\s+two|these\s+two|these)\b", re.IGNORECASE)
_ANY_PLANT = re.compile(r"\b(?:either|any|one\s+of)\b", re.IGNORECASE)


def class_test(question: str, topic: str | None, n_plants: int) -> tuple | None:
    """(what, class key, "all" | "any", plant numbers) of a yes/no question whether
    several plants are of a class ("Are both plants tap-rooted?" -> ("system", "tap",
    "all", [1, 2]); "Was plant 2 drought-stressed?" -> (..., "all", [2]); "Is either of
    them a lupin?" -> "any"); None for any other question."""
    what = TOPIC_CLASSES.get(topic or "")
    if what is None or n_plants < 2 or not _is_yes_no(question or ""):
        return None
    key = _class_key(what, question)
    if key is None:
        return None
    named = sorted({int(m.group(1)) for m in _PLANT.finditer(question)} & set(range(1, n_plants + 1)))
    if named:
        return what, key, "all", named
    if _ANY_PLANT.search(question):
        return what, key, "any", list(range(1, n_plants + 1))
    if _ALL_PLANTS.search(question):
        return what, key, "all", list(range(1, n_plants + 1))
    return None


def _class_key(what: str, text: str):
    """The class key an option text denotes (its earliest, then longest, class word)."""
    if what == "boolean":
        m = re.match(r"\W*(true|false|yes|no)\b", text, re.IGNORECASE)
        if not m:
            return None
        return m.group(1).lower() in ("true", "yes")
    best = None
    for key, phrases in _class_tables()[what].items():
        hit = _first(phrases, text)
        if what == "species":
            m = _ABBREV[key].search(text)
            if m and (hit is None or (m.start(), -(m.end() - m.start())) < hit[:2]):
                hit = (m.start(), -(m.end() - m.start()), key)
        if hit is not None and (best is None or hit[:2] < best[0][:2]):
            best = (hit, key)
    return None if best is None else best[1]


def option_classes(options, topic: str | None = None) -> tuple:
    """Return (what, keys): what the options denote and each option's class key.

    ``what`` is "species" (keys of ``simulation.species.SPECIES``, by scientific name,
    genus, "Z. mays", common name or ``SPECIES_ALIASES``), "system" (tap, fibrous, heart,
    plate, adventitious; "monocot"/"dicot" too), "condition" (control, drought,
    nitrogen_deficit, phosphorus_deficit, compaction: ``CONDITION_WORDS``,
    ``CONCLUSION_KEYWORDS`` and ``CONDITION_OPTIONS``' words) or "boolean" (True/False,
    Yes/No -> True/False). ``keys`` has one entry per option, None for an option that
    matches nothing. The class with most matching options wins (a tie goes to the
    question's ``topic`` when given, else species, system, condition, boolean); ``what``
    is None, with all keys None, when fewer than two options match one class.
    """
    options = [str(o) for o in (options or [])]
    order = ["species", "system", "condition", "boolean"]
    prefer = {"species": "species", "system_type": "system", "condition": "condition"}.get(topic or "")
    if prefer:
        order.remove(prefer)
        order.insert(0, prefer)
    best = None
    for what in order:
        keys = tuple(_class_key(what, o) for o in options)
        n = sum(k is not None for k in keys)
        if best is None or n > best[0]:
            best = (n, what, keys)
    if best is None or best[0] < 2:
        return None, tuple(None for _ in options)
    return best[1], best[2]


# =========================================================================== topic and kind


def _any(patterns, text: str):
    """The earliest match of any regular expression, or None."""
    hits = [m for p in patterns for m in [re.search(p, text, re.IGNORECASE)] if m]
    return min(hits, key=lambda m: m.start()) if hits else None


@cache
def _weak_cues() -> dict:
    tables = _class_tables()
    species = [p for ps in tables["species"].values() for p in ps]
    condition = [p for ps in tables["condition"].values() for p in ps]
    return {"species": tuple(species), "system_type": WEAK_TOPIC_WORDS["system_type"], "condition": tuple(condition)}


def question_topic(text: str) -> str | None:
    """Return what class a question asks about: "species", "system_type", "condition" or None.

    Explicit cues (``TOPIC_CUES``: "which species", "what kind of root system", "tap or
    fibrous", "monocot or dicot", "which condition/treatment/stress", "environment", ...)
    decide wherever they are; of several, the earliest: "Which species is this, and was
    it drought-stressed?" is a species question (a double question gets its first topic).
    Without one, an open question about the environment (``INFERENCE_CUES``: infer,
    suggest, signs of, why, ...) is a condition question; then class names ("maize",
    "drought", "fibrous", "architecture") count, in a question that names no field only
    ("Is it maize?" is species, "What is the rooting depth of this maize plant?" is none).
    """
    text = text or ""
    field, span = field_mention(text)
    hits = []
    for topic, cues in TOPIC_CUES.items():
        for p in cues:
            for m in re.finditer(p, text, re.IGNORECASE):
                if not (m.start() < span[1] and span[0] < m.end()):  # not inside the field's words
                    hits.append((m.start(), topic))
                    break
    if hits:
        return min(hits)[1]
    if _any(INFERENCE_CUES, text):
        return "condition"
    if field is None:
        weak = [(hit[0], topic) for topic, phrases in _weak_cues().items() for hit in [_first(phrases, text)] if hit]
        if weak:
            return min(weak)[1]
        abbrev = [m.start() for rx in _ABBREV.values() for m in [rx.search(text)] if m]
        if abbrev:
            return "species"
    return None


_CLAUSE = re.compile(
    r"(?:^|[.,;:?!]|\s-\s|\s—\s)\s*(?:(?:and|so|but|or|then|also)\s+)?([a-z']+(?:\s+or\s+false)?)", re.IGNORECASE
)


_REQUEST = re.compile(r"\b(?:can|could|would|will)\s+you\s+(?:please\s+)?(?!say\b)[a-z]+", re.IGNORECASE)


def _is_yes_no(text: str) -> bool:
    """Whether a clause of the text is a yes/no question ("Is it deep?", "..., does it?");
    a request ("Could you tell me ...", "Can you give ...") is none, "Would you say" is."""
    text = _REQUEST.sub(lambda m: "please", text or "")
    return any(m.group(1).lower() in YES_NO_STARTS for m in _CLAUSE.finditer(text))


def _asks_compare(text: str, n_plants: int) -> bool:
    """Whether a question about several plants asks for one of them (see ``guess_kind``)."""
    if n_plants < 2:
        return False
    if _any(COMPARE_CUES, text):
        return True
    named = {m.group(1) for m in _PLANT.finditer(text)}
    if len(named) >= 2 or re.search(PLANTS_TOGETHER, text, re.IGNORECASE):
        return superlative_of(text) is not None
    if len(named) == 1:
        return False
    return _extreme(_blank(text, _label_spans(text)), False) is not None


def guess_kind(question: str, n_plants: int = 1, options=None, threshold=None) -> str:
    """Return the item kind of a question, in this order:

    - options: by ``option_classes`` -> ``mc_species``, ``mc_system_type``,
      ``mc_condition``, else ``mc_choice`` (True/False options too: the verifier reads
      the letter);
    - several plants and a question that asks which of them ("which plant", "which of
      the two"), whatever its topic -> ``compare``;
    - a topic (``question_topic``), without options: species -> ``mc_species``, system
      type -> ``mc_system_type``, condition -> ``inference`` for an open or yes/no
      question about the environment ("What does this suggest about the soil?", "Was it
      drought-stressed?"), ``mc_condition`` for a choice ("Which treatment did it get?");
    - a field compared with the reference ("How does the root density compare with the
      reference?") -> ``level``;
    - several plants and a question for one of them ("which plant/one", "compare",
      "rank", "difference", a superlative, or a comparison of two named plants) ->
      ``compare``;
    - a threshold (``threshold``, else ``parse_threshold``) -> ``judgment``;
    - a field and a yes/no question or a level cue, no number ("Is this root system
      deep?", "Is the root count high or low?") -> ``level`` (the field's level against
      the reference; ``corpus_kind`` says what the model answers);
    - "true or false" / "would you say" -> ``judgment``; otherwise ``value``.
    """
    question = question or ""
    topic = question_topic(question)
    if options:
        what, _ = option_classes(options, topic)
        return _MC_KIND.get(what, "mc_choice")
    if topic is not None and n_plants > 1 and _any(COMPARE_CUES[:1], question):
        return "compare"  # "Which of the two plants would cope better with drought?"
    if topic == "condition":
        if _any(INFERENCE_CUES, question) or _is_yes_no(question):
            return "inference"
        return "mc_condition"
    if topic in _TOPIC_MC:
        return _TOPIC_MC[topic]
    if threshold is None:
        threshold = parse_threshold(question, None)
    field, _ = field_mention(question)
    if field is not None and threshold is None and _any(LEVEL_CUES[:2], question):
        return "level"  # "How does the root density compare with the reference?"
    explicit = _any(COMPARE_CUES[:2], question)
    if _asks_compare(question, n_plants) and (threshold is None or explicit):
        return "compare"
    if threshold is not None:
        return "judgment"
    if field is not None and (_is_yes_no(question) or _any(LEVEL_CUES, question)):
        return "level"
    if _JUDGMENT.search(question):
        return "judgment"
    return "value"


_JUDGMENT = re.compile(r"\b(true or false|would you say)\b", re.IGNORECASE)


def corpus_kind(kind: str, question: str = "") -> str:
    """Return the corpus kind the model and the verifier read for a guessed kind: ``level``
    is a ``judgment`` (True/False against the level) for a yes/no question and a ``value``
    (the field cited with its level) otherwise; every other kind is itself."""
    if kind == "level":
        return "judgment" if _is_yes_no(question) else "value"
    return kind


def read_question(question: str, n_plants: int = 1, units: str | None = None) -> dict:
    """Return everything the question says: ``question`` and ``options``
    (``split_options``), ``kind`` (``guess_kind``), ``topic``, ``field`` and ``span``,
    ``threshold`` (None with options), ``comparison``, ``superlative`` and
    ``option_classes`` ((what, keys); (None, ()) without options)."""
    q, options = split_options((question or "").strip())
    threshold = parse_threshold(q, units) if not options else None
    field, span = field_mention(q)
    return {
        "question": q,
        "options": options,
        "kind": guess_kind(q, n_plants, options, threshold),
        "topic": question_topic(q),
        "field": field,
        "span": span,
        "threshold": threshold,
        "comparison": comparison_of(q),
        "superlative": superlative_of(q),
        "option_classes": option_classes(options, question_topic(q)) if options else (None, ()),
    }


# =========================================================================== options text

_OPTION = re.compile(r"(?:^|(?<=[\s,;:]))\(?([A-E])\)\s*")


def split_options(question: str) -> tuple:
    """Return (question, options) of a line like ``Which type? A) tap B) fibrous``.

    Options are ``A)`` (or ``(A)``) markers in order from A, at least two; otherwise the
    options are None and the question is the line.
    """
    marks = list(_OPTION.finditer(question))
    if len(marks) < 2 or "".join(m.group(1) for m in marks) != LETTERS[: len(marks)]:
        return question, None
    ends = [m.start() for m in marks[1:]] + [len(question)]
    options = [question[m.end() : e].strip(" ,;") for m, e in zip(marks, ends, strict=True)]
    head = re.sub(r"(?i)\s*options?\s*:?\s*$", "", question[: marks[0].start()]).strip()
    return head, options


#: kept for callers of the old private name
_field_mention = field_mention
