"""Reading a run folder's own files with a stated limit, and only from regular files.

Every JSON or YAML file that ``astsmc_train`` reads back is read through here or through
:func:`astsmc_gym.datafiles.read_data_file` (configs and ``args.yml``, at most
:data:`~astsmc_gym.schema.MAX_FILE_BYTES`). Here a file must be a regular file (a symlink to
one is one): a folder, a FIFO, a device such as ``/dev/zero`` or a dangling symlink is refused
before it is opened, and at most ``limit + 1`` bytes are ever read, so a hostile file costs at
most its limit in memory.

Limits: :data:`MAX_VALIDATION_BYTES` for ``validation.json`` (and, in
:mod:`astsmc_train.checkpoints`, ``MAX_SIDECAR_BYTES`` for a checkpoint's sidecar, which holds
a copy of it); :data:`MAX_LOG_TAIL_BYTES` of the end of an ensemble member's log.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

__all__ = ["MAX_LOG_TAIL_BYTES", "MAX_VALIDATION_BYTES", "describe", "read_json", "read_regular", "read_tail"]

#: the largest ``validation.json`` [bytes]: a point is about 150 bytes, so some 100 000 points
MAX_VALIDATION_BYTES = 15 * 2**20
#: what is read of the end of a log file [bytes] (its last line is reported)
MAX_LOG_TAIL_BYTES = 64 * 2**10


def describe(path: Path) -> str | None:
    """What ``path`` is: ``"file"`` (a regular file, or a symlink to one), ``"folder"``, None
    when there is nothing there, or what else it is ("a FIFO", "a device", "a dangling
    symlink", ...).
    """
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return "a dangling symlink" if os.path.islink(path) else None
    except OSError as e:  # a symlink loop, a name too long, no permission
        return f"unreadable ({e.strerror})"
    if stat.S_ISREG(mode):
        return "file"
    if stat.S_ISDIR(mode):
        return "folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _open_regular(path: Path, where: str) -> int:
    """A read-only descriptor of the regular file ``path`` (checked before and after opening:
    ``O_NONBLOCK`` keeps a FIFO swapped in between from blocking the open).
    """
    kind = describe(path)
    if kind != "file":
        what = {None: "missing", "folder": "a folder"}.get(kind, kind)
        raise ValueError(f"{where}: {what}; expected a regular file")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as e:
        raise ValueError(f"{where}: cannot read ({e.strerror})") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise ValueError(f"{where}: not a regular file")
    return fd


def read_regular(path: Path, limit: int, where: str) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them.

    Raises:
        ValueError: one line naming ``where``, when ``path`` is missing, is not a regular file,
            cannot be read or is larger than ``limit`` bytes.
    """
    fd = _open_regular(path, where)
    try:
        with os.fdopen(fd, "rb") as f:
            raw = f.read(limit + 1)
    except OSError as e:
        raise ValueError(f"{where}: cannot read ({e.strerror})") from None
    if len(raw) > limit:
        raise ValueError(f"{where}: larger than the limit of {limit} bytes")
    return raw


def read_json(path: Path, limit: int, where: str) -> Any:
    """The JSON content of the regular file ``path`` of at most ``limit`` bytes.

    Raises:
        ValueError: one line naming ``where``, as :func:`read_regular` does, or when the file
            is not UTF-8 JSON.
    """
    raw = read_regular(path, limit, where)
    try:
        return json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{where}: not valid JSON ({' '.join(str(e).split())})") from None
    except RecursionError:
        raise ValueError(f"{where}: not valid JSON (nested too deeply)") from None


def read_tail(path: Path, limit: int = MAX_LOG_TAIL_BYTES) -> str:
    """The last ``limit`` bytes (at most) of the regular file ``path``, as text ("" when it
    is not a readable regular file).
    """
    try:
        fd = _open_regular(path, str(path))
    except ValueError:
        return ""
    try:
        with os.fdopen(fd, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            f.seek(max(0, size - limit))
            return f.read(limit).decode("utf-8", errors="replace")
    except OSError:
        return ""
