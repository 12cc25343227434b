r"""Ensembles of trained agents: the manifest ``ensemble.yml`` and the mean of the members' actions.

An ensemble is K agents trained by the same command with different seeds (``astsmc-train
--seeds 0 1 ...``). As a policy it acts with the mean of the members' deterministic actions,

.. math::

    a(o) = \frac{1}{K} \sum_{k=1}^{K} \mu_k(o),

each mu_k in [-1, 1]^3 (SAC's squashed mean, TD3's actor), so a is in [-1, 1]^3 too. Averaging
cancels much of what each seed learned by chance (its own small offsets and overshoots) and
keeps what they share.

The manifest is plain YAML beside the members' folders::

    combine: mean
    members:            # paths relative to the manifest
      - seed_0/best_model.zip
      - seed_1/best_model.zip
    seeds: [0, 1]       # optional, informative
    command: astsmc-train --algo sac --seeds 0 1 --out runs/residual-sac

Each member is a run's zip with its ``config.yml`` beside it, as :func:`baselines.registry.load_residual_agent`
reads any residual model; all members must share their residual settings.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from eval.io import write_atomic

__all__ = ["MANIFEST", "MeanAgent", "manifest_path", "read_manifest", "write_manifest"]

#: the manifest's file name in an ensemble's folder
MANIFEST = "ensemble.yml"
_COMBINE = ("mean",)


class MeanAgent:
    """K agents with SB3's ``predict`` acting as one: the mean of their deterministic actions.

    ``predict`` always asks the members for their deterministic action (an ensemble's
    exploration would be a different thing); its signature is SB3's.
    """

    def __init__(self, agents: Sequence[Any]) -> None:
        if not agents:
            raise ValueError("ensemble: expected at least one member, got none")
        self.agents = list(agents)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """The mean of the members' deterministic actions for ``observation``."""
        actions = [np.asarray(a.predict(observation, deterministic=True)[0], dtype=np.float64) for a in self.agents]
        return np.mean(actions, axis=0), None


def manifest_path(path: str | Path) -> Path | None:
    """The manifest that ``path`` names (the file itself, or ``ensemble.yml`` in a folder),
    or None when ``path`` is not an ensemble.
    """
    p = Path(path)
    if p.is_dir() and (p / MANIFEST).is_file():
        return p / MANIFEST
    if p.suffix in (".yml", ".yaml"):
        return p
    return None


def read_manifest(path: str | Path) -> list[Path]:
    """The members' model files named by the manifest at ``path``, as absolute paths.

    Raises:
        ValueError: one line naming the manifest, when it is missing, not valid YAML, has an
            unknown key or combination rule, lists no member, or names a file that is missing.
    """
    import yaml

    p = Path(path)
    where = f"ensemble {str(p)!r}"
    if not p.is_file():
        raise ValueError(f"{where}: no such file")
    try:
        data = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise ValueError(f"{where}: not valid YAML ({e})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping with 'members', got {type(data).__name__}")
    unknown = sorted(set(data) - {"combine", "members", "seeds", "command"})
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; valid keys are ['combine', 'command', 'members', 'seeds']")
    combine = data.get("combine", "mean")
    if combine not in _COMBINE:
        raise ValueError(f"{where}: combine: expected one of {list(_COMBINE)}, got {combine!r}")
    members = data.get("members")
    if not isinstance(members, list) or not members or not all(isinstance(m, str) and m for m in members):
        raise ValueError(f"{where}: members: expected a non-empty list of model paths, got {members!r}")
    files = [(p.parent / m).resolve() for m in members]
    missing = [m for m, f in zip(members, files, strict=True) if not f.is_file()]
    if missing:
        raise ValueError(f"{where}: member model files missing: {missing}")
    return files


def write_manifest(path: str | Path, members: Sequence[str | Path], **extra: Any) -> Path:
    """Write the manifest at ``path`` (atomically); ``members`` are made relative to its folder.
    ``extra`` may give ``seeds`` and ``command``.
    """
    import yaml

    p = Path(path)
    rel = [Path(m).resolve().relative_to(p.parent.resolve()).as_posix() for m in members]
    data = {"combine": "mean", "members": rel, **extra}
    return write_atomic(p, yaml.safe_dump(data, sort_keys=False))
