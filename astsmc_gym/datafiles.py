"""Reading the project's data files (scenarios, suites, configs): YAML or JSON, errors as one line.

A data file is data: YAML is read with ``yaml.safe_load`` (no Python tags), and refused when it
is larger than :data:`~astsmc_gym.schema.MAX_FILE_BYTES` or uses aliases (``*name``: a few
hundred bytes of nested aliases expand to billions of entries). Every file is read through
:func:`read_regular`: only a regular file (or a symlink to one) is opened, never a folder, a
FIFO (which would block the read forever) or a device such as ``/dev/zero``, and at most
``limit + 1`` bytes are read.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

from astsmc_gym.schema import MAX_FILE_BYTES

__all__ = ["describe", "open_regular", "parse_data", "parse_yaml", "read_data_file", "read_json", "read_regular"]


def read_data_file(path: str | Path, kind: str, *, ordered_pairs: bool = False) -> Any:
    """The parsed content of a ``.json`` file, or of a YAML file (any other suffix; see
    :func:`parse_yaml` for ``ordered_pairs``).

    Raises:
        ValueError: naming the ``kind`` of file and its path, when it is not a regular file
            (a folder, a FIFO, a device), cannot be read or parsed, is larger than
            :data:`~astsmc_gym.schema.MAX_FILE_BYTES`, or is YAML with aliases.
    """
    p = Path(path)
    where = f"{kind} file {str(p)!r}"
    raw = read_regular(p, MAX_FILE_BYTES, where)
    return parse_data(raw, where, json_format=p.suffix.lower() == ".json", ordered_pairs=ordered_pairs)


def read_json(path: str | Path, limit: int, where: str) -> Any:
    """The JSON content of the regular file ``path`` of at most ``limit`` bytes.

    Raises:
        ValueError: one line naming ``where``, as :func:`read_regular` does, or when the file
            is not UTF-8 JSON.
    """
    return parse_data(read_regular(Path(path), limit, where), where, json_format=True)


def parse_data(raw: bytes, where: str, *, json_format: bool, ordered_pairs: bool = False) -> Any:
    """``raw`` (UTF-8) parsed as JSON, or as YAML by :func:`parse_yaml`; errors name ``where``."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{where} is not UTF-8 text ({e.reason} at byte {e.start})") from None
    if json_format:
        try:
            return json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"{where} is not valid JSON: {e}") from None
        except RecursionError:
            raise ValueError(f"{where} is not valid JSON: nested too deeply") from None
    return parse_yaml(text, where, ordered_pairs=ordered_pairs)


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


def open_regular(path: Path, where: str) -> int:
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
    fd = open_regular(path, where)
    try:
        with os.fdopen(fd, "rb") as f:
            raw = f.read(limit + 1)
    except OSError as e:
        raise ValueError(f"{where}: cannot read ({e.strerror})") from None
    if len(raw) > limit:
        raise ValueError(f"{where}: larger than the limit of {limit} bytes")
    return raw


#: the one Python tag :func:`parse_yaml` reads with ``ordered_pairs``: rl_zoo3 saves a run's
#: config.yml as an OrderedDict of [key, value] pairs; it is built as a plain dict, nothing is called
_ORDERED_DICT_TAG = "tag:yaml.org,2002:python/object/apply:collections.OrderedDict"


def parse_yaml(text: str, where: str, *, ordered_pairs: bool = False) -> Any:
    """``yaml.safe_load(text)``, refusing aliases; errors name ``where`` in one line.

    With ``ordered_pairs``, rl_zoo3's ``!!python/object/apply:collections.OrderedDict`` (a
    list of [key, value] pairs) reads as a dict; every other Python tag is still refused.
    """
    import yaml

    loader: Any = yaml.SafeLoader
    if ordered_pairs:

        class _PairsLoader(yaml.SafeLoader):
            pass

        def pairs(load: yaml.SafeLoader, node: yaml.Node) -> dict[Any, Any]:
            args = load.construct_sequence(node, deep=True)  # apply's arguments: ([pairs],)
            items = args[0] if len(args) == 1 and isinstance(args[0], list) else None
            if items is None or not all(isinstance(i, list) and len(i) == 2 and isinstance(i[0], str) for i in items):
                raise yaml.constructor.ConstructorError(None, None, "expected [key, value] pairs", node.start_mark)
            return dict(items)

        _PairsLoader.add_constructor(_ORDERED_DICT_TAG, pairs)
        loader = _PairsLoader
    try:
        if "*" in text and any(isinstance(ev, yaml.AliasEvent) for ev in yaml.parse(text, Loader=loader)):
            raise ValueError(f"{where} uses YAML aliases (*name); write the values out")
        return yaml.load(text, Loader=loader)  # a SafeLoader, with at most one data-only constructor
    except yaml.YAMLError as e:
        raise ValueError(f"{where} is not valid YAML: {' '.join(str(e).split())}") from None
    except RecursionError:
        raise ValueError(f"{where} is not valid YAML: nested too deeply") from None
