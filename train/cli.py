"""``astsmc-train``: train a residual agent on ThreeDofArmResidual-v0 with stable-baselines3.

    astsmc-train --algo sac --seed 0 --threads 1 --out runs/residual-sac [--config FILE] [--resume]
    astsmc-train --algo sac --seeds 0 1 --out runs/residual-sac     # an ensemble, on Ray (astsmc_train.ensemble)

Hyperparameters come from ``train/hyperparams/{algo}.yml`` (rl-baselines3-zoo's layout, keyed
by env id), overridden by ``--config FILE`` (a YAML mapping of the same keys) and by the
flags. Beside the run it writes ``config.yml`` (the resolved hyperparameters), ``args.yml``
and ``command.txt``, so the run can be repeated exactly; TensorBoard logs under ``tb/``,
checkpoints (with the replay buffer for SAC/TD3) under ``checkpoints/``, the validation curve
``validation.json``, ``best_model.zip`` (best validation RMS) and ``final_model.zip``.
``--resume`` continues an interrupted run (even one killed with SIGKILL) from its last
complete checkpoint, rebuilding the model from ``config.yml`` and loading the checkpoint as
data only (``astsmc_train.checkpoints``: nothing in a run folder is ever executed), after
setting the folder back to that checkpoint (later validation points and best model dropped);
the run then ends bit for bit as the uninterrupted one (the checkpoint holds the env's record
and the random states); on a finished run it does nothing. A run folder has one writer
(``OUT/.lock``), and a config is checked in full (the env and the model are built) before the
folder is created. Training draws its episodes from seeds in ``astsmc_gym.suites.TRAIN_SEEDS``,
validation from ``VALIDATION_SEEDS``.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from astsmc_eval.cli import Parser, bounded_int, run
from astsmc_eval.io import check_writable, write_atomic, write_with
from astsmc_gym import RESIDUAL_ENV_ID
from astsmc_gym.params import DT, N_JOINTS
from astsmc_gym.residual import channel_names
from astsmc_gym.suites import TRAIN_SEEDS, VALIDATION_SUITE, Suite, check_training_seeds
from astsmc_train.config import MAX_BUDGET, PROJECT_KEYS, PROJECT_ONLY_KEYS, setting

__all__ = ["check_out_folder", "load_hyperparams", "main", "resolve_params", "saved_args", "train"]

HYPERPARAMS = Path(__file__).with_name("hyperparams")
#: keys of ours beside SB3's constructor arguments
EXTRA_KEYS = ("n_timesteps", "policy", "n_envs", *PROJECT_KEYS)
ALGOS = ("sac", "td3", "ppo")
MAX_THREADS = 256  #: --threads: torch threads of one run (torch hangs, then crashes, at 10**6)
MAX_JOBS = 256  #: --jobs: ensemble members trained at once (a Ray task each)
MAX_TIMESTEPS = MAX_BUDGET  #: --timesteps: the budget's limit, as n_timesteps in a config


#: SB3 arguments that take a schedule; "lin_X" is rl-baselines3-zoo's linear decay from X to 0
SCHEDULED = ("learning_rate", "clip_range")


def schedule(name: str, value: Any) -> Any:
    """``value`` as SB3 takes it: a number as is, ``"lin_X"`` as a schedule that falls linearly
    from X at the start to 0 at the end of training (SB3's ``LinearSchedule``, as the zoo does).

    Raises:
        ValueError: naming the key, for another string or a non-positive start.
    """
    if not isinstance(value, str):
        return value
    from stable_baselines3.common.utils import LinearSchedule

    try:
        start = float(value[4:]) if value.startswith("lin_") else float("nan")
    except ValueError:
        start = float("nan")
    if not (start > 0 and math.isfinite(start)):
        raise ValueError(f"{name}: expected a number or 'lin_X' (linear decay from X > 0 to 0), got {value!r}")
    return LinearSchedule(start, 0.0, 1.0)


#: this project's section of a hyperparameter file in rl-baselines3-zoo's layout: the zoo reads
#: only the env id's entry (and would pass these keys to the algorithm if they were there)
PROJECT_SECTION = "astsmc-train"


def load_hyperparams(algo: str, config: str | Path | None = None, env_id: str = RESIDUAL_ENV_ID) -> dict[str, Any]:
    """The algorithm's defaults for ``env_id`` (``train/hyperparams/ALGO.yml``), updated by a
    ``--config`` file, checked in full (:func:`check_params`).

    A file is in rl-baselines3-zoo's layout, ``{ENV_ID: {zoo and SB3 keys}, astsmc-train:
    {this project's keys}}`` (the shipped files run unmodified with ``rl_zoo3.train``), or, for
    ``--config``, a flat mapping of any keys.

    Raises:
        ValueError: one line naming the file, the key and what was expected.
    """
    from astsmc_gym.datafiles import read_data_file

    if algo not in ALGOS:
        raise ValueError(f"--algo: {algo!r} is not one of {list(ALGOS)}")
    path = HYPERPARAMS / f"{algo}.yml"
    where = f"hyperparameter file {str(path)!r}"
    params = _sections(read_data_file(path, "hyperparameter"), env_id, where, zoo_only=True)
    if config is not None:
        where = f"config file {str(config)!r}"
        params.update(_sections(read_data_file(config, "config"), env_id, where, zoo_only=False))
    params = check_params(params, algo, where)
    try:
        validation_episodes(params)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: eval_suite / eval_episodes: {e}") from None
    return params


def _sections(data: Any, env_id: str, where: str, zoo_only: bool) -> dict[str, Any]:
    """The hyperparameters of a file: its env id's entry with its ``astsmc-train`` section, or
    (``zoo_only`` False) a flat mapping. In the zoo's layout this project's keys must sit in
    ``astsmc-train``, where rl_zoo3 does not pass them to the algorithm.
    """
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping of hyperparameters, got {type(data).__name__}")
    if env_id not in data and PROJECT_SECTION not in data:
        if zoo_only:
            raise ValueError(f"{where}: expected an entry {env_id!r} (rl-baselines3-zoo's layout)")
        return dict(data)
    zoo, ours = data.get(env_id) or {}, data.get(PROJECT_SECTION) or {}
    for name, section in ((env_id, zoo), (PROJECT_SECTION, ours)):
        if not isinstance(section, dict):
            raise ValueError(f"{where}: {name}: expected a mapping of hyperparameters, got {section!r}")
    misplaced = sorted(k for k in zoo if k in PROJECT_ONLY_KEYS)
    if misplaced:
        raise ValueError(
            f"{where}: {env_id}: key(s) {misplaced} belong under {PROJECT_SECTION}: (rl_zoo3 would pass them to SB3)"
        )
    both = sorted(set(zoo) & set(ours))
    if both:
        raise ValueError(f"{where}: key(s) {both} are given under both {env_id} and {PROJECT_SECTION}")
    return {**zoo, **ours}


def check_params(params: dict[str, Any], algo: str, where: str) -> dict[str, Any]:
    """A run's hyperparameters checked by :func:`astsmc_train.config.check_config` against
    ``algo``'s arguments (strict types, limits, no unknown keys).
    """
    from astsmc_train.config import check_config

    params = check_config(params, algo, _sb3_arguments(algo), where)
    for key in SCHEDULED:  # "lin_X" as SB3 will take it
        if key in params:
            schedule(key, params[key])
    return params


def validation_episodes(params: dict[str, Any]) -> Suite:
    """The validation episodes a run scores its checkpoints on: the first ``eval_episodes``
    (16 by default) of ``eval_suite`` (default: the randomized validation suite; validation
    seeds only, as ``astsmc-tune`` takes them).
    """
    from astsmc_eval.tune import load_suites

    (suite,) = load_suites([str(params.get("eval_suite", VALIDATION_SUITE.stem))], int(params.get("eval_episodes", 16)))
    return suite


def _sb3_arguments(algo: str) -> list[str]:
    import inspect

    from astsmc_train.algorithms import ALGORITHMS

    return [p for p in inspect.signature(ALGORITHMS[algo].__init__).parameters if p not in ("self", "env", "policy")]


def resolve_params(args: argparse.Namespace) -> dict[str, Any]:
    """A fresh run's hyperparameters: ``load_hyperparams``, then ``--timesteps`` and
    ``--no-base`` (no ASTSMC: the full voltage range, and no adaptation gain to set).
    """
    params = load_hyperparams(args.algo, args.config)
    if args.timesteps is not None:
        params["n_timesteps"] = args.timesteps
    if args.no_base:
        kept = {k: v for k, v in params.get("env_kwargs", {}).items() if k != "base_kappa"}
        params["env_kwargs"] = {**kept, "base": False, "residual_limit": None}
    return params


@dataclass
class Built:
    """What a run trains with, built from its config before anything is written.

    ``make_model`` builds a fresh model (the same each call: seeded, last layer zeroed);
    ``model`` is one. ``periods_per_step`` is the control periods per SB3 timestep;
    ``total``, ``eval_freq`` and ``checkpoint_freq`` are in SB3 timesteps.
    """

    env: Any
    make_model: Callable[[], Any]
    model: Any
    residual: Any
    per_joint: bool
    periods_per_step: float
    suite: Suite
    total: int
    eval_freq: int
    checkpoint_freq: int
    #: the teacher's warm start of a fresh model (:mod:`astsmc_train.teacher`), or None
    warm_start: Callable[[Any], Any] | None = None
    #: the teacher anchor's weight (``bc_weight``; 0: none)
    anchor_weight: float = 0.0
    #: the best model is chosen within the validation suite's TV(u) budget (``best_within_budget``)
    within_budget: bool = False
    #: the anchor's smoothness terms (sigma, w) of ``clone_loss`` (``anchor_smoothness``; zeros: none)
    anchor_terms: tuple[float, float] = (0.0, 0.0)


def _positive(params: dict[str, Any], key: str) -> int:
    """``params[key]``, which must be a positive integer."""
    value = params.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{key}: expected a positive integer, got {value!r}")
    return value


def _number(params: dict[str, Any], key: str, default: float | None, low: float, what: str) -> float | None:
    """``params[key]`` (``default`` when absent or null), a finite number above ``low``."""
    value = params.get(key, default)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > low):
        raise ValueError(f"{key}: expected {what}, got {value!r}")
    return float(value)


def build(args: argparse.Namespace, params: dict[str, Any], out: Path) -> Built:
    """The env and a fresh model of the run in ``out`` as ``params`` (its resolved config) and
    ``args`` (algo, seed, threads) say, writing nothing: a config that cannot train fails here.

    Raises:
        ValueError: one line naming the bad key.
    """
    import torch
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecMonitor

    from astsmc_baselines.residual import make_residual_vector_env
    from astsmc_train.algorithms import ALGORITHMS, set_initial_mean, zero_last_layer
    from astsmc_train.callbacks import MAX_VALIDATIONS
    from astsmc_train.vec_env import NativeVecEnv, PerJointVecEnv

    missing = [k for k in ("policy", "n_envs", "n_timesteps", "eval_freq", "checkpoint_freq") if k not in params]
    if missing:
        raise ValueError(f"config: missing key(s) {missing}")
    n_envs = _positive(params, "n_envs")
    total, eval_freq, checkpoint_freq = (_positive(params, k) for k in ("n_timesteps", "eval_freq", "checkpoint_freq"))
    seeds = [TRAIN_SEEDS.start + args.seed * n_envs + i for i in range(n_envs)]
    check_training_seeds(seeds)
    validations = -(-total // eval_freq) + 1  # at the start, every eval_freq steps, and at the end
    if validations > MAX_VALIDATIONS:
        raise ValueError(
            f"eval_freq: {eval_freq} in a budget of {total} agent steps is {validations} validations; "
            f"expected at most {MAX_VALIDATIONS} (raise eval_freq)"
        )
    threads = args.threads
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= MAX_THREADS:
        raise ValueError(f"--threads: expected an integer from 1 to {MAX_THREADS}, got {threads!r}")
    torch.set_num_threads(threads)
    env_kwargs = params.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"env_kwargs: expected a mapping, got {env_kwargs!r}")
    try:
        venv = make_residual_vector_env(
            num_envs=n_envs, scenario=params.get("scenario", "randomized"), dt=DT, **env_kwargs
        )
    except TypeError as e:  # an unknown keyword
        raise ValueError(f"env_kwargs: {e}") from None
    residual = venv.residual_settings
    per_joint = params.get("per_joint", False)
    if not isinstance(per_joint, bool):
        raise ValueError(f"per_joint: expected true or false, got {per_joint!r}")
    if params.get("joint_weights") is not None and not per_joint:
        raise ValueError("joint_weights: only a per-joint run (per_joint: true) weighs the joints' rewards")
    privileged = bool(setting(params, "privileged_critic"))
    names = params.get("privileged_entries")
    env = VecMonitor(
        PerJointVecEnv(venv, params.get("joint_weights"), privileged=privileged, privileged_names=names)
        if per_joint
        else NativeVecEnv(venv, privileged=privileged, privileged_names=names)
    )
    periods_per_step = residual.decision_period * n_envs / env.num_envs  # control periods per SB3 timestep
    cls = ALGORITHMS[args.algo]
    saved = copy.deepcopy(params)  # SB3 adds entries to the policy_kwargs it is given
    sb3_keys = [k for k in saved if k not in EXTRA_KEYS]
    noise_type = params.get("noise_type")
    std = None
    if noise_type == "normal":
        std = _number(params, "noise_std", None, 0.0, "a positive number with noise_type: normal")
        if std is None:
            raise ValueError("noise_std: expected a positive number with noise_type: normal, got none")
    elif noise_type is not None:
        raise ValueError(f"noise_type: expected 'normal' or null, got {noise_type!r}")
    initial_std = _number(params, "initial_std", None, 0.0, "null or a positive number")
    warmup_std = _number(params, "warmup_std", 0.1, -1e-300, "a non-negative number")
    try:
        suite = validation_episodes(params)
    except (TypeError, ValueError) as e:
        raise ValueError(f"eval_suite / eval_episodes: {e}") from None
    tb = str(out / "tb")

    def make_model() -> Any:
        kwargs = {k: schedule(k, saved[k]) if k in SCHEDULED else copy.deepcopy(saved[k]) for k in sb3_keys}
        if std is not None:
            dims = env.action_space.shape[0]
            kwargs["action_noise"] = NormalActionNoise(mean=[0.0] * dims, sigma=[std] * dims)
        policy: Any = saved["policy"]
        if privileged:  # the critics read the privileged entries after the actor's
            from astsmc_train.asymmetric import AsymmetricSACPolicy

            policy = AsymmetricSACPolicy
            entries = env.unwrapped.actor_entries
            kwargs["policy_kwargs"] = {**(kwargs.get("policy_kwargs") or {}), "actor_entries": entries}
        try:
            model = cls(policy, env, seed=args.seed, device="cpu", tensorboard_log=tb, verbose=0, **kwargs)
        except (TypeError, ValueError, AssertionError, KeyError) as e:
            why = " ".join(f"{type(e).__name__}: {e}".split())
            raise ValueError(f"config: cannot build {args.algo.upper()} from these hyperparameters ({why})") from None
        # SB3's seed= re-seeded the env's episodes with seed + i: put back the member's own streams,
        # seed * n_envs + i, so that members of neighbouring seeds draw disjoint training episodes
        env.seed(seeds[0])
        zero_last_layer(model, initial_std)
        if hasattr(model, "warmup_std"):
            model.warmup_std = warmup_std
        names = channel_names(residual.adaptation_range, residual.gain_range)
        means = {}  # channel -> the actor's initial mean there
        for name, key in (("adaptation", "initial_adaptation"), ("gain", "initial_gain")):
            if params.get(key) is not None:
                means[names.index(name)] = float(params[key])
        for channel, value in means.items():  # a joint's (a_i, b_i, g_i), or the arm's channel blocks
            entries = [channel] if per_joint else list(range(channel * N_JOINTS, (channel + 1) * N_JOINTS))
            set_initial_mean(model, entries, value)
        if teacher is not None:  # the actor will be (or was) cloned: it acts from the first step
            model.warm_started = True
            model.actor_delay = setting(params, "actor_delay")
        return model

    teacher = params.get("teacher")
    warm = None
    if teacher is not None:
        from astsmc_gym.suites import VALIDATION_TWINS
        from astsmc_train.teacher import warm_start

        twin = {p.stem: test for test, p in VALIDATION_TWINS.items()}.get(suite.name)

        def warm(model: Any) -> Any:
            return warm_start(
                model,
                teacher,
                residual,
                params.get("scenario", "randomized"),
                member=args.seed,
                episodes=setting(params, "teacher_episodes"),
                epochs=setting(params, "bc_epochs"),
                dagger_rounds=setting(params, "dagger_rounds"),
                per_joint=per_joint,
                teacher_adaptation=float(params.get("initial_adaptation") or 0.0),
                suite=twin,
                initial_std=initial_std,
                smoothing=float(setting(params, "bc_smoothing")),
                temporal=float(setting(params, "bc_temporal")),
            )

    return Built(
        env,
        make_model,
        make_model(),
        residual,
        per_joint,
        periods_per_step,
        suite,
        total,
        eval_freq,
        checkpoint_freq,
        warm,
        float(setting(params, "bc_weight")),
        bool(setting(params, "best_within_budget")),
        (float(setting(params, "bc_smoothing")), float(setting(params, "bc_temporal")))
        if setting(params, "anchor_smoothness")
        else (0.0, 0.0),
    )


def train(args: argparse.Namespace, command: str) -> Path:
    """Run (or resume) one training; returns the run's folder.

    Raises:
        ValueError: one line, before any work, for a bad config or argument, or an ``--out``
            that is a file, is not writable, holds another run, holds no run to resume, is not
            laid out as a run folder (``checkpoints.check_run_folder``: checked before a resume
            changes anything), or is in use by another writer.
    """
    from astsmc_train.checkpoints import check_run_folder, load_latest, lock_folder, rewind, start_over

    out = Path(args.out)
    check_out_folder(out, args.resume)
    if args.resume:
        if _finished(out):
            return out
        if not (out / "config.yml").exists():
            raise ValueError(f"--resume: {str(out)!r} holds no run to resume (no config.yml)")
        check_run_folder(out)  # before anything in it is read or changed
        with lock_folder(out):
            if _finished(out):  # its writer finished while we waited for the lock
                return out
            check_run_folder(out)  # again, now that no one else can write to it
            built = build(args, _resumed_params(args, out), out)
            model, ckpt, state = load_latest(out / "checkpoints", built.make_model, built.model)
            if ckpt is None:
                print("no complete checkpoint to resume from: starting this run from scratch", file=sys.stderr)
                start_over(out, out / "checkpoints")
                anchor = None
            else:  # the anchor's samples are checked before the rewind changes the folder
                anchor = _resumed_anchor(out, built, built.env.unwrapped.actor_entries)  # the actor's entries
                rewind(out, ckpt, state)
                print(f"resuming from {ckpt.name} at {model.num_timesteps} steps", file=sys.stderr)
            _learn(args, out, built, model, resumed=ckpt is not None, anchor=anchor)
        return out
    params = resolve_params(args)
    built = build(args, params, out)  # the config in full, before the folder exists
    out.mkdir(parents=True, exist_ok=True)
    with lock_folder(out):
        check_out_folder(out, False)  # again, now that no one else can write to it
        write_atomic(out / "config.yml", yaml.safe_dump(params, sort_keys=True))
        write_atomic(out / "args.yml", yaml.safe_dump(vars(args), sort_keys=True))
        write_atomic(out / "command.txt", command + "\n")
        _learn(args, out, built, built.model, resumed=False)
    return out


def _finished(out: Path) -> bool:
    """Whether the run in ``out`` has finished (its ``final_model.zip``); says so if it has."""
    if (out / "final_model.zip").is_file():
        print(f"--resume: the run in {str(out)!r} has finished (final_model.zip); nothing to do")
        return True
    return False


def _resumed_params(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """The resumed run's own config and algorithm, seed and ``--no-base``, whatever the flags
    say now (both files read as plain YAML, checked).
    """
    from astsmc_gym.datafiles import read_data_file

    for key, value in saved_args(out, strict=True).items():
        if key in ("algo", "seed", "no_base"):
            setattr(args, key, value)
    path = out / "config.yml"
    params = read_data_file(path, "config")
    if not isinstance(params, dict):
        raise ValueError(f"config file {str(path)!r}: expected a mapping of hyperparameters")
    return check_params(params, str(args.algo), f"config file {str(path)!r}")


def _resumed_anchor(out: Path, built: Built, obs_size: int) -> tuple[Any, Any, Any] | None:
    """The teacher anchor's samples a resumed run reads back from its folder (None without an
    anchor), checked: an anchor with the temporal term needs the file's ``next_obs``.

    Raises:
        ValueError: one line naming the file (:func:`~astsmc_train.checkpoints.read_anchor`).
    """
    if built.anchor_weight <= 0:
        return None
    from astsmc_train.checkpoints import read_anchor

    obs, labels, following = read_anchor(out / WARM_DATA, obs_size)
    if built.anchor_terms[1] > 0 and following is None:
        raise ValueError(
            f"teacher anchor file {str(out / WARM_DATA)!r}: no next_obs, which the anchor's temporal term "
            "(anchor_smoothness with bc_temporal > 0) needs"
        )
    return obs, labels, following


def _learn(args: argparse.Namespace, out: Path, built: Built, model: Any, resumed: bool, anchor: Any = None) -> None:
    """Train ``model`` up to the run's budget with validation and checkpoints; write
    ``final_model.zip`` and report the agent steps it ran (as ``model.num_timesteps`` counts).
    ``anchor``: a resumed run's anchor samples (:func:`_resumed_anchor`); a fresh run's come
    from its warm start.
    """
    from stable_baselines3.common.callbacks import CallbackList

    from astsmc_train.asymmetric import evaluated_model
    from astsmc_train.callbacks import SpeedCallback, ValidationCallback
    from astsmc_train.checkpoints import CheckpointCallback

    learning_starts = getattr(model, "learning_starts", None)
    if learning_starts is not None and built.total <= learning_starts:
        print(
            f"astsmc-train: warning: the budget of {built.total} agent steps ends at or before learning_starts "
            f"({learning_starts}): the agent learns nothing",
            file=sys.stderr,
        )
    validation = ValidationCallback(
        built.suite, out, built.eval_freq, built.residual, DT, built.per_joint, built.within_budget
    )
    callbacks = CallbackList(  # validation first: the checkpoint at the end holds the last point
        [
            validation,
            CheckpointCallback(built.checkpoint_freq, out / "checkpoints", validation),
            SpeedCallback(built.periods_per_step),
        ]
    )
    start = int(model.num_timesteps)
    asked = max(0, built.total - start)
    t0 = time.perf_counter()
    if built.warm_start is not None and not resumed:
        done, data = built.warm_start(model)
        write_atomic(out / "warm_start.json", json.dumps(done._asdict(), indent=1) + "\n")
        if built.anchor_weight > 0:  # the anchor's samples, for this run and for its resume
            kept = dict(zip(("obs", "labels", "next_obs"), data, strict=True))
            if built.anchor_terms[1] <= 0:  # only the anchor's temporal term reads next_obs
                kept.pop("next_obs")
            write_with(out / WARM_DATA, lambda tmp: _save_arrays(tmp, **kept))
            anchor = data
        print(
            f"warm start: {done.samples} samples of the teacher cloned in {done.seconds:.0f} s (fit MSE "
            f"{done.mse:.4f}); on held-out training episodes the teacher scores {done.teacher_rms:.3f} deg, "
            f"the clone {done.clone_rms:.3f} deg",
            file=sys.stderr,
        )
    if built.anchor_weight > 0:
        if anchor is None:
            raise ValueError("bc_weight: the anchor has no samples (no warm start ran, and no resume read them)")
        model.set_anchor(*anchor[:2], built.anchor_weight, anchor[2], *built.anchor_terms)
    model.learn(
        asked,
        callback=callbacks,
        progress_bar=not args.no_progress,
        reset_num_timesteps=not resumed,
        tb_log_name="run",
    )
    wall = time.perf_counter() - t0
    final = evaluated_model(model)  # an asymmetric model's actor alone
    write_with(out / "final_model.zip", lambda tmp: final.save(tmp))  # there only when finished
    ran = int(model.num_timesteps) - start
    periods = round(ran * built.periods_per_step)
    note = ""
    if ran != asked:
        unit = f"rollouts of {model.n_steps * model.n_envs}" if args.algo == "ppo" else f"{model.n_envs} at once"
        note = f" (asked for {asked}: {args.algo.upper()} steps in {unit})"
    print(
        f"trained {ran} agent steps{note} ({periods / 1e6:.1f} M env-steps) in {wall:.0f} s: "
        f"{periods / max(wall, 1e-9):.0f} env-steps/s; run in {out}"
    )


WARM_DATA = "warm_start_data.npz"  #: the teacher anchor's samples in a run's folder


def _save_arrays(path: str, **arrays: Any) -> None:
    """Write the .npz of ``arrays`` at ``path`` exactly (``np.savez`` adds .npz to a bare name)."""
    import numpy as np

    with open(path, "wb") as f:
        np.savez(f, **arrays)


def check_out_folder(out: Path, resume: bool) -> None:
    """Refuse an ``--out`` that is a file, is not writable, or already holds files (its lock
    file aside), unless the run is resumed.
    """
    from astsmc_train.checkpoints import LOCK_NAME

    check_writable(out, "--out", "a folder")
    if out.is_dir() and any(p.name != LOCK_NAME for p in out.iterdir()) and not resume:
        raise ValueError(f"--out: {str(out)!r} already holds a run; pass --resume to continue it, or another folder")


#: what ``args.yml`` may say of the entries a resume reads back
_SAVED_TYPES: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "algo": (f"one of {list(ALGOS)}", lambda v: v in ALGOS),
    "seed": ("a non-negative integer", lambda v: type(v) is int and v >= 0),
    "seeds": (
        "a list of non-negative integers",
        lambda v: v is None or (isinstance(v, list) and bool(v) and all(type(s) is int and s >= 0 for s in v)),
    ),
    "no_base": ("true or false", lambda v: isinstance(v, bool)),
    "timesteps": (
        f"null or a positive integer up to {MAX_TIMESTEPS}",
        lambda v: v is None or (type(v) is int and 0 < v <= MAX_TIMESTEPS),
    ),
    "config": ("null or a path", lambda v: v is None or isinstance(v, str)),
}


def saved_args(out: Path, strict: bool = False) -> dict[str, Any]:
    """The ``args.yml`` of the run in ``out`` ({} when there is none). An unreadable one, or
    one whose entries a resume reads back have the wrong type, is {}, or with ``strict`` a
    one-line ``ValueError``.
    """
    from astsmc_gym.datafiles import read_data_file

    path = out / "args.yml"
    if not path.is_file():
        return {}
    try:
        saved = read_data_file(path, "args")  # safe YAML: a python tag is an error
        if not isinstance(saved, dict):
            raise ValueError(f"args file {str(path)!r}: expected a mapping, got {type(saved).__name__}")
        for key, (expected, ok) in _SAVED_TYPES.items():
            if key in saved and not ok(saved[key]):
                raise ValueError(f"args file {str(path)!r}: {key}: expected {expected}, got {saved[key]!r}")
    except ValueError:
        if strict:
            raise
        return {}
    return saved


def parser() -> Parser:
    """The command line of ``astsmc-train``."""
    p = Parser(prog="astsmc-train", description="Train a residual agent on ThreeDofArmResidual-v0.")
    p.add_argument("--algo", choices=ALGOS, default="sac")
    p.add_argument(
        "--timesteps",
        type=bounded_int(1, MAX_TIMESTEPS),
        help=f"agent steps (decisions), summed over sub-envs (at most {MAX_TIMESTEPS})",
    )
    p.add_argument("--seed", type=int, default=0, help="training seed (episodes from TRAIN_SEEDS)")
    p.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        help="train an ensemble: one member per seed, side by side, each a Ray task with one CPU and one "
        "torch thread (astsmc_train.ensemble; needs the scale extra)",
    )
    p.add_argument(
        "--jobs",
        type=bounded_int(1, MAX_JOBS),
        help="with --seeds: members trained at once (default: every CPU Ray has; a local Ray gets --jobs "
        f"CPUs, default its cores; at most {MAX_JOBS})",
    )
    p.add_argument(
        "--address",
        help="with --seeds: the running Ray cluster to train on (host:port, ray://host:port or auto; default "
        "RAY_ADDRESS, else Ray on this machine); --out and --config must be on a filesystem every node "
        "mounts at the same path",
    )
    p.add_argument("--out", required=True, help="the run's folder")
    p.add_argument("--config", help="YAML file of hyperparameters overriding train/hyperparams/ALGO.yml")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--no-base", action="store_true", help="switch ASTSMC off: pure RL with the full voltage range")
    p.add_argument(
        "--threads",
        type=bounded_int(1, MAX_THREADS),
        default=2,
        help=f"torch threads (default 2, at most {MAX_THREADS})",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    """Command line; returns the exit status (the contract of :mod:`astsmc_eval.cli`)."""
    command = shlex.join(["astsmc-train", *(sys.argv[1:] if argv is None else argv)])
    return run("astsmc-train", parser(), lambda args: _main(args, command), argv)


def _main(args: argparse.Namespace, command: str) -> int:
    """Check the arguments, then train one run or an ensemble."""
    if args.seed < 0:
        raise ValueError(f"--seed: expected a non-negative integer, got {args.seed}")
    if args.seeds is not None and min(args.seeds) < 0:
        raise ValueError(f"--seeds: expected non-negative integers, got {args.seeds}")
    if args.resume and args.seeds is None:  # an ensemble's folder resumes as an ensemble
        saved = saved_args(Path(args.out), strict=True)
        if saved.get("seeds"):
            for key in ("algo", "seeds", "no_base", "timesteps", "config"):
                setattr(args, key, saved.get(key, getattr(args, key)))
    if args.address is not None and args.seeds is None:
        raise ValueError(
            f"--address: only an ensemble (--seeds) trains on Ray; a single run trains here, got {args.address!r}"
        )
    if args.seeds is not None:
        from astsmc_train.ensemble import train_ensemble

        train_ensemble(args, command)
    else:
        train(args, command)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
