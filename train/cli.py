"""``astsmc-train``: train a residual agent on ThreeDofArmResidual-v0 with stable-baselines3.

    astsmc-train --algo sac --seed 0 --threads 1 --out runs/residual-sac [--config FILE] [--resume]
    astsmc-train --algo sac --seeds 0 1 --out runs/residual-sac     # an ensemble (astsmc_train.ensemble)

Hyperparameters come from ``train/hyperparams/{algo}.yml`` (rl-baselines3-zoo's layout, keyed
by env id), overridden by ``--config FILE`` (a YAML mapping of the same keys) and by the
flags. Beside the run it writes ``config.yml`` (the resolved hyperparameters), ``args.yml``
and ``command.txt``, so the run can be repeated exactly; TensorBoard logs under ``tb/``,
checkpoints (with the replay buffer for SAC/TD3) under ``checkpoints/``, the validation curve
``validation.json``, ``best_model.zip`` (best validation RMS) and ``final_model.zip``.
``--resume`` continues an interrupted run (even one killed with SIGKILL) from its last
complete checkpoint. Training draws its episodes from seeds in
``astsmc_gym.suites.TRAIN_SEEDS``, validation from ``VALIDATION_SEEDS``.
"""

from __future__ import annotations

import argparse
import math
import re
import shlex
import sys
import time
import zipfile
from pathlib import Path
from typing import Any

import yaml

from astsmc_eval.cli import Parser, run
from astsmc_eval.io import write_atomic
from astsmc_gym import RESIDUAL_ENV_ID
from astsmc_gym.params import DT
from astsmc_gym.suites import TRAIN_SEEDS, VALIDATION_SUITE, Suite, check_training_seeds, load_suite

__all__ = ["check_out_folder", "load_hyperparams", "main", "saved_args", "train"]

HYPERPARAMS = Path(__file__).with_name("hyperparams")
#: keys of ours beside SB3's constructor arguments
EXTRA_KEYS = (
    "n_timesteps",
    "policy",
    "n_envs",
    "env_kwargs",
    "warmup_std",
    "initial_std",
    "eval_freq",
    "eval_episodes",
    "checkpoint_freq",
    "noise_type",
    "noise_std",
    "per_joint",
    "joint_weights",
)
ALGOS = ("sac", "td3", "ppo")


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


def load_hyperparams(algo: str, config: str | Path | None = None, env_id: str = RESIDUAL_ENV_ID) -> dict[str, Any]:
    """The algorithm's defaults for ``env_id``, updated by a ``--config`` YAML file."""
    if algo not in ALGOS:
        raise ValueError(f"--algo: {algo!r} is not one of {list(ALGOS)}")
    table = yaml.safe_load((HYPERPARAMS / f"{algo}.yml").read_text())
    params = dict(table[env_id])
    if config is not None:
        from astsmc_gym.datafiles import read_data_file

        extra = read_data_file(config, "config")
        if isinstance(extra, dict) and env_id in extra:  # the zoo's layout, keyed by env id
            extra = extra[env_id]
        if not isinstance(extra, dict):
            raise ValueError(f"config file {str(config)!r}: expected a mapping of hyperparameters")
        unknown = sorted(set(extra) - set(params) - set(_sb3_arguments(algo)) - set(EXTRA_KEYS))
        if unknown:
            valid = sorted(set(params) | set(_sb3_arguments(algo)) | set(EXTRA_KEYS))
            raise ValueError(f"config file {str(config)!r}: unknown key(s) {unknown}; valid keys are {valid}")
        params.update(extra)
    for key in SCHEDULED:  # a bad schedule fails here, before a run's folder is written
        if key in params:
            schedule(key, params[key])
    try:
        validation_episodes(params)
    except (TypeError, ValueError) as e:
        raise ValueError(f"eval_episodes: {e}") from None
    return params


def validation_episodes(params: dict[str, Any]) -> Suite:
    """The validation episodes a run scores its checkpoints on: the first ``eval_episodes``
    (16 by default) of the validation suite.
    """
    return load_suite(VALIDATION_SUITE).head(int(params.get("eval_episodes", 16)))


def _sb3_arguments(algo: str) -> list[str]:
    import inspect

    from astsmc_train.algorithms import ALGORITHMS

    return [p for p in inspect.signature(ALGORITHMS[algo].__init__).parameters if p not in ("self", "env", "policy")]


def _checkpoints(folder: Path, off_policy: bool) -> list[tuple[Path, Path | None]]:
    """The checkpoints whose files are all there, newest first."""
    found = []
    for z in folder.glob("model_*_steps.zip"):
        m = re.fullmatch(r"model_(\d+)_steps\.zip", z.name)
        if m:
            found.append((int(m.group(1)), z))
    out = []
    for steps, z in sorted(found, reverse=True):
        buf = folder / f"model_replay_buffer_{steps}_steps.pkl"
        if zipfile.is_zipfile(z) and (buf.exists() or not off_policy):
            out.append((z, buf if off_policy else None))
    return out


def _load_checkpoint(cls: Any, folder: Path, off_policy: bool, env: Any, tb: str) -> Any:
    """The newest checkpoint that loads whole (a SIGKILL may have cut the last one's files)."""
    for model_path, buffer_path in _checkpoints(folder, off_policy):
        try:
            model = cls.load(model_path, env=env, device="cpu", tensorboard_log=tb)  # our own, trusted file
            if buffer_path is not None:
                model.load_replay_buffer(buffer_path)
        except Exception as e:  # a truncated zip or pickle: fall back to the one before
            print(f"skipping checkpoint {model_path.name}: {type(e).__name__}: {e}", file=sys.stderr)
            continue
        print(f"resuming from {model_path.name} at {model.num_timesteps} steps", file=sys.stderr)
        return model
    return None


def train(args: argparse.Namespace, command: str) -> Path:
    """Run (or resume) one training; returns the run's folder."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecMonitor

    from astsmc_baselines.residual import make_residual_vector_env
    from astsmc_train.algorithms import ALGORITHMS, zero_last_layer
    from astsmc_train.callbacks import SpeedCallback, ValidationCallback
    from astsmc_train.vec_env import NativeVecEnv, PerJointVecEnv

    out = Path(args.out)
    check_out_folder(out, args.resume)
    if args.resume and not (out / "config.yml").exists():
        raise ValueError(f"--resume: {str(out)!r} holds no run to resume (no config.yml)")
    if args.resume:  # the run's own settings, whatever the flags say now
        params = yaml.safe_load((out / "config.yml").read_text())
        saved = saved_args(out)
        for key in ("algo", "seed", "no_base"):
            if key in saved:
                setattr(args, key, saved[key])
    else:
        params = load_hyperparams(args.algo, args.config)  # a bad config fails before the folder exists
        if args.timesteps is not None:
            params["n_timesteps"] = args.timesteps
        if args.no_base:  # no ASTSMC: the full voltage range, and no adaptation gain to set
            kept = {k: v for k, v in params.get("env_kwargs", {}).items() if k != "base_kappa"}
            params["env_kwargs"] = {**kept, "base": False, "residual_limit": None}
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(out / "config.yml", yaml.safe_dump(params, sort_keys=True))
        write_atomic(out / "args.yml", yaml.safe_dump(vars(args), sort_keys=True))
        write_atomic(out / "command.txt", command + "\n")
    n_envs = int(params["n_envs"])
    seeds = [TRAIN_SEEDS.start + args.seed * n_envs + i for i in range(n_envs)]
    check_training_seeds(seeds)
    torch.set_num_threads(max(1, args.threads))
    env_kwargs = dict(params.get("env_kwargs", {}))
    venv = make_residual_vector_env(num_envs=n_envs, scenario="randomized", dt=DT, **env_kwargs)
    residual = venv.residual_settings
    per_joint = bool(params.get("per_joint", False))
    if params.get("joint_weights") is not None and not per_joint:
        raise ValueError("joint_weights: only a per-joint run (per_joint: true) weighs the joints' rewards")
    env = VecMonitor(PerJointVecEnv(venv, params.get("joint_weights")) if per_joint else NativeVecEnv(venv))
    periods_per_step = residual.decision_period * n_envs / env.num_envs  # control periods per SB3 timestep
    env.seed(seeds[0])
    cls = ALGORITHMS[args.algo]
    kwargs = {k: schedule(k, v) if k in SCHEDULED else v for k, v in params.items() if k not in EXTRA_KEYS}
    if params.get("noise_type") == "normal":
        dims = env.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(mean=[0.0] * dims, sigma=[float(params["noise_std"])] * dims)
    model = None
    if args.resume:
        model = _load_checkpoint(cls, out / "checkpoints", args.algo != "ppo", env, str(out / "tb"))
    resumed = model is not None
    if args.resume and not resumed:
        print("no complete checkpoint to resume from: starting this run from scratch", file=sys.stderr)
    if model is None:
        model = cls(
            params["policy"], env, seed=args.seed, device="cpu", tensorboard_log=str(out / "tb"), verbose=0, **kwargs
        )
        zero_last_layer(model, params.get("initial_std"))
    if hasattr(model, "warmup_std"):
        model.warmup_std = float(params.get("warmup_std", 0.1))
    suite = validation_episodes(params)
    callbacks = CallbackList(
        [
            CheckpointCallback(
                max(1, int(params["checkpoint_freq"]) // env.num_envs),  # SB3 timesteps, over its sub-envs
                str(out / "checkpoints"),
                name_prefix="model",
                save_replay_buffer=args.algo != "ppo",
            ),
            ValidationCallback(suite, out, int(params["eval_freq"]), residual, DT, per_joint),
            SpeedCallback(periods_per_step),
        ]
    )
    total = int(params["n_timesteps"])
    remaining = max(0, total - model.num_timesteps)
    t0 = time.perf_counter()
    model.learn(
        remaining,
        callback=callbacks,
        progress_bar=not args.no_progress,
        reset_num_timesteps=not resumed,
        tb_log_name="run",
    )
    wall = time.perf_counter() - t0
    model.save(out / "final_model.zip")
    periods = round(remaining * periods_per_step)
    print(
        f"trained {remaining} agent steps ({periods / 1e6:.1f} M env-steps) in {wall:.0f} s: "
        f"{periods / max(wall, 1e-9):.0f} env-steps/s; run in {out}"
    )
    return out


def check_out_folder(out: Path, resume: bool) -> None:
    """Refuse an ``--out`` that already holds files, unless the run is resumed."""
    if out.exists() and any(out.iterdir()) and not resume:
        raise ValueError(f"--out: {str(out)!r} already holds a run; pass --resume to continue it, or another folder")


def saved_args(out: Path) -> dict[str, Any]:
    """The ``args.yml`` of the run in ``out`` ({} when there is none or it is unreadable)."""
    try:
        saved = yaml.safe_load((out / "args.yml").read_text())
    except (OSError, yaml.YAMLError):
        return {}
    return saved if isinstance(saved, dict) else {}


def parser() -> Parser:
    """The command line of ``astsmc-train``."""
    p = Parser(prog="astsmc-train", description="Train a residual agent on ThreeDofArmResidual-v0.")
    p.add_argument("--algo", choices=ALGOS, default="sac")
    p.add_argument("--timesteps", type=int, help="agent steps (decisions), summed over sub-envs")
    p.add_argument("--seed", type=int, default=0, help="training seed (episodes from TRAIN_SEEDS)")
    p.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        help="train an ensemble: one member per seed, side by side (astsmc_train.ensemble)",
    )
    p.add_argument("--jobs", type=int, help="with --seeds: members trained at once (default: one per core)")
    p.add_argument("--out", required=True, help="the run's folder")
    p.add_argument("--config", help="YAML file of hyperparameters overriding train/hyperparams/ALGO.yml")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--no-base", action="store_true", help="switch ASTSMC off: pure RL with the full voltage range")
    p.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    """Command line; returns the exit status (the contract of :mod:`astsmc_eval.cli`)."""
    command = shlex.join(["astsmc-train", *(sys.argv[1:] if argv is None else argv)])
    return run("astsmc-train", parser(), lambda args: _main(args, command), argv)


def _main(args: argparse.Namespace, command: str) -> int:
    """Check the arguments, then train one run or an ensemble."""
    if args.timesteps is not None and args.timesteps < 1:
        raise ValueError(f"--timesteps: expected a positive number, got {args.timesteps}")
    if args.seed < 0:
        raise ValueError(f"--seed: expected a non-negative integer, got {args.seed}")
    if args.seeds is not None and min(args.seeds) < 0:
        raise ValueError(f"--seeds: expected non-negative integers, got {args.seeds}")
    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs: expected a positive number, got {args.jobs}")
    if args.resume and args.seeds is None:  # an ensemble's folder resumes as an ensemble
        saved = saved_args(Path(args.out))
        if saved.get("seeds"):
            for key in ("algo", "seeds", "no_base", "timesteps", "config"):
                setattr(args, key, saved.get(key, getattr(args, key)))
    if args.seeds is not None:
        from astsmc_train.ensemble import train_ensemble

        train_ensemble(args, command)
    else:
        train(args, command)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
