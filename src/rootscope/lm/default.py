"""Which backend answers: the shipped default analyst, a model directory or an OpenAI model.

``default_model_dir`` is where the shipped analyst lives; ``load_backend`` returns the
backend a command line names (``--model``, ``--backend``, ``--base-url``, ``--device``).
Both implementations are imported here, so that ``backend`` (the interface and
``LocalBackend``) and ``openai_backend`` need not know each other's module.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import RootscopeError
from .backend import Backend, LocalBackend
from .openai_backend import OpenAIBackend

DEFAULT_DIR = Path(__file__).resolve().parent.parent / "data" / "analyst"
#: the 3.6 M-parameter analyst trained from scratch (the default before the pretrained one):
#: the fast tests' model and the ``tiny`` row of ``rootscope evaluate vqa``
TINY_DIR = DEFAULT_DIR.with_name("analyst_tiny")


def default_model_dir() -> Path:
    """Return the shipped analyst's directory (a LoRA adapter folder, or a whole model), or a
    clear error when it is missing."""
    if not any((DEFAULT_DIR / f).is_file() for f in ("config.json", "adapter_config.json")):
        raise RootscopeError(
            f"{DEFAULT_DIR}: the default analyst is not installed; "
            "train it with `rootscope lm train-default` or name --model DIR"
        )
    return DEFAULT_DIR


def load_backend(
    model: str | None = None,
    backend: str = "local",
    base_url: str | None = None,
    device: str | None = None,
    grounded: bool = True,
) -> Backend:
    """Return the backend a command line names: a local model directory (default: the
    shipped analyst) or an OpenAI(-compatible) model by name. ``grounded``: a local model
    decodes with ``rootscope.lm.grounding`` (a remote one cannot be constrained)."""
    if backend == "openai":
        if not model:
            raise RootscopeError("--backend openai needs --model NAME")
        return OpenAIBackend(model, base_url=base_url)
    if backend != "local":
        raise RootscopeError(f"unknown backend {backend!r} (local or openai)")
    return LocalBackend(default_model_dir() if model is None else model, device=device, grounded=grounded)
