"""Reading a run folder's own files with a stated limit, and only from regular files.

Every JSON or YAML file that ``astsmc_train`` reads back is read through here or through
:func:`astsmc_gym.datafiles.read_data_file` (configs and ``args.yml``, at most
:data:`~astsmc_gym.schema.MAX_FILE_BYTES`). Both read through
:func:`astsmc_gym.datafiles.read_regular`: a folder, a FIFO, a device such as ``/dev/zero`` or
a dangling symlink is refused before it is opened, and at most ``limit + 1`` bytes are ever
read, so a hostile file costs at most its limit in memory.

Limits: :data:`MAX_VALIDATION_BYTES` for ``validation.json`` (and, in
:mod:`astsmc_train.checkpoints`, ``MAX_SIDECAR_BYTES`` for a checkpoint's sidecar, which holds
a copy of it); :data:`MAX_LOG_TAIL_BYTES` of the end of an ensemble member's log.
"""

from __future__ import annotations

import os
from pathlib import Path

from astsmc_gym.datafiles import describe, open_regular, read_json, read_regular

__all__ = ["MAX_LOG_TAIL_BYTES", "MAX_VALIDATION_BYTES", "describe", "read_json", "read_regular", "read_tail"]

#: the largest ``validation.json`` [bytes]: a point is about 150 bytes, so some 100 000 points
MAX_VALIDATION_BYTES = 15 * 2**20
#: what is read of the end of a log file [bytes] (its last line is reported)
MAX_LOG_TAIL_BYTES = 64 * 2**10


def read_tail(path: Path, limit: int = MAX_LOG_TAIL_BYTES) -> str:
    """The last ``limit`` bytes (at most) of the regular file ``path``, as text ("" when it
    is not a readable regular file).
    """
    try:
        fd = open_regular(path, str(path))
    except ValueError:
        return ""
    try:
        with os.fdopen(fd, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            f.seek(max(0, size - limit))
            return f.read(limit).decode("utf-8", errors="replace")
    except OSError:
        return ""
