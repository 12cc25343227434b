"""Atomic output files: written to a temporary file beside the target, then renamed, so that
an interrupted run never leaves a half-written result.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = [
    "check_out_dir",
    "check_writable",
    "read_block",
    "replace_block",
    "write_atomic",
    "write_json_atomic",
    "write_with",
]


def write_with(path: str | Path, writer: Callable[[str], None]) -> Path:
    """Call ``writer(tmp_path)`` to produce the file, then move it to ``path`` atomically.

    The temporary file is removed if ``writer`` fails or the process is interrupted.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=target.parent)
    os.close(fd)
    try:
        writer(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    return write_with(path, lambda tmp: Path(tmp).write_text(text))


def write_json_atomic(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    return write_atomic(path, json.dumps(data, indent=2) + "\n")


def replace_block(path: str | Path, start: str, end: str, block: str) -> Path:
    """Rewrite ``path`` with the text from marker ``start`` to marker ``end`` (both kept)
    replaced by ``block`` (which must begin with ``start`` and end with ``end``), atomically.

    Raises:
        ValueError: when ``path`` lacks either marker.
    """
    p = Path(path)
    text = p.read_text()
    if start not in text or end not in text:
        raise ValueError(f"{str(p)!r}: no {start} ... {end} block to update")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return write_atomic(p, head + block + tail)


def read_block(path: str | Path, start: str, end: str) -> str:
    """The text of ``path`` from marker ``start`` through marker ``end``."""
    text = Path(path).read_text()
    i = text.index(start)
    return text[i : text.index(end, i) + len(end)]


def check_out_dir(path: str | Path) -> Path:
    """Check, before any work and without writing anything, that the output folder ``path``
    is a folder that exists and is writable, or can be created.

    Raises:
        ValueError: naming ``path`` when it is a file, lies under a file, or is not writable.
    """
    return check_writable(path, "--out", "a folder")


def check_writable(path: str | Path, flag: str, expected: str, *, is_file: bool = False) -> Path:
    """Check, without writing, that ``path`` (a folder, or a file with ``is_file``) can be
    written: its nearest existing ancestor (itself, for a folder) is a writable folder.

    Raises:
        ValueError: ``FLAG: PATH ...; expected EXPECTED`` when it is the wrong kind, lies under
            a file, or is not writable.
    """
    p = Path(path)
    if is_file and p.is_dir():
        raise ValueError(f"{flag}: {str(p)!r} is a folder; expected {expected}")
    existing = next(q for q in ((p.parent if is_file else p), *p.absolute().parents) if q.exists())
    if not existing.is_dir():
        what = "is a file" if existing == p else f"lies under the file {str(existing)!r}"
        raise ValueError(f"{flag}: {str(p)!r} {what}; expected {expected}")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{flag}: {str(p)!r} is not writable ({str(existing)!r} refuses new files)")
    return p
