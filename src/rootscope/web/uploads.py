"""Uploads: a multipart body streamed to disk as it arrives, with a size limit and safe names.

``receive_files`` reads the request body chunk by chunk through python-multipart's
parser and writes each file part straight to a folder; it never holds a file in memory.
The size limit is checked on the ``Content-Length`` first (a request that announces too
much is refused before its body is read) and then on the bytes as they come, so a body
without a length, or one that lies about it, stops at the limit too (``TooLarge``, 413).

``safe_name`` turns a client's file name into one that is safe on the server: the last
path component only (``../../etc/passwd`` -> ``passwd``, ``C:\\x\\scan.ply`` -> ``scan.ply``),
letters, digits, ``.``, ``-``, ``_`` and spaces, no leading dot, at most 100 characters with
the extension kept.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import AsyncIterator
from pathlib import Path

from python_multipart.multipart import MultipartParser, parse_options_header

#: the longest stored file name
MAX_NAME = 100


class TooLarge(Exception):
    """The upload is larger than the limit (413)."""


class BadUpload(Exception):
    """The request is not a multipart upload of files (400)."""


def safe_name(name: str | None, fallback: str = "upload") -> str:
    """Return a file name safe to store (see the module notes); never empty, never a path."""
    base = unicodedata.normalize("NFKC", str(name or "")).replace("\\", "/").split("/")[-1]
    base = re.sub(r"[^\w.\- ]", "_", base, flags=re.ASCII).strip(" .")
    base = re.sub(r"\.{2,}", ".", base)
    if not base or base.startswith("."):
        base = fallback + (Path(base).suffix if base else "")
    if len(base) > MAX_NAME:
        suffix = Path(base).suffix[:12]
        base = base[: MAX_NAME - len(suffix)] + suffix
    return base


def _unique(folder: Path, name: str, taken: set) -> str:
    stem, suffix, k = Path(name).stem, Path(name).suffix, 2
    out = name
    while out in taken or (folder / out).exists():
        out, k = f"{stem}_{k}{suffix}", k + 1
    taken.add(out)
    return out


async def receive_files(
    headers: dict, body: AsyncIterator[bytes], folder: Path, limit: int, field: str = "files"
) -> list:
    """Write the file parts of a multipart body into ``folder``; return [(original name, safe name, path)].

    Parts whose form name is not ``field`` (or "file") and parts without a file name are
    skipped. TooLarge past ``limit`` bytes of body, BadUpload when it is not multipart.
    """
    length = headers.get("content-length")
    if length is not None and length.isdigit() and int(length) > limit:
        raise TooLarge
    ctype, params = parse_options_header(headers.get("content-type", ""))
    boundary = params.get(b"boundary")
    if ctype != b"multipart/form-data" or not boundary:
        raise BadUpload("expected a multipart/form-data body with the files (form field 'files')")
    folder.mkdir(parents=True, exist_ok=True)
    files: list = []
    taken: set = set()
    state: dict = {"header": b"", "value": b"", "headers": {}, "out": None}

    def on_part_begin():
        state["headers"] = {}

    def on_header_field(data, start, end):
        state["header"] += data[start:end]

    def on_header_value(data, start, end):
        state["value"] += data[start:end]

    def on_header_end():
        state["headers"][state["header"].decode("latin-1").lower()] = state["value"]
        state["header"], state["value"] = b"", b""

    def on_headers_finished():
        _, disp = parse_options_header(state["headers"].get("content-disposition", b""))
        form = disp.get(b"name", b"").decode("utf-8", "replace")
        raw = disp.get(b"filename")
        if raw is None or form not in (field, "file"):
            state["out"] = None
            return
        original = raw.decode("utf-8", "replace")
        name = _unique(folder, safe_name(original), taken)
        path = folder / name
        state["out"] = open(path, "wb")  # noqa: SIM115 - closed in on_part_end or below
        files.append((original, name, path))

    def on_part_data(data, start, end):
        if state["out"] is not None:
            state["out"].write(data[start:end])

    def on_part_end():
        if state["out"] is not None:
            state["out"].close()
            state["out"] = None

    parser = MultipartParser(
        boundary,
        {
            "on_part_begin": on_part_begin,
            "on_header_field": on_header_field,
            "on_header_value": on_header_value,
            "on_header_end": on_header_end,
            "on_headers_finished": on_headers_finished,
            "on_part_data": on_part_data,
            "on_part_end": on_part_end,
        },
    )
    received = 0
    try:
        async for chunk in body:
            received += len(chunk)
            if received > limit:
                raise TooLarge
            parser.write(chunk)
        parser.finalize()
    except Exception as e:
        if state["out"] is not None:
            state["out"].close()
        for _, _, path in files:
            path.unlink(missing_ok=True)
        if isinstance(e, (TooLarge, BadUpload)):
            raise
        raise BadUpload(f"unreadable multipart body ({type(e).__name__}: {e})") from None
    if not files:
        raise BadUpload("no files in the upload (form field 'files')")
    return files
