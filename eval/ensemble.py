r"""Ensembles of trained agents: the manifest ``ensemble.yml`` and the mean of the members' actions.

An ensemble is K agents trained by the same command with different seeds (``astsmc-train
--seeds 0 1 ...``). As a policy it acts with the mean of the members' deterministic actions,

.. math::

    a(o) = \frac{1}{K} \sum_{k=1}^{K} \mu_k(o),

each mu_k in [-1, 1]^3 (SAC's squashed mean, TD3's actor), so a is in [-1, 1]^3 too. Averaging
cancels much of what each seed learned by chance (its own small offsets and overshoots) and
keeps what they share.

When the members are stable-baselines3 SAC or TD3 models with MLP actors of the same shape
(what ``astsmc-train`` writes), :class:`StackedActors` evaluates the K actors in one pass of
numpy ``matmul`` over stacked weights (float32, as torch computes them; equal to the members'
own ``predict`` to float32 round-off, tested), instead of K calls of SB3's ``predict``: for
the shipped ensemble of four (per-joint [128, 128] actors, 100 episodes = 300 rows a decision)
one call takes about 1.6 times one SB3 ``predict`` of one member (591 against 361 us), not 4
times.

The manifest is plain YAML beside the members' folders::

    combine: mean
    members:            # paths relative to the manifest
      - seed_0/best_model.zip
      - seed_1/best_model.zip
    seeds: [0, 1]       # optional, informative
    command: astsmc-train --algo sac --seeds 0 1 --out runs/residual-sac

Each member is a run's zip with its ``config.yml`` beside it, as :func:`astsmc_eval.policies.load_residual_agent`
reads any residual model; all members must share their residual settings.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field

from astsmc_eval.io import write_atomic
from astsmc_gym.datafiles import read_data_file
from astsmc_gym.schema import StrictModel, check

__all__ = ["MANIFEST", "MeanAgent", "StackedActors", "manifest_path", "read_manifest", "write_manifest"]

#: the manifest's file name in an ensemble's folder
MANIFEST = "ensemble.yml"


class StackedActors:
    """The deterministic actions of K MLP actors of one shape, computed together in numpy.

    Layer l of member k is h <- act(h W_lk + b_lk), with ReLU between layers and tanh at the
    end (SAC's squashed mean, TD3's output), then SB3's rescaling to the action space,
    low + (a + 1) (high - low) / 2. Weights are stacked as ``(K, n_in, n_out)``.
    """

    def __init__(self, weights: list[np.ndarray], biases: list[np.ndarray], low: np.ndarray, high: np.ndarray) -> None:
        self.weights, self.biases = weights, biases
        self.low, self.high = low.astype(np.float32), high.astype(np.float32)

    @classmethod
    def from_sb3(cls, models: Sequence[Any]) -> StackedActors | None:
        """The stacked actors of SB3 SAC/TD3 ``models``, or None when any is of another kind
        (another algorithm or architecture, a feature extractor other than flattening, or
        layer shapes that differ between members).
        """
        layers = [_mlp_layers(m) for m in models]
        if any(ls is None for ls in layers):
            return None
        shapes = {tuple(w.shape for w, _ in ls) for ls in layers}  # type: ignore[union-attr]
        spaces = {(m.action_space.low.tobytes(), m.action_space.high.tobytes()) for m in models}
        if len(shapes) != 1 or len(spaces) != 1:
            return None
        depth = len(layers[0])  # type: ignore[arg-type]
        weights = [np.stack([ls[i][0] for ls in layers]) for i in range(depth)]  # type: ignore[index]
        biases = [np.stack([ls[i][1] for ls in layers])[:, None, :] for i in range(depth)]  # type: ignore[index]
        return cls(weights, biases, models[0].action_space.low, models[0].action_space.high)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(K, m, n_actions)`` for observations ``(m, n_obs)``."""
        h = np.asarray(obs, dtype=np.float32).reshape(1, len(obs), -1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = np.matmul(h, w) + b
            h = np.tanh(h) if i == last else np.maximum(h, np.float32(0.0))
        return self.low + np.float32(0.5) * (h + np.float32(1.0)) * (self.high - self.low)


def _mlp_layers(model: Any) -> list[tuple[np.ndarray, np.ndarray]] | None:
    """(W as (n_in, n_out), b) of each linear layer of an SB3 SAC or TD3 actor, or None when
    the actor is not a flattening MLP with ReLU between layers and tanh at the end.
    """
    try:
        import torch.nn as nn
        from stable_baselines3 import SAC, TD3
        from stable_baselines3.common.torch_layers import FlattenExtractor
    except ImportError:  # pragma: no cover - the rl extra is what loads SB3 models at all
        return None
    actor = getattr(getattr(model, "policy", None), "actor", None)
    if actor is None or not isinstance(getattr(actor, "features_extractor", None), FlattenExtractor):
        return None
    if isinstance(model, SAC) and not getattr(actor, "use_sde", False):
        modules = [*actor.latent_pi, actor.mu, nn.Tanh()]
    elif isinstance(model, TD3):
        modules = list(actor.mu)
    else:
        return None
    layers, expect_linear = [], True
    for i, mod in enumerate(modules):
        if expect_linear:
            if not isinstance(mod, nn.Linear):
                return None
            w = mod.weight.detach().cpu().numpy().astype(np.float32).T.copy()
            layers.append((w, mod.bias.detach().cpu().numpy().astype(np.float32)))
        elif not isinstance(mod, nn.Tanh if i == len(modules) - 1 else nn.ReLU):
            return None
        expect_linear = not expect_linear
    return layers if expect_linear and layers else None  # ended on an activation


class MeanAgent:
    """K agents with SB3's ``predict`` acting as one: the mean of their deterministic actions.

    ``predict`` always takes the members' deterministic action (an ensemble's exploration
    would be a different thing); its signature is SB3's. Members that are SB3 SAC/TD3 models
    of one MLP shape are evaluated together by :class:`StackedActors`.
    """

    def __init__(self, agents: Sequence[Any]) -> None:
        if not agents:
            raise ValueError("ensemble: expected at least one member, got none")
        self.agents = list(agents)
        self.stacked = StackedActors.from_sb3(self.agents)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """The mean of the members' deterministic actions for ``observation`` (one or a batch)."""
        if self.stacked is not None:
            obs = np.asarray(observation, dtype=np.float32)
            single = obs.ndim == 1
            mean = self.stacked(obs.reshape(-1, obs.shape[-1])).mean(axis=0)
            return (mean[0] if single else mean), None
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


class ManifestData(StrictModel):
    """An ensemble manifest as written (strict types, no unknown keys)."""

    members: Annotated[list[Annotated[str, Field(min_length=1, max_length=4096)]], Field(min_length=1, max_length=64)]
    combine: Literal["mean"] = "mean"
    seeds: Annotated[list[Annotated[int, Field(ge=0)]], Field(max_length=64)] | None = None
    command: Annotated[str, Field(max_length=10_000)] | None = None


def read_manifest(path: str | Path) -> list[Path]:
    """The members' model files named by the manifest at ``path``, as absolute paths
    (member paths count from the manifest's folder, and must lie inside it).

    Raises:
        ValueError: one line naming the manifest, when it is missing, too large, not valid
            YAML, fails :class:`ManifestData` (unknown key, combination rule, member list,
            seeds), or names a file that is missing.
    """
    p = Path(path)
    where = f"ensemble {str(p)!r}"
    if not p.is_file():
        raise ValueError(f"{where}: no such file")
    spec = check(ManifestData, read_data_file(p, "ensemble"), where)
    files = [(p.parent / m).resolve() for m in spec.members]
    home = p.parent.resolve()
    outside = [m for m, f in zip(spec.members, files, strict=True) if not f.is_relative_to(home)]
    if outside:  # as write_manifest writes them: a shared manifest cannot reach files elsewhere
        raise ValueError(f"{where}: members must lie in the manifest's folder {str(home)!r}, got {outside}")
    missing = [m for m, f in zip(spec.members, files, strict=True) if not f.is_file()]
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
