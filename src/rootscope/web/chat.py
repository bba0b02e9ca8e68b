"""The analyst behind the server: loaded once on the first question, a bounded number at work.

``AnalystService.slot()`` admits a generation: up to ``max_generations`` run at once, up
to ``max_waiting`` more wait (at most ``wait_seconds``) for one to finish, and any beyond
get ``Busy`` (the routes answer 503 with Retry-After), so a crowd of requests neither
hangs the server nor runs it out of memory.

``ask`` answers a question about stored plants with a ``lm.analyst.Analyst`` session (the
same evidence, prompt, streaming renderer and verifier as ``rootscope chat``), pushing
rendered text to a callback, and returns the reply with its ``citations``: each
``[[field]]`` the answer cites, with the plant, the value and its unit. ``generate``
streams the model's raw text for a prompt given whole (``rootscope chat --backend
openai`` builds its own evidence prompt and checks the answer itself).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from ..corpus.render import REF_RE, format_value, lookup, parse_ref
from ..errors import RootscopeError

MODEL_ID = "rootscope-analyst"


class Busy(Exception):
    """Every generation slot is taken and the waiting room is full (503)."""


class Slot:
    """A held generation slot; ``release`` is idempotent (a stream and its cleanup both call it)."""

    def __init__(self, service: AnalystService):
        self._service = service
        self._held = True

    def release(self) -> None:
        if self._held:
            self._held = False
            self._service._release()


class AnalystService:
    """See the module notes. ``model`` is a model directory (None: the shipped analyst)."""

    def __init__(
        self,
        model: str | None,
        max_generations: int = 2,
        max_waiting: int = 8,
        wait_seconds: float = 60,
        torch_threads: int | None = None,
    ):
        self.model = model
        self.torch_threads = torch_threads or max(1, (os.cpu_count() or 1) // max_generations)
        self.max_generations = max_generations
        self.max_waiting = max_waiting
        self.wait_seconds = wait_seconds
        self._backend = None
        self._load_lock = threading.Lock()
        self._cond = threading.Condition()
        self._active = 0
        self._waiting = 0

    # ---- admission

    def slot(self) -> Slot:
        """Return a generation slot, waiting for one when allowed; Busy otherwise."""
        with self._cond:
            if self._active < self.max_generations:
                self._active += 1
                return Slot(self)
            if self._waiting >= self.max_waiting:
                raise Busy
            self._waiting += 1
            try:
                deadline = time.monotonic() + self.wait_seconds
                while self._active >= self.max_generations:
                    left = deadline - time.monotonic()
                    if left <= 0 or not self._cond.wait(left):
                        if self._active >= self.max_generations:
                            raise Busy
                self._active += 1
                return Slot(self)
            finally:
                self._waiting -= 1

    def _release(self) -> None:
        with self._cond:
            self._active -= 1
            self._cond.notify()

    @property
    def active(self) -> int:
        return self._active

    # ---- the model

    @property
    def model_id(self) -> str:
        """The model's name on /v1/models: ``rootscope-analyst`` for the shipped one, else its folder's name."""
        return MODEL_ID if self.model is None else Path(self.model).name

    @property
    def loaded(self) -> bool:
        return self._backend is not None

    def backend(self):
        """Return the backend, loading it on the first call (one load however many ask at once)."""
        if self._backend is None:
            with self._load_lock:
                if self._backend is None:
                    from ..lm.default import load_backend  # torch: imported when a question comes

                    try:
                        backend = load_backend(self.model)
                        torch = getattr(backend, "torch", None)
                        if torch is not None:
                            torch.set_num_threads(self.torch_threads)
                        self._backend = backend
                    except ImportError as e:
                        raise RootscopeError(
                            f"the analyst needs the [lm] extra: pip install 'rootscope[lm]' ({e})"
                        ) from None
        return self._backend

    # ---- answers

    def analyst(self, plants: list):
        """Return an Analyst session holding stored plants (dicts of ``Store.plant``)."""
        from ..lm.analyst import Analyst

        a = Analyst(backend=self.backend())
        for p in plants:
            # the traits.json the job wrote: read with the RSML beside it, for the full evidence
            a.add(Path(p["out_dir"]) / f"{p['stem']}.traits.json", name=p["id"])
        return a

    def ask(self, plants: list, question: str, on_text: Callable[[str], None]) -> dict:
        """Answer ``question`` about ``plants``, streaming rendered text; return the result dict:
        text, raw, verdict ("passed"/"failed"), reasons, retried, warning, citations, units and
        the prompt the model saw."""
        a = self.analyst(plants)
        item = a.item(question)
        reply = a.ask(question, on_text=on_text)
        return {
            "text": reply.text,
            "raw": reply.raw,
            "verdict": "failed" if reply.reasons else "passed",
            "reasons": list(reply.reasons),
            "retried": reply.retried,
            "warning": reply.warning,
            "citations": citations(reply.raw, item, [p["id"] for p in plants]),
            "units": item["units"],
            "prompt": item["prompt"],
        }

    def generate(self, prompt: str, *, max_new_tokens: int, temperature: float, stop: list | None) -> Iterator[str]:
        """Stream the model's raw answer to a whole prompt."""
        return self.backend().generate(prompt, max_new_tokens=max_new_tokens, temperature=temperature, stop=stop)

    def count_tokens(self, text: str) -> int:
        tok = getattr(self._backend, "tokenizer", None)
        if tok is None:
            return len(text.split())
        return len(tok(text, add_special_tokens=False)["input_ids"])


def citations(raw: str, item: dict, plant_ids: list) -> list:
    """Return each distinct reference of an answer: {ref, field, plant (id), value, text, level, known}."""
    out, seen = [], set()
    for m in REF_RE.finditer(raw):
        if m.group(0) in seen:
            continue
        seen.add(m.group(0))
        k, name = parse_ref(m)
        e = lookup(item, k, name)
        index = (k or 1) - 1
        plant = plant_ids[index] if 0 <= index < len(plant_ids) and (k is not None or len(plant_ids) == 1) else None
        cite = {"ref": m.group(0), "field": name, "plant": plant, "known": e is not None}
        if e is not None:
            text = format_value(name, e["value"], item["units"], kind=e["kind"]) if e["kind"] != "read" else "read"
            cite.update(value=e["value"], text=text, level=e.get("level"))
        out.append(cite)
    return out
