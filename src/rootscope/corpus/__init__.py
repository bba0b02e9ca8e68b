"""The Evidence-First corpus (paper Section IV): evidence, observations, QA pairs, checks, exports.

Every training sample gives measurable evidence before language. For each plant of a
simulated data set, rootscope's own skeleton of the scan gives the Evidence (traits and
shape features with value, unit and level against a train-split reference population,
``evidence``) and the Observation (``observation``); ``templates`` asks seven kinds of
questions and writes answers that cite the evidence by field reference before they
reason and conclude; ``render`` turns references into measured values; ``verify`` is
the consistency filter (for generated pairs now, for model outputs later); ``build``
makes the train/val/test corpus with few-shot and zero-shot parts; ``export`` writes
OpenAI and Hugging Face fine-tuning files and checks them.

Modules: extract, fields (the field vocabulary), evidence, observation, templates, render,
verify, build, export, cli.
"""

from .build import BuildResult, build_corpus, choose_parts, prompt_text
from .evidence import LEVELS, Reference, ReferenceSet
from .extract import extract_dataset, extract_plant, tree_features
from .fields import FIELDS
from .observation import RuleObserver, VisionObserver, describe
from .render import format_value, render
from .templates import KINDS
from .verify import REASONS, tally, verify

__all__ = [
    "FIELDS",
    "KINDS",
    "LEVELS",
    "REASONS",
    "BuildResult",
    "Reference",
    "ReferenceSet",
    "RuleObserver",
    "VisionObserver",
    "build_corpus",
    "choose_parts",
    "describe",
    "extract_dataset",
    "extract_plant",
    "format_value",
    "prompt_text",
    "render",
    "tally",
    "tree_features",
    "verify",
]
