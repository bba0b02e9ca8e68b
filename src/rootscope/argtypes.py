"""argparse ``type=`` converters shared by the rootscope command and its ``qa`` and ``lm``
subcommands: each refuses a bad value with a one-line message argparse prints."""

from __future__ import annotations

import argparse


def positive_int(text: str, least: int = 1) -> int:
    """A whole number >= ``least`` (1 by default)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < least:
        raise argparse.ArgumentTypeError(f"must be at least {least}, got {v}")
    return v


def nonnegative_int(text: str) -> int:
    """A whole number >= 0."""
    return positive_int(text, 0)


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return v


def vector(text: str) -> tuple:
    """Three numbers, comma or blank separated: ``0,0,1``."""
    try:
        v = tuple(float(x) for x in text.replace(",", " ").split())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three numbers like 0,0,1, got {text!r}") from None
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers like 0,0,1, got {text!r}")
    return v
