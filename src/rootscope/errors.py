"""The exception and warning types that carry a message meant for the user."""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager


def shown(path) -> str:
    """Return ``path`` as text every output can carry (terminal, PNG title, CSV, JSON, XML).

    A file name that is not valid UTF-8 reaches Python with surrogate escapes; those bytes
    are shown as ``\\xNN`` instead of failing the print (or the PNG title) that meets them.
    """
    text = os.fsdecode(path) if isinstance(path, (bytes, os.PathLike)) else str(path)
    try:
        text.encode("utf-8")
        return text
    except UnicodeEncodeError:
        pass
    try:
        return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:  # a lone surrogate that is not an escaped byte
        return text.encode("utf-8", "backslashreplace").decode("utf-8")


class RootscopeError(Exception):
    """A problem with the user's input or settings.

    The message names the file (where there is one) and the problem, in one line,
    so the CLI can print it as ``rootscope: error: <message>`` and exit with 2.
    """

    def __init__(self, message: str, path=None):
        self.path = None if path is None else str(path)
        self.problem = message
        super().__init__(f"{shown(self.path)}: {message}" if self.path else message)


class RootscopeWarning(UserWarning):
    """A result that is computed but probably not what the user meant (units, non-root input).

    Raised with ``warnings.warn``; the CLI prints each as ``rootscope: warning: <message>``.
    """

    def __init__(self, message: str, path=None):
        self.path = None if path is None else str(path)
        super().__init__(f"{shown(self.path)}: {message}" if self.path else message)


def warn(message: str, path=None) -> None:
    """Issue a RootscopeWarning naming ``path`` (once per call: the filter is 'always')."""
    warnings.warn(RootscopeWarning(message, path), stacklevel=2)


@contextmanager
def collected_warnings() -> Iterator[list]:
    """Yield a list that receives the text of every RootscopeWarning issued inside the block.

    Other warnings pass through as usual. The CLI and the batch workers use it to report
    warnings as lines (a worker's warnings travel back to the parent with its row).
    """
    found: list = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RootscopeWarning)
        try:
            yield found
        finally:
            for w in caught:
                if isinstance(w.message, RootscopeWarning):
                    text = str(w.message)
                    if text not in found:
                        found.append(text)
                else:
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
