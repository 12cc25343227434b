"""Atomic output files and folders: written to a temporary file (or folder) beside the target,
then renamed (or swapped in), so that an interrupted run, a full disk or a failing writer never
leaves a half-written result, a mix of old and new files, or a stray temporary file.

* :func:`write_with`, :func:`write_atomic`, :func:`write_json_atomic`: one file;
* :func:`write_folder_atomic`: a set of files, swapped in as one folder;
* :func:`sigterm_raises`: SIGTERM raises :class:`Terminated` (a ``KeyboardInterrupt``), so the
  clean-ups above run on ``kill`` as they do on Ctrl-C;
* :func:`check_writable`, :func:`check_out_dir`, :func:`check_swap_dir`, :func:`check_block`:
  the checks a command makes of its output paths before it does any work;
* :func:`lock_folder`: a run folder's one writer (``OUT/.lock``).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import json
import os
import shutil
import signal
import stat
import tempfile
import threading
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout

__all__ = [
    "LOCK_NAME",
    "Terminated",
    "check_block",
    "check_out_dir",
    "check_swap_dir",
    "check_writable",
    "lock_folder",
    "read_block",
    "replace_block",
    "sigterm_raises",
    "write_atomic",
    "write_folder_atomic",
    "write_json_atomic",
    "write_with",
]

LOCK_NAME = ".lock"  #: a run folder's lock file (filelock)

#: the signals deferred while a clean-up or a swap must not be cut short
_DEFERRED = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back for the block (they arrive, once, when it ends), so a
    rename-and-remove is never interrupted halfway; a no-op where signal masks do not exist.
    """
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _DEFERRED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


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
        with _signals_deferred():
            os.replace(tmp, target)
    except BaseException:
        with _signals_deferred():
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


def _block_span(text: str, start: str, end: str, where: str) -> tuple[int, int]:
    """``(i, j)``: ``text[i:j]`` is the block from marker ``start`` through marker ``end``.

    Raises:
        ValueError: ``WHERE: ...`` when a marker is missing, ``start`` appears more than once,
            or ``end`` does not follow it.
    """
    n = text.count(start)
    i = text.find(start)
    j = text.find(end, i + len(start)) if i >= 0 else -1
    if n == 0 or j < 0:
        raise ValueError(f"{where}: no {start} ... {end} block to update")
    if n > 1:
        raise ValueError(f"{where}: {start} appears {n} times; expected one {start} ... {end} block")
    return i, j + len(end)


def _read_text(p: Path, where: str) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{where}: not UTF-8 text (byte {e.start}); expected a Markdown file") from None


def replace_block(path: str | Path, start: str, end: str, block: str) -> Path:
    """Rewrite ``path`` with the text from marker ``start`` to marker ``end`` (both kept)
    replaced by ``block`` (which must begin with ``start`` and end with ``end``), atomically.

    Raises:
        ValueError: when ``path`` lacks either marker (or has ``start`` twice), or ``block``
            does not begin with ``start`` and end with ``end`` or holds another marker.
    """
    p = Path(path)
    where = repr(str(p))
    if not (block.startswith(start) and block.endswith(end)) or block.count(start) != 1 or block.count(end) != 1:
        raise ValueError(f"{where}: the new block must be one {start} ... {end} block")
    text = _read_text(p, where)
    i, j = _block_span(text, start, end, where)
    return write_atomic(p, text[:i] + block + text[j:])


def read_block(path: str | Path, start: str, end: str) -> str:
    """The text of ``path`` from marker ``start`` through marker ``end``.

    Raises:
        ValueError: as :func:`replace_block`, for a file without one such block.
    """
    p = Path(path)
    text = _read_text(p, repr(str(p)))
    i, j = _block_span(text, start, end, repr(str(p)))
    return text[i:j]


def check_block(path: str | Path, start: str, end: str, flag: str) -> Path:
    """Check, before any work and without writing, that ``path`` is an existing UTF-8 file with
    one ``start`` ... ``end`` block that :func:`replace_block` can rewrite in its folder.

    Raises:
        ValueError: ``FLAG: PATH ...`` naming what is wrong: missing, a folder, not writable,
            not text, or no such block.
    """
    p = Path(path)
    expected = f"a Markdown file with a {start} ... {end} block"
    if p.is_dir():
        raise ValueError(f"{flag}: {str(p)!r} is a folder; expected {expected}")
    if not p.is_file():
        raise ValueError(f"{flag}: {str(p)!r} does not exist; expected {expected}")
    check_writable(p, flag, expected, is_file=True)
    where = f"{flag}: {str(p)!r}"
    _block_span(_read_text(p, where), start, end, where)
    return p


def check_out_dir(path: str | Path) -> Path:
    """Check, before any work and without writing anything, that the output folder ``path``
    is a folder that exists and is writable, or can be created.

    Raises:
        ValueError: naming ``path`` when it is a file, lies under a file, or is not writable.
    """
    return check_writable(path, "--out", "a folder")


def check_writable(path: str | Path, flag: str, expected: str, *, is_file: bool = False) -> Path:
    """Check, leaving nothing behind, that ``path`` (a folder, or a file with ``is_file``) can
    be written: its nearest existing ancestor (itself, for a folder) is a folder that accepts a
    new file. Permissions are not enough (root passes every ``os.access`` check, and /proc
    refuses files whatever they say), so a nameless temporary file is made there and removed.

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
    refused = not os.access(existing, os.W_OK | os.X_OK)
    if not refused:
        try:
            with tempfile.TemporaryFile(dir=existing):
                pass
        except OSError:
            refused = True
    if refused:
        raise ValueError(f"{flag}: {str(p)!r} is not writable ({str(existing)!r} refuses new files)")
    return p


def check_swap_dir(path: str | Path, flag: str, owned: Collection[str] = ()) -> Path:
    """Check, before any work and without writing, that the folder ``path`` can be replaced as
    a whole by :func:`write_folder_atomic`: it is a folder or does not exist yet, the folder
    beside it takes new entries (the new set is made there), it is neither the current folder
    nor one that holds it, and it holds nothing but files named in ``owned`` (a previous run's
    outputs: the swap removes everything else in it too).

    Raises:
        ValueError: ``FLAG: PATH ...`` naming what is wrong and what was expected.
    """
    p = check_writable(path, flag, "a folder")
    real = Path(os.path.realpath(p))
    cwd = Path(os.path.realpath(Path.cwd()))
    if real == cwd or real in cwd.parents:
        raise ValueError(f"{flag}: {str(p)!r} is the current folder or holds it; expected an output folder of its own")
    existing = next(q for q in (real.parent, *real.parent.parents) if q.exists())
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{flag}: {str(p)!r} cannot be replaced: {str(existing)!r} refuses new files")
    if real.is_dir():
        strays = sorted(e.name for e in real.iterdir() if e.name not in owned or not e.is_file() or e.is_symlink())
        if strays:
            mine = f"the files {sorted(owned)}" if owned else "nothing"
            raise ValueError(
                f"{flag}: {str(p)!r} holds {strays[:5]}{' ...' if len(strays) > 5 else ''}, not only {mine} of a "
                "previous run; it is replaced as a whole: expected a new folder, an empty one or a previous run's"
            )
    return p


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised by the handler that :func:`sigterm_raises` installs. A
    ``KeyboardInterrupt``, so every clean-up (and the CLI contract's exit 130) treats
    ``kill`` as it treats Ctrl-C.
    """


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """For the block, SIGTERM raises :class:`Terminated` in the main thread (so ``finally``
    clauses remove temporary files); the previous handler is restored afterwards. A no-op
    outside the main thread (where Python cannot set handlers).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise Terminated(f"signal {signum}")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL if old is None else old)


_AT_FDCWD = -100  #: <fcntl.h>: paths relative to the current folder
_RENAME_EXCHANGE = 2  #: <linux/fs.h>: swap the two paths atomically
_NO_EXCHANGE = {errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP}  #: kernel or filesystem lacks it


def _renameat2() -> Any:
    """The C library's ``renameat2`` (Linux, glibc >= 2.28), or None."""
    if not hasattr(_renameat2, "fn"):
        fn = None
        if os.uname().sysname == "Linux":
            try:
                libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
                fn = getattr(libc, "renameat2", None)
            except OSError:
                fn = None
            if fn is not None:
                fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
                fn.restype = ctypes.c_int
        _renameat2.fn = fn  # type: ignore[attr-defined]
    return _renameat2.fn  # type: ignore[attr-defined]


def _exchange(a: Path, b: Path) -> bool:
    """Swap the paths ``a`` and ``b`` (both existing) in one atomic step; False when the
    system or the filesystem cannot (then nothing has changed).

    Raises:
        OSError: when the exchange is possible but fails.
    """
    fn = _renameat2()
    if fn is None:
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in _NO_EXCHANGE:
        return False
    raise OSError(err, os.strerror(err), str(b))


def _swap_in(new: Path, target: Path) -> Path | None:
    """Put the folder ``new`` at ``target``; returns where the old ``target`` now is (to be
    removed), None when there was none. Atomic with :func:`_exchange`; otherwise two renames
    (the old folder aside, the new one in), with the old one put back if the second fails.
    """
    if not os.path.lexists(target):
        os.rename(new, target)  # fails (ENOTEMPTY) if a non-empty folder appeared meanwhile
        return None
    if _exchange(new, target):
        return new
    aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
    try:
        os.rename(target, aside)  # a folder may replace an empty folder
    except BaseException:
        os.rmdir(aside)
        raise
    try:
        os.rename(new, target)
    except BaseException:
        os.rename(aside, target)
        raise
    return aside


def _remove(path: Path) -> None:
    if os.path.lexists(path):
        shutil.rmtree(path, ignore_errors=True)


def _unchanged(e: OSError, tmp: Path, target: Path) -> OSError:
    """``e`` (raised while writing into ``tmp``) as a one-line error naming the file it meant
    (in ``target``) and saying that ``target`` was left as it was.
    """
    name = str(e.filename) if e.filename else ""
    meant = str(target / os.path.relpath(name, tmp)) if name.startswith(str(tmp) + os.sep) else name or str(target)
    return OSError(e.errno, f"{e.strerror or e} writing {meant!r}; {str(target)!r} is unchanged")


def write_folder_atomic(path: str | Path, writer: Callable[[Path], None]) -> Path:
    """Make the folder ``path`` anew: ``writer(tmp)`` writes the whole set of files into a
    fresh folder ``tmp`` beside ``path``, which then takes the place of ``path`` in one atomic
    exchange (``renameat2(RENAME_EXCHANGE)`` on Linux; elsewhere two renames), and the old set
    is removed. A reader sees the old set or the new one, never a mix.

    If ``writer`` fails or the process is interrupted (Ctrl-C, or SIGTERM under
    :func:`sigterm_raises`), ``path`` is left as it was and the temporary folder removed; the
    swap and the removals run with SIGINT and SIGTERM held back. An ``OSError`` of ``writer``
    (a full disk) is re-raised as one line naming the file and that ``path`` is unchanged. A
    symlink ``path`` is followed: its target folder is the one replaced.

    Returns:
        ``path``.

    Raises:
        ValueError: when ``path`` is a file.
    """
    given = Path(path)
    target = Path(os.path.realpath(given)) if given.is_symlink() else given.absolute()
    if os.path.lexists(target) and not target.is_dir():
        raise ValueError(f"{str(given)!r} is a file; expected a folder to replace")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        try:
            writer(tmp)
        except OSError as e:
            raise _unchanged(e, tmp, target) from e
        os.chmod(tmp, stat.S_IMODE(target.stat().st_mode) if target.is_dir() else 0o777 & ~_umask())
        with _signals_deferred():
            old = _swap_in(tmp, target)
            if old is not None:
                _remove(old)
    finally:
        with _signals_deferred():
            _remove(tmp)
    return given


def lock_folder(out: Path, command: str) -> FileLock:
    """Take ``out/.lock`` (:data:`LOCK_NAME`, the folder must exist) for this process, without
    waiting; release it (``with`` or ``.release()``) when done.

    Raises:
        ValueError: one line naming the folder, when another process (of ``command``) holds it.
    """
    lock = FileLock(str(Path(out) / LOCK_NAME), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise ValueError(
            f"--out: {str(out)!r} is in use by another {command} (lock {Path(out) / LOCK_NAME}); "
            "wait for it or choose another folder"
        ) from None
    return lock
