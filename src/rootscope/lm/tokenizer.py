"""The default model's tokenizer: byte-level BPE trained on the corpus with ``tokenizers``.

Two choices make a tiny model's job possible:

- every field name (``root_count``, ``plant_2.width``) is one token, the same token in the
  evidence line that shows the value and in the reference that cites it
  (``[[`` ``plant_2.width`` ``]]``), so citing a measured value is copying a token of
  the prompt, not a spelling exercise (``[[threshold]]`` is one token too);
- digits are split one per token, so comparing two numbers is a digit-by-digit pattern
  the model can learn, not a lookup over thousands of number tokens.

The result is saved as a ``PreTrainedTokenizerFast`` (``tokenizer.json`` +
``tokenizer_config.json``) next to the model, so ``AutoTokenizer`` loads it like any other.
"""

from __future__ import annotations

from collections.abc import Iterable

from ..corpus.fields import FIELD_NAMES

BOS, EOS, PAD, UNK = "<s>", "</s>", "<pad>", "<unk>"
SPECIAL_TOKENS = (PAD, BOS, EOS, UNK)
#: plants per prompt the reference tokens cover (the corpus uses at most 4)
MAX_PLANTS = 6
THRESHOLD = "[[threshold]]"


def field_names(max_plants: int = MAX_PLANTS) -> list:
    """Return every field name as the evidence block writes it (``root_count``, ``plant_2.width``)."""
    return list(FIELD_NAMES) + [f"plant_{k}.{f}" for k in range(1, max_plants + 1) for f in FIELD_NAMES]


def reference_tokens(max_plants: int = MAX_PLANTS) -> list:
    """Return every field reference the corpus can cite."""
    return [f"[[{n}]]" for n in field_names(max_plants)] + [THRESHOLD]


def train_tokenizer(texts: Iterable[str], vocab_size: int = 4096, max_plants: int = MAX_PLANTS):
    """Train the BPE tokenizer on ``texts`` and return it as a PreTrainedTokenizerFast."""
    # the [lm] extra, imported on use: every `rootscope` command imports this module (lm.cli)
    from tokenizers import (
        AddedToken,
        Tokenizer,
        decoders,
        models,
        pre_tokenizers,
        processors,
        trainers,
    )
    from transformers import PreTrainedTokenizerFast

    tok = Tokenizer(models.BPE(unk_token=None, byte_fallback=False))
    tok.pre_tokenizer = pre_tokenizers.Sequence(
        [
            pre_tokenizers.Digits(individual_digits=True),
            pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=True),
        ]
    )
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(
        vocab_size=vocab_size,
        min_frequency=2,
        special_tokens=list(SPECIAL_TOKENS),
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        show_progress=False,
    )
    tok.train_from_iterator(texts, trainer=trainer)
    # every field name is one token, the same in the evidence line ("- plant_2.width = ...")
    # and in the reference that cites it ("[[" "plant_2.width" "]]"): citing a field is
    # copying a token of the prompt, the easiest thing a small transformer learns
    tok.add_tokens([AddedToken(THRESHOLD, single_word=False, normalized=False, special=False)])
    tok.add_tokens([AddedToken(n, single_word=True, normalized=False, special=False) for n in field_names(max_plants)])
    bos, eos = tok.token_to_id(BOS), tok.token_to_id(EOS)
    tok.post_processor = processors.TemplateProcessing(
        single=f"{BOS} $A", pair=f"{BOS} $A $B", special_tokens=[(BOS, bos), (EOS, eos)]
    )
    fast = PreTrainedTokenizerFast(
        tokenizer_object=tok, bos_token=BOS, eos_token=EOS, pad_token=PAD, unk_token=UNK, model_max_length=4096
    )
    fast.padding_side = "left"  # generation pads on the left
    return fast
