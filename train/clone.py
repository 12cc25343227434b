"""``python -m astsmc_train.clone``: a teacher's warm start alone, without SAC, to see how well
the actor clones its teacher before any training run.

    python -m astsmc_train.clone --config train/hyperparams/sac-teacher.yml [--seed 0]
        [--episodes 16] [--epochs 20] [--rounds 2] [--smoothing 0.05] [--temporal 1] [--save clone.zip]

It builds the run's env and model exactly as ``astsmc-train --algo sac --config FILE --seed S``
does (the flags replace the config's ``teacher_episodes``, ``bc_epochs``, ``dagger_rounds``,
``bc_smoothing`` and ``bc_temporal``), runs :func:`astsmc_train.teacher.warm_start` and prints its summary: the
teacher's and the clone's RMS [deg] and TV(u) [V/s] on the same held-out training episodes,
the clone's RMS on each DAgger round's episodes, the fit's error, the samples and the wall
time [s]. ``--save PATH.zip`` keeps the cloned model (an SB3 zip, as ``astsmc-train`` saves one)
and writes the resolved hyperparameters as ``config.yml`` beside it, as a run folder has them,
so that the leaderboard and ``astsmc-analysis`` score it as ``residual:PATH.zip``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

from astsmc_eval.cli import Parser, bounded_float, bounded_int, positive_int, run

__all__ = ["main"]

PROG = "python -m astsmc_train.clone"


def parser() -> Parser:
    """The tool's command line."""
    p = Parser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--config", required=True, help="a training config with a teacher (sac-teacher.yml, say)")
    p.add_argument("--seed", type=bounded_int(0, 10_000), default=0, help="the member whose episodes it uses")
    p.add_argument("--episodes", type=positive_int, help="teacher_episodes: episodes a round")
    p.add_argument("--epochs", type=positive_int, help="bc_epochs: passes of each fit")
    p.add_argument("--rounds", type=bounded_int(0, 10), help="dagger_rounds")
    p.add_argument("--smoothing", type=bounded_float(0.0, 10.0), help="bc_smoothing: sigma of the smoothness term")
    p.add_argument("--temporal", type=bounded_float(0.0, 1e6), help="bc_temporal: weight of the temporal term")
    p.add_argument("--save", help="write the cloned model to this .zip")
    return p


def body(args: argparse.Namespace) -> int:
    """Clone, print the summary as JSON."""
    import torch
    import yaml

    from astsmc_eval.io import write_atomic
    from astsmc_train.cli import build, check_params, load_hyperparams

    params = load_hyperparams("sac", args.config)
    for flag, key in (("episodes", "teacher_episodes"), ("epochs", "bc_epochs"), ("rounds", "dagger_rounds")):
        if getattr(args, flag) is not None:
            params[key] = getattr(args, flag)
    if args.smoothing is not None:
        params["bc_smoothing"] = args.smoothing
    if args.temporal is not None:
        params["bc_temporal"] = args.temporal
    params = check_params(params, "sac", f"config file {args.config!r} with the flags")
    if params.get("teacher") is None:
        raise ValueError(f"--config: {args.config!r} names no teacher (teacher: pid-tuned, say)")
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        built = build(argparse.Namespace(algo="sac", seed=args.seed, threads=1), params, Path(tmp))
        done, _ = built.warm_start(built.model)
    summary: dict[str, Any] = done._asdict()
    if args.save:
        built.model.save(args.save)
        write_atomic(Path(args.save).with_name("config.yml"), yaml.safe_dump(params, sort_keys=True))
        summary["saved"] = args.save
    print(json.dumps(summary, indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m astsmc_train.clone``; returns the exit status (:mod:`astsmc_eval.cli`)."""
    return run(PROG, parser(), body, argv)


if __name__ == "__main__":
    raise SystemExit(main())
