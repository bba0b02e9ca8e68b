"""Chat with the analyst about your own plants in a terminal (``rootscope chat [FILE ...]``).

``run_chat`` loads the files given, prints the ``banner`` (model, plants, commands) and
then answers each line with an ``analyst.Analyst`` session, streaming the rendered
answer and a warning when it failed the evidence check twice. Lines that start with
``/`` are commands (``COMMANDS``, ``HELP``): /evidence, /add FILE, /plants, /remove NAME,
/help, /quit. The session itself (plants, items, prompts, the checked answer) is
``rootscope.lm.analyst``; reading the files is ``rootscope.lm.plants``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from typing import TextIO

from ..errors import RootscopeError, shown
from .analyst import NO_PLANTS_HINT, Analyst
from .plants import needs_skeleton

COMMANDS = "/evidence, /add FILE, /plants, /remove NAME, /help, /quit"
HELP = """Ask any question about the loaded plants, for example:
  What is the total root length?
  True or false: the maximum depth is greater than 20 cm.
  Which plant has the most roots?
  Which root system type is this? A) tap B) fibrous
Commands:
  /evidence     show the evidence the model sees
  /add FILE     load a scan, an RSML file, a NAME.traits.json or a traits CSV
  /plants       list the loaded plants
  /remove NAME  drop a plant
  /help         this text
  /quit         leave (Ctrl-D and Ctrl-C too)"""


def _add(analyst: Analyst, path: str, say: Callable, name: str | None = None) -> None:
    if needs_skeleton(path):
        say(f"skeletonizing {shown(path)}...")  # seconds for a typical scan, longer for a big one
    try:
        names = analyst.add(path, name=name)
    except RootscopeError as e:
        say(f"error: {e}")
        return
    except KeyboardInterrupt:
        say(f"(stopped: {shown(path)} was not added)")
        return
    say(f"added {', '.join(names)} from {shown(path)}")
    for p in analyst.plants:
        if p.name in names and p.converted_from:
            say(f"  {p.name}: converted from {p.converted_from} to {p.units}, the unit of this session's plants")


def _list_plants(analyst: Analyst) -> str:
    if not analyst.plants:
        return NO_PLANTS_HINT
    return "\n".join(
        f"{p.name}  ({p.units}{f', converted from {p.converted_from}' if p.converted_from else ''}, "
        f"from {shown(p.source)})"
        for p in analyst.plants
    )


def _command(analyst: Analyst, line: str, say: Callable) -> bool:
    """Run a /command; return False when the session ends."""
    cmd, _, arg = line.partition(" ")
    arg = arg.strip()
    if cmd in ("/quit", "/exit"):
        return False
    if cmd == "/help":
        say(HELP)
    elif cmd == "/plants":
        say(_list_plants(analyst))
    elif cmd == "/evidence":
        say(analyst.evidence_text() if analyst.plants else NO_PLANTS_HINT)
    elif cmd == "/add":
        if arg:
            _add(analyst, arg, say)
        else:
            say("usage: /add FILE")
    elif cmd == "/remove":
        try:
            analyst.remove(arg)
            say(f"removed {arg}")
        except RootscopeError as e:
            say(f"error: {e}")
    else:
        say(f"unknown command {cmd}; commands: {COMMANDS}")
    return True


def _answer(analyst: Analyst, question: str, out: TextIO, say: Callable) -> None:
    if not analyst.plants:
        say(NO_PLANTS_HINT)
        return
    if analyst.backend is None:
        say("(loading the model...)")

    def show(text: str) -> None:
        out.write(text)
        out.flush()

    try:
        reply = analyst.ask(question, on_text=show)
    except RootscopeError as e:
        say(f"error: {e}")
        return
    except KeyboardInterrupt:  # Ctrl-C stops the answer, not the session
        say()
        say("(answer stopped)")
        return
    say()
    if reply.warning:
        say(f"warning: {reply.warning}")


def banner(analyst: Analyst) -> str:
    """Return the first lines of a chat: model, plants, commands."""
    names = ", ".join(p.name for p in analyst.plants)
    plants = f"{len(analyst.plants)} plant(s) loaded: {names}" if names else "no plants loaded"
    return f"rootscope chat with {analyst.model_name}; {plants}.\nAsk a question, or: {COMMANDS}"


def run_chat(
    analyst: Analyst,
    files: Iterable = (),
    *,
    input_fn: Callable[[str], str] = input,
    out: TextIO | None = None,
    names: Iterable = (),
) -> int:
    """Run the terminal chat: load ``files``, then answer lines until /quit, EOF or Ctrl-C
    at the prompt (Ctrl-C while an answer streams stops that answer only).

    ``names`` name the files' plants in order (``--name``). Each file that cannot be
    loaded is reported and skipped. ``out`` defaults to the current ``sys.stdout``.
    Returns the exit status, 0.
    """
    out = out or sys.stdout

    def say(text: str = "") -> None:
        print(text, file=out, flush=True)

    try:
        given = list(names)
        for k, f in enumerate(files):
            _add(analyst, str(f), say, given[k] if k < len(given) else None)
        say(banner(analyst))
        while True:
            try:
                line = input_fn("> ").strip()
            except EOFError:
                say()
                return 0
            if not line:
                continue
            if line.startswith("/"):
                if not _command(analyst, line, say):
                    return 0
            else:
                _answer(analyst, line, out, say)
    except KeyboardInterrupt:
        say()
        return 0
