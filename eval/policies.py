"""The built-in policies by name, the policy specs the leaderboard accepts, and model loading.

A policy spec is

* a built-in name: ``stsmc``, ``astsmc``, ``astsmc-equal-slope``, ``astsmc-slow-adaptation``
  (Table 1's gains, kappa = :data:`~astsmc_baselines.smc.KAPPA_RAD`), ``pid-conservative``
  (the PID designed to stay below 9 V on a 10 deg step), ``pid-tuned`` (PID with
  feed-forward, gains tuned by ``astsmc-tune`` on the validation twins), ``dob`` (the
  disturbance-observer servo), ``oracle`` (knows each episode's true plant: the floor
  estimate), ``smc``, ``zero``;
* ``sb3:PATH.zip`` or ``sb3:PATH.zip:ALGO``: a trained stable-baselines3 model of the base
  env (see :mod:`astsmc_eval.models` for what loading one does and risks);
* ``residual:PATH.zip``: an agent trained on ``ThreeDofArmResidual-v0`` by ``astsmc-train``
  (its ``config.yml`` beside the zip gives the residual's settings), run on top of ASTSMC;
* ``residual:PATH/ensemble.yml`` (or the folder holding it): an ensemble trained by
  ``astsmc-train --seeds ...``, acting with the mean of its members' actions
  (:mod:`astsmc_eval.ensemble`);
* the shipped residual models by name (package data of this package, ``shipped/NAME/``,
  found with :mod:`importlib.resources`), e.g. ``residual-sac``;
* ``module:attribute``: any importable object with ``predict`` (or a class or factory that
  returns one; it is called with ``dt=`` when it accepts it).
"""

from __future__ import annotations

import importlib
import importlib.resources
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from astsmc_baselines.classical import PID, BoundaryLayerSMC, ZeroPolicy, tuned_pid_gains
from astsmc_baselines.dob import DOBServo
from astsmc_baselines.oracle import OracleServo
from astsmc_baselines.residual import astsmc_base
from astsmc_baselines.smc import ASTSMC, KAPPA_RAD, STSMC
from astsmc_eval.ensemble import MANIFEST, MeanAgent, manifest_path, read_manifest
from astsmc_eval.models import load_sb3_policy
from astsmc_gym.params import DT
from astsmc_gym.per_joint import JointSharedAgent
from astsmc_gym.policy import BatchedPolicy
from astsmc_gym.residual import ResidualAgentPolicy
from astsmc_gym.residual_env import ResidualSettings, residual_settings

__all__ = ["BUILTIN", "load_residual_agent", "make_policy", "needs_rl", "policy_label", "shipped_dir", "shipped_models"]

#: factories of the built-in policies, given the control period [s] and the suite they are
#: scored on (only ``pid-tuned`` uses it: its gains were tuned per test suite, on its validation twin)
BUILTIN: dict[str, Callable[[float, str | None], BatchedPolicy]] = {
    "stsmc": lambda dt, suite=None: STSMC(dt=dt),
    "astsmc": lambda dt, suite=None: ASTSMC(dt=dt),
    "astsmc-equal-slope": lambda dt, suite=None: ASTSMC(n=STSMC().slope, dt=dt),
    "astsmc-slow-adaptation": lambda dt, suite=None: ASTSMC(kappa=KAPPA_RAD, dt=dt),
    "pid-conservative": lambda dt, suite=None: PID(dt=dt),
    "pid-tuned": lambda dt, suite=None: PID(**tuned_pid_gains(suite), feedforward=True, dt=dt),
    "smc": lambda dt, suite=None: BoundaryLayerSMC(dt=dt),
    "zero": lambda dt, suite=None: ZeroPolicy(dt=dt),
    "dob": lambda dt, suite=None: DOBServo(dt=dt),
    "oracle": lambda dt, suite=None: OracleServo(dt=dt),
}


def shipped_dir() -> Path:
    """The folder of the shipped models (package data ``astsmc_eval/shipped``)."""
    return Path(str(importlib.resources.files("astsmc_eval").joinpath("shipped")))


def shipped_models() -> dict[str, Path]:
    """The residual models shipped with the package, by name: a folder's ``model.zip``, or
    its ``ensemble.yml`` (:mod:`astsmc_eval.ensemble`).
    """
    root = shipped_dir()
    found = [*root.glob("*/model.zip"), *root.glob(f"*/{MANIFEST}")]
    return {p.parent.name: p for p in sorted(found)}


def needs_rl(spec: str) -> bool:
    """Whether the policy ``spec`` is a learned model (it needs the ``rl`` extra to load)."""
    return spec.startswith(("sb3:", "residual:")) or spec in shipped_models()


def policy_label(spec: str) -> str:
    """The name a policy spec goes by in the tables."""
    if spec.startswith(("sb3:", "residual:")):
        path = Path(spec.split(":", 1)[1].split(".zip")[0])
        if path.suffix in (".yml", ".yaml"):
            path = path.with_suffix("")
        # a run's files (astsmc-train) and a shipped model go by their folder's name
        return path.parent.name if path.name in ("model", "best_model", "final_model", "ensemble") else path.name
    return spec


def load_residual_agent(path: str | Path, dt: float = DT) -> Any:
    """A residual agent saved by ``astsmc-train`` as a policy of the base env.

    Reads ``config.yml`` beside the zip (plain YAML) for the decision period, the residual
    limit, whether ASTSMC runs underneath and whether the agent is a per-joint policy
    (:mod:`astsmc_gym.per_joint`); the weights load as data (:mod:`astsmc_eval.models`). ``path`` may
    also be an ensemble's ``ensemble.yml`` or its folder (:mod:`astsmc_eval.ensemble`): each member
    loads as above, they must share their residual settings, and the policy acts with the
    mean of their actions.
    """
    manifest = manifest_path(path)
    if manifest is None:
        agent, settings, per_joint = _load_member(Path(path))
        return ResidualAgentPolicy.from_settings(
            JointSharedAgent(agent) if per_joint else agent, settings, dt, astsmc_base
        )
    files = read_manifest(manifest)
    members = [_load_member(p) for p in files]
    _, first, per_joint = members[0]
    theirs = {**first._asdict(), "per_joint": per_joint}
    for p, (_, settings, joint) in zip(files, members, strict=True):
        mine = {**settings._asdict(), "per_joint": joint}
        differ = [f"{k}: {mine[k]!r} vs {theirs[k]!r}" for k in mine if mine[k] != theirs[k]]
        if differ:
            msg = f"ensemble {str(manifest)!r}: member {str(p)!r} has other residual settings than the first"
            raise ValueError(f"{msg} ({', '.join(differ)})")
    agent = MeanAgent([a for a, _, _ in members])  # per joint: one mean over the members, split once
    return ResidualAgentPolicy.from_settings(JointSharedAgent(agent) if per_joint else agent, first, dt, astsmc_base)


def _load_member(p: Path) -> tuple[Any, Any, bool]:
    """One trained residual model: (the SB3 model, its residual settings, whether it is a
    per-joint policy).
    """
    cfg_path = p.with_name("config.yml")
    if not cfg_path.is_file():
        raise ValueError(f"residual model {str(p)!r}: no config.yml beside it (written by astsmc-train)")
    try:
        cfg = yaml.safe_load(cfg_path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ValueError(f"residual model {str(p)!r}: config.yml is not valid YAML ({e})") from None
    env = dict(cfg.get("env_kwargs") or {})
    own = {k: env[k] for k in ResidualSettings._fields if k in env}
    try:
        settings = residual_settings(**own)
    except ValueError as e:
        raise ValueError(f"residual model {str(p)!r}: config.yml's env_kwargs: {e}") from None
    return load_sb3_policy(p), settings, bool(cfg.get("per_joint", False))


def make_policy(spec: str, dt: float = DT, suite: str | None = None) -> Any:
    """A policy object from a spec (see the module docstring), for a control period ``dt`` [s]
    and, where a policy has per-suite settings (``pid-tuned``), the suite it will be scored on.

    Raises:
        ValueError: one line naming the spec and what is valid, for an unknown name, a
            module or attribute that cannot be imported, an object without ``predict``, or a
            model file that is missing or not a stable-baselines3 model.
    """
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"policy: expected a name, sb3:PATH or module:attribute, got {spec!r}")
    if spec in BUILTIN:
        return BUILTIN[spec](dt, suite)
    if spec in shipped_models():
        return load_residual_agent(shipped_models()[spec], dt)
    if spec.startswith("residual:"):
        return load_residual_agent(spec[len("residual:") :], dt)
    if spec.startswith("sb3:"):
        rest = spec[4:]
        path, _, algo = rest.partition(".zip:")
        path = path + ".zip" if algo else rest
        return load_sb3_policy(path, algo or None)
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        try:
            obj: Any = importlib.import_module(module_name)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except (ImportError, AttributeError) as e:
            raise ValueError(f"policy {spec!r}: cannot import it ({e})") from None
        if inspect.isclass(obj) or (callable(obj) and not hasattr(obj, "predict")):
            kwargs = {"dt": dt} if "dt" in inspect.signature(obj).parameters else {}
            obj = obj(**kwargs)
        if not callable(getattr(obj, "predict", None)):
            raise ValueError(f"policy {spec!r}: {type(obj).__name__} has no predict(observation, state, episode_start)")
        return obj
    raise ValueError(
        f"unknown policy {spec!r}; valid policies are {[*BUILTIN, *shipped_models()]}, sb3:PATH.zip[:ALGO], "
        "residual:PATH.zip, residual:PATH/ensemble.yml or module:attribute"
    )
