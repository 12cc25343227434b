"""``astsmc-train --seeds S1 S2 ...``: an ensemble, one training per seed, run side by side.

Each member is an ordinary run of ``astsmc-train`` (``python -m astsmc_train ... --seed S --out
OUT/seed_S``) in its own process, with the same algorithm, configuration, budget and flags;
at most ``--jobs`` run at once (default: one per core), each with ``--threads / jobs`` torch
threads. A member's output goes to ``OUT/seed_S.log``. When every member has finished,
``OUT/ensemble.yml`` (:mod:`astsmc_eval.ensemble`) lists their ``best_model.zip``: as a policy the
ensemble acts with the mean of the members' deterministic actions. ``--resume`` continues
every member that has not finished (from its last checkpoint, or from scratch if it had none)
and leaves finished ones alone; on a finished ensemble it does nothing. The ensemble's folder
has one writer (``OUT/.lock``, held for the whole run; each member locks its own folder), and
its config is checked in full (one member's env and model are built) before the folder is
created. A progress bar counts the members' validated timesteps.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import yaml

from astsmc_eval.ensemble import MANIFEST, write_manifest
from astsmc_eval.io import write_atomic
from astsmc_train.cli import build, check_out_folder, resolve_params
from astsmc_train.files import MAX_VALIDATION_BYTES, read_json, read_tail

__all__ = ["member_command", "member_dir", "train_ensemble"]


def member_dir(out: str | Path, seed: int) -> Path:
    """The run folder of the member of seed ``seed`` in the ensemble folder ``out``."""
    return Path(out) / f"seed_{seed}"


def _member_log(out: Path, seed: int) -> Path:
    """Where the member of seed ``seed`` writes its output."""
    return out / f"seed_{seed}.log"


def member_command(args: argparse.Namespace, seed: int, threads: int, resume: bool) -> list[str]:
    """The command line of the member of seed ``seed`` (``python -m astsmc_train ...``)."""
    cmd = [sys.executable, "-m", "astsmc_train", "--algo", args.algo, "--seed", str(seed)]
    cmd += ["--out", str(member_dir(args.out, seed)), "--threads", str(threads), "--no-progress"]
    if args.timesteps is not None:
        cmd += ["--timesteps", str(args.timesteps)]
    if args.config:
        cmd += ["--config", str(Path(args.config).resolve())]
    if args.no_base:
        cmd.append("--no-base")
    if resume:
        cmd.append("--resume")
    return cmd


def _validated_timesteps(run: Path) -> int:
    """The last validated timestep of a member's run (0 before its first validation)."""
    path = run / "validation.json"
    try:
        curve = read_json(path, MAX_VALIDATION_BYTES, str(path))["curve"]
        return int(curve[-1]["timesteps"]) if curve else 0
    except (ValueError, KeyError, IndexError, TypeError):
        return 0


def train_ensemble(args: argparse.Namespace, command: str) -> Path:
    """Train (or resume) one member per seed of ``args.seeds``; returns the ensemble's manifest.

    Raises:
        ValueError: a bad configuration (before anything is written), an ``--out`` that holds
            another run, or members that failed (naming their seeds and logs).
    """
    from astsmc_train.checkpoints import lock_folder

    seeds = list(dict.fromkeys(args.seeds))
    if len(seeds) != len(args.seeds):
        raise ValueError(f"--seeds: expected distinct seeds, got {args.seeds}")
    out = Path(args.out)
    check_out_folder(out, args.resume)
    runs = {s: member_dir(out, s) for s in seeds}
    if args.resume and (out / MANIFEST).is_file() and all((r / "final_model.zip").is_file() for r in runs.values()):
        print(f"--resume: the ensemble in {str(out)!r} has finished ({MANIFEST}); nothing to do")
        return out / MANIFEST
    params = resolve_params(args)  # a bad config fails before the folder exists
    if args.resume:
        if not any((r / "config.yml").is_file() for r in runs.values()):
            raise ValueError(f"--resume: {str(out)!r} holds no ensemble to resume (no seed_S/config.yml)")
    else:  # the config in full, before the folder exists: the first member's env and model, built
        from astsmc_gym.suites import TRAIN_SEEDS, check_training_seeds

        n_envs = int(params["n_envs"])
        check_training_seeds([TRAIN_SEEDS.start + s * n_envs + i for s in seeds for i in range(n_envs)])
        build(argparse.Namespace(**{**vars(args), "seed": seeds[0], "threads": 1}), params, runs[seeds[0]])
    out.mkdir(parents=True, exist_ok=True)
    with lock_folder(out):
        if not args.resume:
            check_out_folder(out, False)  # again, now that no one else can write to it
            write_atomic(out / "args.yml", yaml.safe_dump(vars(args), sort_keys=True))
            write_atomic(out / "command.txt", command + "\n")
        return _run_members(args, command, out, seeds, runs, int(params["n_timesteps"]))


def _run_members(
    args: argparse.Namespace, command: str, out: Path, seeds: list[int], runs: dict[int, Path], total: int
) -> Path:
    """Run the members that have not finished, at most ``--jobs`` at once, then write the
    manifest; ``total`` is each member's budget [SB3 timesteps].
    """
    from tqdm import tqdm

    jobs = max(1, min(args.jobs or os.cpu_count() or 1, len(seeds)))
    threads = max(1, args.threads // jobs)
    todo = [s for s in seeds if not (runs[s] / "final_model.zip").is_file()]
    running: dict[int, subprocess.Popen[bytes]] = {}
    failed: list[int] = []
    bar = tqdm(total=total * len(seeds), unit="step", desc=f"{len(seeds)} members", disable=args.no_progress)
    try:
        while todo or running:
            while todo and len(running) < jobs:
                s = todo.pop(0)
                cmd = member_command(args, s, threads, resume=(runs[s] / "config.yml").is_file())
                with open(_member_log(out, s), "ab") as log:
                    running[s] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
            time.sleep(0.5)
            for s, proc in list(running.items()):
                if proc.poll() is not None:
                    del running[s]
                    if proc.returncode != 0:
                        failed.append(s)
            bar.n = sum(min(total, _validated_timesteps(r)) for r in runs.values())
            bar.refresh()
    finally:  # an interrupted ensemble stops its members; --resume continues them
        for proc in running.values():
            proc.terminate()
        for proc in running.values():
            proc.wait()
        bar.close()
    if failed:
        logs = ", ".join(str(_member_log(out, s)) for s in failed)
        raise ValueError(f"members of seeds {failed} failed; see {logs} (rerun with --resume to continue them)")
    manifest = write_manifest(out / MANIFEST, [runs[s] / "best_model.zip" for s in seeds], seeds=seeds, command=command)
    for s in seeds:
        lines = read_tail(_member_log(out, s)).strip().splitlines()
        print(f"seed {s}: {lines[-1] if lines else 'done'}")
    print(f"ensemble of {len(seeds)} members: {manifest}")
    return manifest
