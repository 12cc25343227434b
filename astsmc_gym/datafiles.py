"""Reading the project's data files (scenarios, suites): YAML or JSON, errors as one line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ["read_data_file"]


def read_data_file(path: str | Path, kind: str) -> Any:
    """The parsed content of a ``.json`` file, or of a YAML file (any other suffix).

    Raises:
        ValueError: naming the ``kind`` of file and its path, when it cannot be read or parsed.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ValueError(f"cannot read {kind} file {str(p)!r}: {e.strerror}") from None
    try:
        if p.suffix.lower() == ".json":
            return json.loads(text)
        import yaml

        return yaml.safe_load(text)
    except Exception as e:  # yaml.YAMLError / json.JSONDecodeError
        fmt = "JSON" if p.suffix.lower() == ".json" else "YAML"
        raise ValueError(f"{kind} file {str(p)!r} is not valid {fmt}: {e}") from None
