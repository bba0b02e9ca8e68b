"""The skeleton PNGs of ``rootscope skeleton``, drawn in a second process on a second core.

matplotlib costs about 0.25 s to import and a picture about 0.2 s to draw; in one process
both add to every run of ``rootscope skeleton`` (2.12 s in all for a 30k-point scan, median
of ten on a quiet machine). With two cores the command starts a :class:`Drawer`'s child process at the first
scan with at least the contraction's budget of points (a skeleton of about a second): the
child imports matplotlib while this process computes the skeleton, then draws the picture
while this one writes the other four files (1.79 s, median of ten, the same PNG). Smaller
scans skeletonize faster than the child starts (about 0.7 s), so they draw here. A thread
cannot do this: the import holds the GIL that the skeleton's Python parts need (tried: 0.1
s gained at most).

The two processes speak over the child's stdin and stdout: one pickled request per
picture, ``(tree, path, points, title)``, and one pickled reply, ``("ok", path)`` or
``("error", message)``. The child writes the picture to the path it was given (the
scan's staged folder, so the five outputs are still published together) and exits when
its stdin closes. A picture not waited for (the scan's other files failed, or Ctrl-C) is
given up by killing the child before the staged folder is removed. If the child cannot be
started or dies, the pictures are drawn in this process, with the same code, so the output
is the same PNG either way. ``ROOTSCOPE_DRAW_IN_PROCESS=1`` draws in this process always.
"""

from __future__ import annotations

import os
import pickle
import signal
import struct
import subprocess
import sys
import threading
from pathlib import Path

from .errors import RootscopeError
from .skeleton.threads import cores

_HEADER = struct.Struct("<Q")


def _send(stream, obj) -> None:
    """Write one message to an unbuffered pipe (a raw write may take only part of it)."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[stream.write(view) :]


def _read_exactly(stream, size: int) -> bytes:
    parts, left = [], size
    while left:
        part = stream.read(left)
        if not part:
            raise EOFError("the other process closed its pipe")
        parts.append(part)
        left -= len(part)
    return b"".join(parts)


def _receive(stream):
    """Read one message from an unbuffered pipe; EOFError once the other end has closed it."""
    (size,) = _HEADER.unpack(_read_exactly(stream, _HEADER.size))
    return pickle.loads(_read_exactly(stream, size))  # noqa: S301 - our own child process, over its own pipes


def draw_tree(tree, path, points, title) -> str:
    """Draw one skeleton picture in this process (what the child runs for each request)."""
    from .render import render_tree_png

    return render_tree_png(tree, path, points=points, title=title)


def serve() -> None:
    """The child's loop: import matplotlib, then answer requests until stdin closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    import matplotlib.backends.backend_agg  # noqa: F401 - the import is what this process is for
    import matplotlib.collections  # noqa: F401
    import matplotlib.figure  # noqa: F401

    inp = os.fdopen(os.dup(0), "rb", buffering=0)
    out = os.fdopen(os.dup(1), "wb", buffering=0)  # the replies' own pipe; anything printed goes to stderr
    os.dup2(2, 1)
    while True:
        try:
            tree, path, points, title = _receive(inp)
        except EOFError:
            return
        try:
            reply = ("ok", draw_tree(tree, path, points, title))
        except Exception as e:  # noqa: BLE001 - every failure goes back to the parent as its message
            reply = ("error", f"{type(e).__name__}: {e}")
        try:
            _send(out, reply)
        except OSError:  # the parent stopped waiting (an interrupt, an error): nothing to tell
            return


def available() -> bool:
    """Whether pictures may go to a second process: two cores or more, and
    ``ROOTSCOPE_DRAW_IN_PROCESS`` not set (set it to draw in the command's own process)."""
    return cores() >= 2 and os.environ.get("ROOTSCOPE_DRAW_IN_PROCESS", "") in ("", "0")


class Drawer:
    """Draws skeleton PNGs in a child process, once :meth:`start` has started one.

    Use as a context manager around a run. :meth:`draw` returns a callable that waits for
    the picture (it raises RootscopeError with the child's message if drawing failed); a
    picture that is not waited for (the scan failed or was interrupted in between) must be
    given up with :meth:`abandon` before its folder is removed. ``enabled`` (default:
    :func:`available`) says whether :meth:`start` may start the child at all.
    """

    def __init__(self, enabled: bool | None = None):
        self._proc: subprocess.Popen | None = None
        self._busy = False  # a request was sent and its reply not read
        self._may_start = available() if enabled is None else enabled

    def start(self) -> bool:
        """Start the child (once; it needs about 0.7 s of a second core to be ready).

        Worth it only before a skeleton that takes longer than that: ``rootscope skeleton``
        starts it at the first scan with at least the contraction's point budget. Returns
        whether pictures now go to the child.
        """
        if self._may_start:
            self._may_start = False  # one child per run: a dead one is not restarted
            self._start()
        return self.in_child

    @property
    def in_child(self) -> bool:
        """Whether pictures go to the child process (False: drawn in this one)."""
        return self._proc is not None and self._proc.poll() is None

    def _start(self) -> None:
        src = str(Path(__file__).resolve().parent.parent)  # the child imports this same rootscope
        code = (  # Ctrl-C is the parent's to handle, from the child's first line on
            "import signal; signal.signal(signal.SIGINT, signal.SIG_IGN); "
            f"import sys; sys.path.insert(0, {src!r}); from rootscope.drawer import serve; serve()"
        )
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0
            )
        except OSError:
            self._proc = None

    def draw(self, tree, path, *, points=None, title=None):
        """Start drawing ``tree`` to ``path``; return a function that waits for it."""
        if self._busy:
            self.abandon()
        if self.in_child:
            try:
                _send(self._proc.stdin, (tree, os.fspath(path), points, title))
            except (OSError, ValueError):  # the child died: draw here instead
                self._stop(kill=True)
            else:
                self._busy = True
                return lambda: self._wait(tree, path, points, title)
        draw_tree(tree, path, points, title)
        return lambda: os.fspath(path)

    def _wait(self, tree, path, points, title) -> str:
        proc = self._proc
        if not self._busy or proc is None:  # given up in between: draw here
            return draw_tree(tree, path, points, title)
        try:
            status, value = _receive(proc.stdout)
        except (OSError, EOFError, pickle.UnpicklingError):  # the child died: draw here instead
            self._stop(kill=True)
            return draw_tree(tree, path, points, title)
        self._busy = False
        if status != "ok":
            raise RootscopeError(f"cannot draw the skeleton picture: {value}", os.fspath(path))
        return value

    def abandon(self) -> None:
        """Give up a picture not waited for: the child is stopped before it can write more.

        Call it before removing the folder the picture goes to; later pictures are drawn
        in this process. Nothing happens when no picture is outstanding.
        """
        if self._busy:
            self._stop(kill=True)

    def _stop(self, kill: bool = False) -> None:
        proc, self._proc, self._busy = self._proc, None, False
        if proc is None:
            return
        if kill:
            proc.kill()
        for stream in (proc.stdin, proc.stdout):
            try:
                if stream is not None:
                    stream.close()
            except OSError:
                pass
        if kill:
            proc.wait()
        else:  # it exits when it reads the end of its stdin; a run does not wait for its
            # ~0.1 s of tearing down (nothing of it is left to write): a daemon thread reaps it
            threading.Thread(target=proc.wait, name="rootscope-drawer-reaper", daemon=True).start()

    def close(self) -> None:
        """End the child process (killed if a picture is still outstanding)."""
        self._stop(kill=self._busy)

    def __enter__(self) -> Drawer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
