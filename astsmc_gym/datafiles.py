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


def read_data_file(path: str | Path, kind: str) -> Any:
    """The parsed content of a ``.json`` file, or of a YAML file (any other suffix).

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
    return parse_yaml(text, where)


def parse_yaml(text: str, where: str) -> Any:
    """``yaml.safe_load(text)``, refusing aliases; errors name ``where`` in one line."""
    import yaml

    try:
        if "*" in text and any(isinstance(ev, yaml.AliasEvent) for ev in yaml.parse(text, Loader=yaml.SafeLoader)):
            raise ValueError(f"{where} uses YAML aliases (*name); write the values out")
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ValueError(f"{where} is not valid YAML: {' '.join(str(e).split())}") from None
    except RecursionError:
        raise ValueError(f"{where} is not valid YAML: nested too deeply") from None
