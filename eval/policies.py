"""The built-in policies by name, the policy specs the leaderboard accepts, and model loading.

A policy spec is

* a built-in name: ``stsmc``, ``astsmc``, ``astsmc-equal-slope``, ``astsmc-slow-adaptation``
  (Table 1's gains, kappa = :data:`~astsmc_baselines.smc.KAPPA_RAD`), ``pid-conservative``
  (the PID designed to stay below 9 V on a 10 deg step), ``pid-tuned`` (PID with
  feed-forward, gains tuned by ``astsmc-tune`` on the validation twins), ``dob-tuned`` and
  ``astsmc-tuned`` (the disturbance-observer servo and the ASTSMC, tuned likewise), ``dob`` (the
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
* ``tuned:PATH.json``: a gains file written by ``astsmc-tune`` (its ``best.json``), the
  controller it names with the tuned gains (:mod:`astsmc_baselines.tuned_gains`; plain JSON,
  nothing executed); it goes by its folder's name (``tuned:out/tune-dob/best.json`` is
  ``tune-dob``);
* ``module:attribute``: any importable object with ``predict`` (or a class or factory that
  returns one; it is called with ``dt=`` when it accepts it). The module is found as
  ``python -m`` would find it: the current folder comes first on ``sys.path`` for the import.

Each policy goes by a label in the tables (:func:`policy_label`, :func:`policy_labels`): a
built-in or shipped name, or a ``module:attribute`` spec, is its own label; a model file goes by
its run's folder (see :func:`policy_label`), and the labels of one run are made unique by adding
parent folders (:func:`policy_labels`).
"""

from __future__ import annotations

import importlib
import importlib.resources
import inspect
import os
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from astsmc_baselines.classical import PID, BoundaryLayerSMC, ZeroPolicy
from astsmc_baselines.dob import DOBServo
from astsmc_baselines.oracle import OracleServo
from astsmc_baselines.residual import astsmc_base
from astsmc_baselines.smc import ASTSMC, KAPPA_RAD, STSMC
from astsmc_baselines.tuned_gains import read_gains, shipped_gains, tuned_policy
from astsmc_eval.ensemble import MANIFEST, MeanAgent, manifest_path, read_manifest
from astsmc_eval.models import load_sb3_policy
from astsmc_gym.params import DT, N_JOINTS
from astsmc_gym.per_joint import JointSharedAgent
from astsmc_gym.policy import BatchedPolicy
from astsmc_gym.residual import ResidualAgentPolicy
from astsmc_gym.residual_env import ResidualSettings, residual_settings

__all__ = [
    "BUILTIN",
    "agent_policy",
    "joint_agent",
    "load_residual_agent",
    "load_residual_member",
    "make_policy",
    "needs_rl",
    "policy_label",
    "policy_labels",
    "shipped_dir",
    "shipped_models",
]

#: factories of the built-in policies, given the control period [s] and the suite they are
#: scored on (only the tuned rows use it: their gains were tuned per test suite, on its validation twin)
BUILTIN: dict[str, Callable[[float, str | None], BatchedPolicy]] = {
    "stsmc": lambda dt, suite=None: STSMC(dt=dt),
    "astsmc": lambda dt, suite=None: ASTSMC(dt=dt),
    "astsmc-equal-slope": lambda dt, suite=None: ASTSMC(n=STSMC().slope, dt=dt),
    "astsmc-slow-adaptation": lambda dt, suite=None: ASTSMC(kappa=KAPPA_RAD, dt=dt),
    "pid-conservative": lambda dt, suite=None: PID(dt=dt),
    "pid-tuned": lambda dt, suite=None: tuned_policy(shipped_gains("pid-tuned", suite), dt=dt),
    "dob-tuned": lambda dt, suite=None: tuned_policy(shipped_gains("dob-tuned", suite), dt=dt),
    "astsmc-tuned": lambda dt, suite=None: tuned_policy(shipped_gains("astsmc-tuned", suite), dt=dt),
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


def _check_spec(spec: Any) -> str:
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"policy: expected a name, sb3:PATH or module:attribute, got {spec!r}")
    return spec


def _model_path(spec: str) -> tuple[str, str, str | None] | None:
    """``(kind, path, algo)`` of a model or gains-file spec (``sb3:``, ``residual:`` or
    ``tuned:``, a shipped name as ``residual:``), None for any other spec.
    """
    if spec in shipped_models():
        return "residual", str(shipped_models()[spec]), None
    if spec.startswith("residual:"):
        return "residual", spec[len("residual:") :], None
    if spec.startswith("tuned:"):
        return "tuned", spec[len("tuned:") :], None
    if spec.startswith("sb3:"):
        rest = spec[4:]
        path, _, algo = rest.partition(".zip:")
        return ("sb3", path + ".zip", algo) if algo else ("sb3", rest, None)
    return None


#: a model file of these names (without .zip / .yml) goes by its folder's name
GENERIC_FILES = frozenset({"model", "best_model", "final_model", Path(MANIFEST).stem, "best"})
#: folders whose name says little alone, labelled with their parent's too: an ensemble's member
#: (``seed_N``, astsmc-train) and an rl-zoo run (``ENV-vN_K``)
_BARE_FOLDER = re.compile(r"seed_\d+|.+-v\d+_\d+")


def _label_chain(spec: str) -> tuple[list[str], int, str] | None:
    """``(folders, depth, file)`` of a model spec: the folders of its absolute path that may
    name it (the file's own name last, unless it is generic), how many of the last ones its
    label takes, and the file's name without suffix; None for a spec that is no model file.
    """
    found = _model_path(spec)
    if found is None or spec in shipped_models():
        return None
    parts = list(Path(os.path.abspath(found[1])).parts[1:])
    if not parts:
        return None
    stem = parts[-1]
    for suffix in (".zip", ".yml", ".yaml", ".json"):
        stem = stem.removesuffix(suffix) if stem.lower().endswith(suffix) else stem
    parts[-1] = stem
    zoo = len(parts) > 1 and re.fullmatch(re.escape(stem) + r"_\d+", parts[-2]) is not None  # ENV/ENV_K/ENV.zip
    if len(parts) > 1 and (stem in GENERIC_FILES or zoo):
        parts = parts[:-1]
    depth = 1
    while depth < len(parts) and _BARE_FOLDER.fullmatch(parts[-depth]):
        depth += 1
    return parts, depth, stem


def policy_label(spec: str) -> str:
    """The name a policy spec goes by in the tables (never empty).

    A built-in or shipped name, or a ``module:attribute`` spec, is its own label. A model file
    goes by its name without suffix (``sb3:models/my-agent.zip`` is ``my-agent``), or, when the
    name is generic (``model``, ``best_model``, ``final_model``, ``ensemble``) or the rl-zoo's
    (``logs/sac/ENV-v0_1/ENV-v0.zip``), by its folder's; a folder that says little alone (an
    ensemble member's ``seed_N``, a zoo run's ``ENV-v0_1``) comes with its parent's name
    (``ens/seed_0``, ``sac/ENV-v0_1``). Relative paths count from the current folder, so that
    ``sb3:model.zip`` goes by the folder it is in. Labels of different specs may coincide:
    :func:`policy_labels` makes a run's labels unique.
    """
    chain = _label_chain(_check_spec(spec))
    if chain is None:
        return spec
    parts, depth, _ = chain
    return "/".join(parts[-depth:]) or spec


def _identity(spec: str) -> tuple[str, str]:
    """What a spec runs: two specs of the same identity are the same policy."""
    found = _model_path(spec)
    if found is None:
        return "spec", spec
    kind, path, _ = found
    full = os.path.abspath(path)
    return kind, os.path.dirname(full) if os.path.basename(full) == MANIFEST else full


def policy_labels(specs: Sequence[str]) -> dict[str, str]:
    """The labels of the policies of one run, by spec: :func:`policy_label`, made unique.

    Specs whose labels coincide (or a model whose label is a built-in's name) are labelled with
    their parent folders added, one at a time, until the labels differ (``a/run`` and
    ``b/run``); files in one folder then with the file's name (``run/best_model``); and
    different kinds of one file (``sb3:`` and ``residual:``) by their whole specs.

    Raises:
        ValueError: naming a spec given twice, or two specs of the same policy (one file
            spelt two ways, an ensemble's folder and its manifest, a shipped name and its file).
    """
    seen: dict[tuple[str, str], str] = {}
    for spec in specs:
        key = _identity(_check_spec(spec))
        if key in seen:
            other = seen[key]
            if other == spec:
                raise ValueError(f"policies: {spec!r} is given twice; give each policy once")
            raise ValueError(f"policies: {other!r} and {spec!r} are the same policy; give each policy once")
        seen[key] = spec
    labels = {spec: policy_label(spec) for spec in specs}
    for _ in range(2 * len(specs)):  # each pass settles one shared label
        clash = _clash(labels)
        if clash is None:
            return labels
        fixed = _disambiguate(clash)
        labels.update({s: s for s in clash} if all(fixed[s] == labels[s] for s in clash) else fixed)
    return {s: s for s in specs}  # distinct specs: distinct labels


def _clash(labels: dict[str, str]) -> list[str] | None:
    """The specs of the first label shared by several specs, or held by a model that is not
    the built-in policy of that name; None when every label is unique and proper.
    """
    by_label: dict[str, list[str]] = {}
    for spec, label in labels.items():
        by_label.setdefault(label, []).append(spec)
    for label, group in by_label.items():
        if len(group) > 1 or (label in BUILTIN and group != [label]):
            return group
    return None


def _disambiguate(group: list[str]) -> dict[str, str]:
    """Labels of ``group`` (specs of one label) that differ from each other and from every
    built-in name: parent folders added until they differ, else the file names, else the specs.
    """
    chains = {s: _label_chain(s) for s in group}

    def label(spec: str, extra: int) -> str:
        chain = chains[spec]
        if chain is None:
            return spec
        parts, depth, _ = chain
        return "/".join(parts[-min(depth + extra, len(parts)) :])

    def fine(labels: dict[str, str]) -> bool:
        names = list(labels.values())
        return len(set(names)) == len(names) and not any(n in BUILTIN and s != n for s, n in labels.items())

    longest = max((len(c[0]) for c in chains.values() if c is not None), default=0)
    for extra in range(1, longest + 1):
        candidate = {s: label(s, extra) for s in group}
        if fine(candidate):
            return candidate
    # files of one folder: add the file's name (when the label left it out)
    with_file = {s: s if c is None or c[0][-1] == c[2] else f"{label(s, 0)}/{c[2]}" for s, c in chains.items()}
    return with_file if fine(with_file) else {s: s for s in group}


def agent_policy(agent: Any, settings: ResidualSettings, dt: float = DT, per_joint: bool = False) -> Any:
    """A residual agent (anything with ``predict``, trained on ``ThreeDofArmResidual-v0`` with
    ``settings``) as a policy of the base env, on the paper's ASTSMC at control period ``dt``
    [s]; a per-joint agent (:mod:`astsmc_gym.per_joint`) acts for each joint in turn. What the
    leaderboard, training's validation and ``astsmc-tune residual`` all score.
    """
    return ResidualAgentPolicy.from_settings(joint_agent(agent, settings, per_joint), settings, dt, astsmc_base)


def joint_agent(agent: Any, settings: ResidualSettings, per_joint: bool) -> Any:
    """``agent`` as an agent of the residual env's whole observation ``(n, obs_size)`` ->
    action ``(n, action_size)``: a per-joint agent (:mod:`astsmc_gym.per_joint`) acts for each
    joint in turn with ``action_size / 3`` channels; any other agent is returned as it is.
    """
    return JointSharedAgent(agent, settings.action_size // N_JOINTS) if per_joint else agent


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
        agent, settings, per_joint = load_residual_member(Path(path))
        return agent_policy(agent, settings, dt, per_joint)
    files = read_manifest(manifest)
    members = [load_residual_member(p) for p in files]
    _, first, per_joint = members[0]
    theirs = {**first._asdict(), "per_joint": per_joint}
    for p, (_, settings, joint) in zip(files, members, strict=True):
        mine = {**settings._asdict(), "per_joint": joint}
        differ = [f"{k}: {mine[k]!r} vs {theirs[k]!r}" for k in mine if mine[k] != theirs[k]]
        if differ:
            msg = f"ensemble {str(manifest)!r}: member {str(p)!r} has other residual settings than the first"
            raise ValueError(f"{msg} ({', '.join(differ)})")
    agent = MeanAgent([a for a, _, _ in members])  # per joint: one mean over the members, split once
    return agent_policy(agent, first, dt, per_joint)


def load_residual_member(p: Path) -> tuple[Any, Any, bool]:
    """One trained residual model: (the SB3 model, its residual settings, whether it is a
    per-joint policy), its settings from :func:`_model_config`.
    """
    cfg, where = _model_config(p)
    env = cfg.get("env_kwargs") or {}
    if not isinstance(env, dict):
        raise ValueError(f"{where}: env_kwargs: expected a mapping of the residual env's settings, got {env!r}")
    unknown = sorted(str(k) for k in env if k not in ResidualSettings._fields)
    if unknown:
        raise ValueError(
            f"{where}: env_kwargs: unknown key(s) {unknown}; valid keys are {list(ResidualSettings._fields)}"
        )
    own = {k: env[k] for k in ResidualSettings._fields if k in env}
    try:
        settings = residual_settings(**own)
    except ValueError as e:
        raise ValueError(f"residual model {str(p)!r}: config.yml's env_kwargs: {e}") from None
    per_joint = cfg.get("per_joint", False)
    if not isinstance(per_joint, bool):
        raise ValueError(f"{where}: per_joint: expected true or false, got {per_joint!r}")
    return load_sb3_policy(p), settings, per_joint


def _model_config(p: Path) -> tuple[dict[str, Any], str]:
    """The run config of the residual model ``p`` and where it is: astsmc-train's
    ``config.yml`` beside the zip, or rl_zoo3's ``ENV_ID/config.yml`` beside ``ENV_ID.zip``
    in the zoo's log folder (its OrderedDict read as data). Both are read as plain YAML.
    """
    from astsmc_gym.datafiles import read_data_file

    beside, zoo = p.with_name("config.yml"), p.with_suffix("") / "config.yml"
    if beside.is_file():
        where, cfg = f"residual model {str(p)!r}: config.yml", read_data_file(beside, "config")
    elif zoo.is_file():
        where = f"residual model {str(p)!r}: rl_zoo3's {zoo.parent.name}/config.yml"
        cfg = read_data_file(zoo, "rl_zoo3 config", ordered_pairs=True)
    else:
        raise ValueError(
            f"residual model {str(p)!r}: no config.yml beside it (written by astsmc-train), "
            f"nor {p.stem}/config.yml (written by rl_zoo3)"
        )
    if cfg is None:
        cfg = {}
    if not isinstance(cfg, dict):
        raise ValueError(f"{where}: expected a mapping of hyperparameters, got {type(cfg).__name__}")
    return cfg, where


def _import_from_cwd(name: str) -> Any:
    """``importlib.import_module(name)`` with the current folder first on ``sys.path`` (as
    ``python -m`` has it; a console script does not), restored afterwards.
    """
    cwd = os.getcwd()
    sys.path.insert(0, cwd)
    try:
        return importlib.import_module(name)
    finally:
        if cwd in sys.path:
            sys.path.remove(cwd)  # the first one: ours, unless the import put another before it


def make_policy(spec: str, dt: float = DT, suite: str | None = None) -> Any:
    """A policy object from a spec (see the module docstring), for a control period ``dt`` [s]
    and, where a policy has per-suite settings (``pid-tuned``), the suite it will be scored on.

    Raises:
        ValueError: one line naming the spec and what is valid, for an unknown name, a
            module or attribute that cannot be imported, an object without ``predict``, or a
            model file that is missing or not a stable-baselines3 model.
    """
    if _check_spec(spec) in BUILTIN:
        return BUILTIN[spec](dt, suite)
    model = _model_path(spec)
    if model is not None:
        kind, path, algo = model
        if kind == "tuned":
            return tuned_policy(read_gains(path), dt=dt)
        return load_residual_agent(path, dt) if kind == "residual" else load_sb3_policy(path, algo)
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        try:
            obj: Any = _import_from_cwd(module_name)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except (ImportError, AttributeError) as e:
            raise ValueError(f"policy {spec!r}: cannot import it ({e})") from None
        if inspect.isclass(obj) or (callable(obj) and not hasattr(obj, "predict")):
            try:
                takes_dt = "dt" in inspect.signature(obj).parameters
            except (TypeError, ValueError):  # a builtin without a signature
                takes_dt = False
            try:
                obj = obj(**({"dt": dt} if takes_dt else {}))
            except Exception as e:  # the user's factory: its failure is one line naming it
                raise ValueError(
                    f"policy {spec!r}: calling it to build the policy failed ({type(e).__name__}: {e})"
                ) from None
        if not callable(getattr(obj, "predict", None)):
            raise ValueError(f"policy {spec!r}: {type(obj).__name__} has no predict(observation, state, episode_start)")
        return obj
    raise ValueError(
        f"unknown policy {spec!r}; valid policies are {[*BUILTIN, *shipped_models()]}, sb3:PATH.zip[:ALGO], "
        "residual:PATH.zip, residual:PATH/ensemble.yml, tuned:PATH.json or module:attribute"
    )
