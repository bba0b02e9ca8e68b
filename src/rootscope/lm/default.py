"""Where the shipped default analyst lives."""

from __future__ import annotations

from pathlib import Path

from ..errors import RootscopeError

DEFAULT_DIR = Path(__file__).resolve().parent.parent / "data" / "analyst"


def default_model_dir() -> Path:
    """Return the shipped analyst's directory, or a clear error when it is missing."""
    if not (DEFAULT_DIR / "config.json").is_file():
        raise RootscopeError(f"{DEFAULT_DIR}: the default analyst is not installed; "
                             "train it with `rootscope lm train-default` or name --model DIR")
    return DEFAULT_DIR
