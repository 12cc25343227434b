"""``astsmc-train --seeds S1 S2 ...``: an ensemble, one training per seed, run side by side on Ray.

Each member is an ordinary run of ``astsmc-train`` (``astsmc-train ... --seed S --out
OUT/seed_S --threads 1``, :func:`member_argv`), trained as a Ray task that asks for one CPU and
sets one BLAS and one torch thread (:func:`astsmc_eval.ray_cluster.one_thread`), in a worker
process of its own, with the same algorithm, configuration, budget and flags. Ray runs on this
machine with its cores (``--jobs N``: with N CPUs), or on a running cluster named by
``--address`` or ``RAY_ADDRESS`` (:func:`astsmc_eval.ray_cluster.ray_session`); on a cluster
``OUT`` (and ``--config``) must be on a filesystem that every node mounts at the same path, and
every node needs this package installed. At most ``--jobs`` members run at once (default: every
CPU Ray has). A member's output (its file descriptors 1 and 2, so C-level output too) goes to
``OUT/seed_S.log``, whose first line names the Ray worker's pid and host. When every member has
finished, ``OUT/ensemble.yml`` (:mod:`astsmc_eval.ensemble`) lists their ``best_model.zip``:
as a policy the ensemble acts with the mean of the members' deterministic actions.

An interrupted ensemble (Ctrl-C, SIGTERM) cancels its running members (their workers are
killed, as a SIGKILL leaves a run); a member that fails, or whose worker dies, is named with
its log, and no manifest is written. ``--resume`` continues every member that has not finished
(from its last checkpoint, or from scratch if it had none) and leaves finished ones alone; on
a finished ensemble it does nothing. The ensemble's folder has one writer (``OUT/.lock``, held
for the whole run; each member locks its own folder), and its config is checked in full (one
member's env and model are built) before the folder is created. A progress bar counts the
members' validated timesteps.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
from pathlib import Path
from typing import Any

import yaml

from astsmc_eval.ensemble import MANIFEST, write_manifest
from astsmc_eval.io import sigterm_raises, write_atomic
from astsmc_eval.ray_cluster import check_address, ray_session, require_ray
from astsmc_train.cli import build, check_out_folder, resolve_params
from astsmc_train.files import MAX_VALIDATION_BYTES, read_json, read_tail

__all__ = ["member_argv", "member_dir", "train_ensemble"]

#: how long an interrupted ensemble waits for Ray to report its cancelled members [s]
CANCEL_WAIT = 30.0
#: how often the progress bar reads the members' validation curves [s]
POLL = 1.0


def member_dir(out: str | Path, seed: int) -> Path:
    """The run folder of the member of seed ``seed`` in the ensemble folder ``out``."""
    return Path(out) / f"seed_{seed}"


def _member_log(out: Path, seed: int) -> Path:
    """Where the member of seed ``seed`` writes its output."""
    return out / f"seed_{seed}.log"


def member_argv(args: argparse.Namespace, seed: int, resume: bool) -> list[str]:
    """The arguments of the member of seed ``seed``: ``astsmc-train ARGV`` trains it alone.

    Its folder and ``--config`` are absolute paths: a Ray worker (on a cluster, on another
    node) does not share the driver's working folder.
    """
    argv = ["--algo", args.algo, "--seed", str(seed), "--out", str(member_dir(Path(args.out).resolve(), seed))]
    argv += ["--threads", "1", "--no-progress"]
    if args.timesteps is not None:
        argv += ["--timesteps", str(args.timesteps)]
    if args.config:
        argv += ["--config", str(Path(args.config).resolve())]
    if args.no_base:
        argv.append("--no-base")
    if resume:
        argv.append("--resume")
    return argv


def _train_member(argv: list[str], log: str) -> int:
    """The Ray task of one member: ``astsmc_train.cli.main(argv)`` in this worker, with one
    thread, its output appended to ``log``; returns its exit status.

    Both file descriptors 1 and 2 (C-level output) and ``sys.stdout``/``sys.stderr`` (which
    Ray wraps) go to ``log`` for the task, and are restored afterwards.
    """
    from astsmc_eval.ray_cluster import one_thread
    from astsmc_train.cli import main

    one_thread()
    with open(log, "ab") as f:
        streams = sys.stdout, sys.stderr
        for stream in streams:
            stream.flush()
        saved = os.dup(1), os.dup(2)
        text = open(f.fileno(), "w", encoding="utf-8", errors="replace", buffering=1, closefd=False)
        try:
            os.dup2(f.fileno(), 1)
            os.dup2(f.fileno(), 2)
            sys.stdout = sys.stderr = text
            print(f"astsmc-train: Ray worker pid {os.getpid()} on {socket.gethostname()}")
            return main(argv)
        finally:
            text.flush()
            sys.stdout, sys.stderr = streams
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            text.close()


def _validated_timesteps(run: Path) -> int:
    """The last validated timestep of a member's run (0 before its first validation)."""
    path = run / "validation.json"
    try:
        curve = read_json(path, MAX_VALIDATION_BYTES, str(path))["curve"]
        return int(curve[-1]["timesteps"]) if curve else 0
    except (ValueError, KeyError, IndexError, TypeError):
        return 0


def train_ensemble(args: argparse.Namespace, command: str) -> Path:
    """Train (or resume) one member per seed of ``args.seeds`` on Ray; returns the ensemble's
    manifest.

    Raises:
        ValueError: without Ray, for a bad ``--address``/``RAY_ADDRESS`` or a cluster that
            does not answer, a bad configuration (all before anything is written), an
            ``--out`` that holds another run, or members that failed (naming their seeds and
            logs).
    """
    from astsmc_train.checkpoints import lock_folder

    require_ray()  # one line naming the extra, before anything else
    address = check_address(getattr(args, "address", None))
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
    with sigterm_raises(), ray_session(address, args.jobs) as ray:  # a cluster that does not answer: no folder
        out.mkdir(parents=True, exist_ok=True)
        with lock_folder(out):
            if not args.resume:
                check_out_folder(out, False)  # again, now that no one else can write to it
                write_atomic(out / "args.yml", yaml.safe_dump(vars(args), sort_keys=True))
                write_atomic(out / "command.txt", command + "\n")
            return _run_members(ray, args, command, out, seeds, runs, int(params["n_timesteps"]))


def _run_members(
    ray: Any, args: argparse.Namespace, command: str, out: Path, seeds: list[int], runs: dict[int, Path], total: int
) -> Path:
    """Run the members that have not finished as Ray tasks, at most ``--jobs`` at once, then
    write the manifest; ``total`` is each member's budget [SB3 timesteps].
    """
    from tqdm import tqdm

    jobs = max(1, min(args.jobs or int(ray.cluster_resources().get("CPU", 1)), len(seeds)))
    task = ray.remote(num_cpus=1, max_retries=0, max_calls=1)(_train_member)  # a fresh worker per member
    todo = [s for s in seeds if not (runs[s] / "final_model.zip").is_file()]
    running: dict[Any, int] = {}  # Ray object ref -> seed
    failed: list[int] = []
    bar = tqdm(total=total * len(seeds), unit="step", desc=f"{len(seeds)} members", disable=args.no_progress)
    try:
        while todo or running:
            while todo and len(running) < jobs:
                s = todo.pop(0)
                argv = member_argv(args, s, resume=(runs[s] / "config.yml").is_file())
                running[task.remote(argv, str(_member_log(out, s).resolve()))] = s
            done, _ = ray.wait(list(running), num_returns=1, timeout=POLL)
            for ref in done:
                s = running.pop(ref)
                if not _succeeded(ray, ref, _member_log(out, s)):
                    failed.append(s)
            bar.n = sum(min(total, _validated_timesteps(r)) for r in runs.values())
            bar.refresh()
    finally:  # an interrupted ensemble stops its members; --resume continues them
        for ref in running:
            ray.cancel(ref, force=True)
        if running:
            ray.wait(list(running), num_returns=len(running), timeout=CANCEL_WAIT)
        bar.close()
    if failed:
        failed = [s for s in seeds if s in failed]
        logs = ", ".join(str(_member_log(out, s)) for s in failed)
        raise ValueError(f"members of seeds {failed} failed; see {logs} (rerun with --resume to continue them)")
    manifest = write_manifest(out / MANIFEST, [runs[s] / "best_model.zip" for s in seeds], seeds=seeds, command=command)
    for s in seeds:
        lines = read_tail(_member_log(out, s)).strip().splitlines()
        print(f"seed {s}: {lines[-1] if lines else 'done'}")
    print(f"ensemble of {len(seeds)} members: {manifest}")
    return manifest


def _succeeded(ray: Any, ref: Any, log: Path) -> bool:
    """Whether the finished member task ``ref`` returned exit status 0. A task that raised or
    whose worker died (``WorkerCrashedError``, a killed process, a lost node) has the reason
    appended to its ``log``.
    """
    try:
        status = ray.get(ref)
    except ray.exceptions.RayError as e:
        with open(log, "a", encoding="utf-8") as f:
            f.write(f"astsmc-train: the member's Ray task failed: {type(e).__name__}: {e}\n")
        return False
    return status == 0
