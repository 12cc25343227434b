"""What Tune's TensorBoardX logger costs a sweep's start on the 2-core machine: the sweep as
``astsmc-tune`` runs it (no TensorBoardX) against the same sweep with Tune's automatic loggers
on (``TUNE_DISABLE_AUTO_CALLBACK_LOGGERS=0``, which adds TensorBoardX's when it is installed).

Tune adds a TensorBoardX logger whenever ``tensorboardX`` is importable (``ray[tune]`` brings
it), and that logger imports torch in the driver when the first result arrives or earlier: CPU
time taken, on a 2-core machine, from the workers starting the first trials.
:func:`astsmc_eval.sweep.run_sweep` therefore turns the automatic loggers off and passes Tune's
JSON and CSV loggers itself (docs/speed.md).

Each round runs both variants, in that order or the other (alternating), each in a fresh
Python process (so that torch is not already imported), on a fresh local Ray with 2 CPUs:
``astsmc-tune``'s engine, :func:`astsmc_eval.sweep.run_sweep` with the trainable
:func:`astsmc_eval.tune.classical_trainable` (``pid-bandwidth`` from its shipped starts, then
TPE's random points), ``--trials`` trials on ``tracking-validation``'s first ``--episodes``
episodes. A child prints, as JSON: the driver's CPU time during ``run_sweep`` [s], the wait
from the call to the first trial's start [s] (each record's arrival less the trial's own
time), the sweep's wall time [s], whether torch was imported in the driver, and whether
TensorBoardX event files were written.

Prints each round and, over the rounds, the paired difference (TensorBoardX on less the
default) of each time, as its mean with a 95 % Student t interval.

Run: ``python benchmarks/bench_sweep_start.py [--rounds 5] [--trials 4] [--episodes 5]`` (one round
gives no interval).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from astsmc_eval.io import sigterm_raises
from astsmc_gym.metrics import ci95

VARIANTS = ("default", "tensorboardx")  #: astsmc-tune's sweep; the same with Tune's automatic loggers
STOP_TIMEOUT_S = 60.0  #: on a stop, how long a child may take to shut its Ray down before it is killed [s]


def child(variant: str, trials: int, episodes: int) -> dict[str, float | bool]:
    """One sweep in this (fresh) process; what the module docstring lists."""
    if variant == "tensorboardx":
        os.environ["TUNE_DISABLE_AUTO_CALLBACK_LOGGERS"] = "0"  # run_sweep only sets it if unset
    from astsmc_eval import tune
    from astsmc_eval.ray_cluster import ray_session
    from astsmc_eval.sweep import run_sweep

    method = tune.METHODS["pid-bandwidth"]
    space = tune.method_space(method, None)
    suites = tune.load_suites(["tracking-validation"], episodes)
    reference = tune.astsmc_reference(suites)
    starts: list[float] = []
    with sigterm_raises(), tempfile.TemporaryDirectory(prefix="bench-sweep-start-") as tmp, ray_session(None, 2):
        out = Path(tmp)
        trainable = tune.classical_trainable(method, space, suites, reference, tune.DEFAULT_BUDGET_MARGIN, None)
        torch_before = "torch" in sys.modules
        t0, c0 = time.perf_counter(), time.process_time()
        run_sweep(
            trainable,
            space,
            trials=trials,
            workers=2,
            seed=0,
            out=out,
            starts=[space.flat(d) for d in method.defaults()][:trials],
            on_record=lambda r: starts.append(time.perf_counter() - r.wall_time_s),
        )
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        events = any(p.name.startswith("events.out.tfevents") for p in (out / "ray").rglob("*"))
    return {
        "driver_cpu": cpu,
        "first_start": min(starts) - t0,
        "sweep": wall,
        "torch_before": torch_before,
        "torch_after": "torch" in sys.modules,
        "events": events,
    }


def run_child(variant: str, trials: int, episodes: int) -> dict[str, float | bool]:
    """:func:`child` in a fresh Python process; its result."""
    argv = [sys.executable, __file__, "--child", variant, "--trials", str(trials), "--episodes", str(episodes)]
    with subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as proc:
        try:
            stdout, stderr = proc.communicate()
        except BaseException:  # Ctrl-C or SIGTERM here: the child shuts its Ray down, then goes
            proc.terminate()
            try:
                proc.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
            raise
    lines = [line for line in stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (stderr.strip().splitlines() or ["no output"])[-1]
        raise SystemExit(f"the {variant} sweep failed (status {proc.returncode}): {tail}")
    return json.loads(lines[-1])


def main() -> int:
    """Run the rounds and print the paired differences."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--trials", type=int, default=4)
    p.add_argument("--episodes", type=int, default=5, help="episodes of tracking-validation (default 5)")
    p.add_argument("--child", choices=VARIANTS, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.rounds < 1 or args.trials < 1 or args.episodes < 1:
        got = f"{args.rounds}, {args.trials}, {args.episodes}"
        p.error(f"--rounds, --trials and --episodes >= 1 expected, got {got}")
    if args.child:
        print(json.dumps(child(args.child, args.trials, args.episodes)), flush=True)
        return 0
    try:
        import tensorboardX  # noqa: F401
    except ImportError:
        print("tensorboardX is not installed: Tune adds no TensorBoardX logger here, nothing to measure")
        return 0
    from bench_tune import Stop  # here, not at the top: a child measures its own imports

    load = os.getloadavg()
    print(f"load average at start {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} ({os.cpu_count()} cores)")
    diffs: dict[str, list[float]] = {"driver_cpu": [], "first_start": [], "sweep": []}
    with Stop("round", args.rounds) as stop:  # Ctrl-C or SIGTERM: the running child is stopped too
        for r in range(args.rounds):
            order = VARIANTS if r % 2 == 0 else VARIANTS[::-1]
            res = {v: run_child(v, args.trials, args.episodes) for v in order}
            for k in diffs:
                diffs[k].append(float(res["tensorboardx"][k]) - float(res["default"][k]))
            stop.done()
            for v, x in res.items():
                print(
                    f"round {r + 1}, {v}: driver CPU {x['driver_cpu']:.2f} s, first trial at "
                    f"{x['first_start']:.2f} s, sweep {x['sweep']:.1f} s; torch in the driver {x['torch_after']} "
                    f"(before the sweep {x['torch_before']}); event files {x['events']}",
                    flush=True,
                )
    if stop.finished:
        print(f"over {stop.finished} round(s), TensorBoardX's logger on less astsmc-tune's sweep (mean +- 95 %):")
        for k, label in (("driver_cpu", "driver CPU"), ("first_start", "first trial's start"), ("sweep", "sweep wall")):
            d = np.asarray(diffs[k])
            half = f" +- {ci95(d):.2f} s" if d.size > 1 else " (one round: no interval)"
            print(f"  {label}: {d.mean():+.2f} s{half}")
    return stop.status


if __name__ == "__main__":
    sys.exit(main())
