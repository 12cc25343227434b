"""Reading the project's data files (scenarios, suites, configs): YAML or JSON, errors as one line.

A data file is data: YAML is read with ``yaml.safe_load`` (no Python tags), and refused when it
is larger than :data:`~astsmc_gym.schema.MAX_FILE_BYTES` or uses aliases (``*name``: a few
hundred bytes of nested aliases expand to billions of entries).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from astsmc_gym.schema import MAX_FILE_BYTES

__all__ = ["parse_yaml", "read_data_file"]


def read_data_file(path: str | Path, kind: str, *, ordered_pairs: bool = False) -> Any:
    """The parsed content of a ``.json`` file, or of a YAML file (any other suffix; see
    :func:`parse_yaml` for ``ordered_pairs``).

    Raises:
        ValueError: naming the ``kind`` of file and its path, when it cannot be read or parsed,
            is larger than :data:`~astsmc_gym.schema.MAX_FILE_BYTES`, or is YAML with aliases.
    """
    p = Path(path)
    where = f"{kind} file {str(p)!r}"
    try:
        with p.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise ValueError(f"cannot read {where}: {e.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ValueError(f"{where} is larger than the limit of {MAX_FILE_BYTES} bytes for a data file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{where} is not UTF-8 text ({e.reason} at byte {e.start})") from None
    if p.suffix.lower() == ".json":
        try:
            return json.loads(text)
        except (json.JSONDecodeError, RecursionError) as e:
            raise ValueError(f"{where} is not valid JSON: {e}") from None
    return parse_yaml(text, where, ordered_pairs=ordered_pairs)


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
