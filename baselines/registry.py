"""The built-in policies by name, and the policy specs the leaderboard accepts.

A policy spec is

* a built-in name: ``stsmc``, ``astsmc``, ``astsmc-equal-slope``, ``pid``, ``smc``, ``zero``;
* ``sb3:PATH.zip`` or ``sb3:PATH.zip:ALGO``: a trained stable-baselines3 model
  (see :mod:`eval.models` for what loading one does and risks);
* ``module:attribute``: any importable object with ``predict`` (or a class or factory that
  returns one; it is called with ``dt=`` when it accepts it).
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from typing import Any

from astsmc_gym.params import DT
from baselines.base import BatchedPolicy
from baselines.classical import PID, BoundaryLayerSMC, ZeroPolicy
from baselines.smc import ASTSMC, STSMC

__all__ = ["BUILTIN", "make_policy", "policy_label"]

#: factories of the built-in policies, given the control period [s]
BUILTIN: dict[str, Callable[[float], BatchedPolicy]] = {
    "stsmc": lambda dt: STSMC(dt=dt),
    "astsmc": lambda dt: ASTSMC(dt=dt),
    "astsmc-equal-slope": lambda dt: ASTSMC(n=STSMC().slope, dt=dt),
    "pid": lambda dt: PID(dt=dt),
    "smc": lambda dt: BoundaryLayerSMC(dt=dt),
    "zero": lambda dt: ZeroPolicy(dt=dt),
}


def policy_label(spec: str) -> str:
    """The name a policy spec goes by in the tables."""
    if spec.startswith("sb3:"):
        from pathlib import Path

        return Path(spec[4:].split(":")[0]).stem
    return spec


def make_policy(spec: str, dt: float = DT) -> Any:
    """A policy object from a spec (see the module docstring).

    Raises:
        ValueError: one line naming the spec and what is valid, for an unknown name, a
            module or attribute that cannot be imported, an object without ``predict``, or a
            model file that is missing or not a stable-baselines3 model.
    """
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"policy: expected a name, sb3:PATH or module:attribute, got {spec!r}")
    if spec in BUILTIN:
        return BUILTIN[spec](dt)
    if spec.startswith("sb3:"):
        from eval.models import load_sb3_policy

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
        f"unknown policy {spec!r}; valid policies are {list(BUILTIN)}, sb3:PATH.zip[:ALGO] or module:attribute"
    )
