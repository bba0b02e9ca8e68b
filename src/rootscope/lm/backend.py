"""Language-model backends behind one interface.

A backend answers a corpus prompt (the ``[Evidence] ... [Question]`` text of
``rootscope.corpus.build.prompt_text``) in two ways:

- ``generate(prompt)`` streams the answer as text pieces (greedy unless a temperature is
  given), stopping at the end of the answer or at a stop string;
- ``choose(prompt, choices)`` lets the model write its Evidence and Reasoning lines, then
  scores each choice as the continuation of ``Answer:`` by its log-likelihood;
- ``cloze(prompt, stop, head, continuations)`` lets the model write its answer up to
  ``stop``, appends the fixed ``head`` of the answer template, and scores each option's
  own text (a class name) as the continuation (``rootscope evaluate vqa --mc-protocol
  cloze``; backends that cannot score arbitrary text return None and are scored by
  ``choose``).

``LocalBackend`` runs any Hugging Face causal LM directory (transformers) on the CPU or a
GPU. ``rootscope.lm.openai_backend.OpenAIBackend`` talks to OpenAI or any
OpenAI-compatible server. ``rootscope.lm.default.load_backend`` picks one from
command-line style arguments.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import RootscopeError
from .grounding import ANSWER_MARKER, TOP_K, Grammar, Grounding, token_pieces
from .pretrained import is_adapter_dir, load_analyst
from .prompting import ANSWER_SUFFIX, format_prompt

#: the file in a model directory that records how rootscope prompts it
MODEL_INFO = "rootscope.json"


@dataclass
class Choice:
    """The result of ``choose``: the model's own lines up to ``Answer:``, and a score per choice."""

    prefix: str  # generated Evidence/Reasoning text, ending in "Answer:"
    scores: list  # log-likelihood of each choice after the prefix (higher is likelier)
    best: int = field(init=False)

    def __post_init__(self):
        self.best = max(range(len(self.scores)), key=lambda i: self.scores[i]) if self.scores else -1


class Backend:
    """The interface: ``generate`` (streaming) and ``choose`` (MC by log-likelihood)."""

    name = "backend"

    def generate(
        self, prompt: str, *, max_new_tokens: int = 256, stop: list | None = None, temperature: float = 0.0
    ) -> Iterator[str]:
        raise NotImplementedError

    def complete(self, prompt: str, **kw) -> str:
        """Return the whole generated answer (``generate`` joined)."""
        return "".join(self.generate(prompt, **kw))

    def choose(self, prompt: str, choices: list, *, max_new_tokens: int = 256) -> Choice:
        raise NotImplementedError

    def cloze(
        self, prompt: str, stop: str, head: str, continuations: list, *, max_new_tokens: int = 256
    ) -> Choice | None:
        """Return the model's own text up to ``stop`` plus ``head`` as the prefix, and the
        log-likelihood of each continuation after it; None when the backend cannot score
        arbitrary text (then MC falls back to ``choose``)."""
        return None


def continuation_nll(model, tokenizer, context: str, continuation: str, end: bool = True) -> tuple:
    """Return (sum of -log p, token count) of ``continuation`` and (``end``) the end of
    answer after ``context``: the answer tokens alone, the context's tokens carry nothing.

    The continuation starts where the tokens of ``context`` and of ``context +
    continuation`` first differ (a merge across the boundary moves it left).
    """
    import torch  # the [lm] extra, imported when a model runs: chat over OpenAI needs none

    ctx = tokenizer(context)["input_ids"]
    full = tokenizer(context + continuation)["input_ids"] + ([tokenizer.eos_token_id] if end else [])
    n = 0
    while n < min(len(ctx), len(full)) and ctx[n] == full[n]:
        n += 1
    n = max(n, 1)
    with torch.inference_mode():
        x = torch.tensor([full], device=next(model.parameters()).device)
        logits = model(input_ids=x).logits[0, n - 1 : -1].float()
        nll = torch.nn.functional.cross_entropy(logits, x[0, n:], reduction="sum")
    return float(nll), len(full) - n


def cut_at_marker(text: str) -> str:
    """Return ``text`` up to and including its ``Answer:`` marker (appended if missing)."""
    i = text.find(ANSWER_MARKER)
    if i >= 0:
        return text[: i + len(ANSWER_MARKER)]
    return text.rstrip() + ("\n" if text.strip() else "") + ANSWER_MARKER


class LocalBackend(Backend):
    """A Hugging Face causal LM directory, run with transformers (CPU unless told otherwise)."""

    name = "local"

    def __init__(self, model_dir, device: str | None = None, *, model=None, tokenizer=None, grounded: bool = True):
        import torch  # the [lm] extra, imported when a model runs: chat over OpenAI needs none

        self.torch = torch
        #: decode with ``rootscope.lm.grounding`` (cite only prompt names, copy their levels)
        self.grounded = grounded
        self.model_dir = Path(model_dir) if model_dir is not None else None
        if (model is None or tokenizer is None) and self.model_dir is not None and is_adapter_dir(self.model_dir):
            model, tokenizer = load_analyst(self.model_dir, device or ("cuda" if torch.cuda.is_available() else "cpu"))
        if model is None or tokenizer is None:
            # the [lm] extra, as torch above
            from transformers import AutoModelForCausalLM, AutoTokenizer

            d = self.model_dir
            if d is None or not d.is_dir():
                raise RootscopeError(f"{d}: not a model directory")
            if not (d / "config.json").is_file():
                raise RootscopeError(f"{d}: no config.json, not a Hugging Face model directory")
            try:
                tokenizer = AutoTokenizer.from_pretrained(d)
                model = AutoModelForCausalLM.from_pretrained(d, dtype=torch.float32)
            except (OSError, ValueError) as e:
                raise RootscopeError(f"{d}: cannot load the model: {e}") from e
        self.tokenizer = tokenizer
        self.device = device or ("cuda" if torch.cuda.is_available() else "cpu")
        self.model = model.to(self.device).eval()
        info = {}
        if self.model_dir is not None and (self.model_dir / MODEL_INFO).is_file():
            info = json.loads((self.model_dir / MODEL_INFO).read_text())
        self.info = info
        self.suffix = info.get("answer_suffix", ANSWER_SUFFIX)
        self.prompt_format = info.get("prompt_format", "corpus")
        if grounded:  # the grammar's table of token texts (0.5 s for a 49k vocabulary): now, not in the first answer
            token_pieces(tokenizer)

    # ------------------------------------------------------------------ tokens
    def _ids(self, text: str) -> list:
        return self.tokenizer(text, add_special_tokens=True)["input_ids"]

    def format(self, prompt: str) -> str:
        """Return what the model sees for a corpus prompt (its ``prompt_format``, then the suffix)."""
        return format_prompt(prompt, self.prompt_format, self.suffix)

    def grammar(self, prompt: str) -> Grammar | None:
        """The grounding grammar of a corpus prompt (None: decoded freely)."""
        return Grammar.from_prompt(prompt) if self.grounded else None

    def generate(
        self,
        prompt: str,
        *,
        max_new_tokens: int = 256,
        stop: list | None = None,
        temperature: float = 0.0,
        min_new_tokens: int = 0,
        _formatted: bool = False,
        _grammar: Grammar | None = None,
    ) -> Iterator[str]:
        """Stream the answer; ``min_new_tokens`` holds the end of answer back (for timing).

        Grounded (``self.grounded``, the default): the corpus prompt's grammar keeps the
        references and levels true to it (``rootscope.lm.grounding``); an already
        formatted prompt (``_formatted``) brings its grammar in ``_grammar``.
        """
        torch = self.torch
        grammar = _grammar if _formatted else self.grammar(prompt)
        grounding = Grounding(grammar, self.tokenizer, max_new_tokens) if grammar is not None else None
        text = prompt if _formatted else self.format(prompt)
        ids = self._ids(text)
        eos = self.tokenizer.eos_token_id
        limit = getattr(self.model.config, "max_position_embeddings", None) or 1 << 30
        gen: list = []
        shown = so_far = ""
        past = None
        inp = torch.tensor([ids], device=self.device)
        gen_rng = torch.Generator(device="cpu").manual_seed(0)
        with torch.inference_mode():
            for _ in range(max_new_tokens):
                if len(ids) + len(gen) >= limit:
                    break
                out = self.model(input_ids=inp, cache=past, use_cache=True)
                past = out.cache
                logits = out.logits[0, -1].float()
                if len(gen) < min_new_tokens:
                    logits[eos] = -math.inf
                if temperature and temperature > 0:
                    p = torch.softmax(logits / temperature, -1).cpu()
                    nxt = int(torch.multinomial(p, 1, generator=gen_rng))
                else:
                    nxt = int(torch.argmax(logits))
                if grounding is not None:
                    ranked = torch.topk(logits, TOP_K).indices.tolist()
                    ranked = [nxt] + [t for t in ranked if t != nxt]
                    pick = grounding.pick(so_far, gen, ranked)
                    nxt = nxt if pick is None else pick
                    if nxt == eos and len(gen) < min_new_tokens:
                        nxt = int(torch.argmax(logits))  # held back for timing, as the model's own end is
                if nxt == eos:
                    break
                gen.append(nxt)
                now = self.tokenizer.decode(gen, skip_special_tokens=True)
                so_far = now
                if stop:
                    hit = min((now.find(s) + len(s) for s in stop if s in now), default=None)
                    if hit is not None:
                        if hit > len(shown):
                            yield now[len(shown) : hit]
                        return
                if now.endswith("\ufffd"):
                    continue  # half a character: wait for the rest
                if len(now) > len(shown):
                    yield now[len(shown) :]
                    shown = now
                inp = torch.tensor([[nxt]], device=self.device)

    def loglik(self, context: str, continuation: str, end: bool = True) -> float:
        """Return log p(continuation, then (``end``) end of answer | context), context
        already formatted."""
        nll, _ = continuation_nll(self.model, self.tokenizer, context, continuation, end=end)
        return -nll

    def choose(self, prompt: str, choices: list, *, max_new_tokens: int = 256) -> Choice:
        text = self.format(prompt)
        g = self.grammar(prompt)
        own = "".join(
            self.generate(text, max_new_tokens=max_new_tokens, stop=[ANSWER_MARKER], _formatted=True, _grammar=g)
        )
        prefix = cut_at_marker(own)
        scores = [self.loglik(text + prefix, " " + str(c)) for c in choices]
        scores = _allowed_scores(g, prefix, choices, scores)
        return Choice(prefix, [s if math.isfinite(s) else -math.inf for s in scores])

    def cloze(self, prompt: str, stop: str, head: str, continuations: list, *, max_new_tokens: int = 256) -> Choice:
        text = self.format(prompt)
        g = self.grammar(prompt)
        own = "".join(self.generate(text, max_new_tokens=max_new_tokens, stop=[stop], _formatted=True, _grammar=g))
        prefix = own + head
        scores = [self.loglik(text + prefix, c, end=False) for c in continuations]
        return Choice(prefix, [s if math.isfinite(s) else -math.inf for s in scores])

    # ------------------------------------------------------------------ batches
    def answer_batch(self, prompts: list, choices: list, *, max_new_tokens: int = 192) -> list:
        """Answer many corpus prompts at once (greedy, left-padded, one ``generate`` call);
        return one ``(answer text, choice scores or None)`` per prompt.

        For a prompt with ``choices`` (an MC item) the scores are the log-probabilities of
        each choice's first token right after the model's own ``Answer:``, read from the
        same forward pass that produced it (the batched form of ``choose``: on the shipped
        model every choice is one token and the end of the answer follows it); the answer
        then ends with the likeliest choice. A model that never writes ``Answer:`` gets the
        scores after its text, as ``choose`` does.
        """
        torch = self.torch
        tok = self.tokenizer
        texts = [self.format(p) for p in prompts]
        old_side = tok.padding_side
        tok.padding_side = "left"
        try:
            enc = tok(texts, return_tensors="pt", padding=True, add_special_tokens=True).to(self.device)
        finally:
            tok.padding_side = old_side
        width = enc["input_ids"].shape[1]
        first = [None if not c else [self._first_token(" " + str(x)) for x in c] for c in choices]
        recorder = _ChoiceRecorder(tok, width, first)
        processors: list = [recorder]
        grammars = [self.grammar(p) for p in prompts]
        if any(g is not None for g in grammars):
            processors.append(_GroundingProcessor(tok, width, grammars, max_new_tokens))
        with torch.inference_mode():
            out = self.model.generate(
                **enc,
                max_new_tokens=max_new_tokens,
                do_sample=False,
                logits_processor=processors,
                pad_token_id=tok.pad_token_id if tok.pad_token_id is not None else tok.eos_token_id,
                eos_token_id=tok.eos_token_id,
            )
        results: list[tuple[str, list | None]] = []
        for b in range(len(prompts)):
            gen = tok.decode(out[b, width:], skip_special_tokens=True)
            if first[b] is None:
                results.append((gen, None))
                continue
            scores = recorder.scores.get(b)
            prefix = cut_at_marker(gen)
            if scores is None:  # no Answer: written: score after the text, as choose does
                scores = [self.loglik(texts[b] + prefix, " " + str(c)) for c in choices[b]]
            scores = _allowed_scores(grammars[b], prefix, choices[b], scores)
            best = max(range(len(scores)), key=lambda i: scores[i])
            results.append((f"{prefix} {choices[b][best]}", scores))
        return results

    def _first_token(self, text: str) -> int:
        return int(self.tokenizer(text, add_special_tokens=False)["input_ids"][0])


def _allowed_scores(grammar: Grammar | None, prefix: str, choices: list, scores: list) -> list:
    """The choice scores with the choices that the grounding grammar does not allow after
    ``prefix`` (``Grammar.answers``: a conclusion against the cited read) set to -inf; all
    of them kept when it allows none of the choices."""
    forms = grammar.answers(prefix) if grammar is not None else None
    if forms is None or not any(str(c) in forms for c in choices):
        return scores
    return [s if str(c) in forms else -math.inf for c, s in zip(choices, scores, strict=True)]


class _ChoiceRecorder:
    """A logits processor that keeps, per sequence of a batch, the log-probabilities of its
    choices' first tokens at the step right after its generated text ends in ``Answer:``."""

    def __init__(self, tokenizer, width: int, first_tokens: list):
        self.tokenizer, self.width, self.first = tokenizer, width, first_tokens
        self.scores: dict = {}

    def __call__(self, input_ids, scores):
        import torch  # the [lm] extra, as in LocalBackend

        for b, ids in enumerate(self.first):
            if ids is None or b in self.scores:
                continue
            tail = self.tokenizer.decode(input_ids[b, self.width :][-8:], skip_special_tokens=True)
            if tail.rstrip().endswith(ANSWER_MARKER):
                logp = torch.log_softmax(scores[b].float(), -1)
                self.scores[b] = [float(logp[i]) for i in ids]
        return scores


class _GroundingProcessor:
    """A logits processor that decodes each sequence of a greedy batch grounded in its own
    prompt's grammar (``Grounding.pick``): where the likeliest token would misquote the
    prompt, every other token is masked so that the valid one is taken."""

    def __init__(self, tokenizer, width: int, grammars: list, budget: int | None = None):
        self.tokenizer, self.width = tokenizer, width
        self.states = [None if g is None else Grounding(g, tokenizer, budget) for g in grammars]

    def __call__(self, input_ids, scores):
        import torch  # the [lm] extra, as in LocalBackend

        ranked = torch.topk(scores, TOP_K, dim=-1).indices.tolist()
        for b, state in enumerate(self.states):
            if state is None:
                continue
            ids = input_ids[b, self.width :].tolist()
            if ids and ids[-1] == self.tokenizer.eos_token_id:
                continue  # finished: generate pads it
            text = self.tokenizer.decode(ids, skip_special_tokens=True)
            pick = state.pick(text, ids, ranked[b])
            if pick is not None:
                row = torch.full_like(scores[b], -math.inf)
                row[pick] = 0.0
                scores[b] = row
        return scores
