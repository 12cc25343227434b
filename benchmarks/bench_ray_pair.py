"""Where the goal's figure goes at 2 workers: Ray's own cost against the machine's two-core
scaling, measured in short interleaved blocks so that the machine's drift hits all sides alike.

``bench_tune.py`` measures the goal's figure, overhead(2) = wall_ray(2) / (wall_serial / 2) - 1,
with the Ray sweep, the one-process reference and 2 plain processes minutes apart; on this
shared machine that mixed phases (the same trials ran 26 % slower in Ray's workers than in the
plain processes a few minutes later, while one Ray worker beside one plain process at the same
moment cost +1.7 %; docs/speed.md). This bench runs them side by side, block after block,
over the same K points:

* ``ray``: a 2-worker sweep as ``astsmc-tune`` runs it (:func:`bench_tune.ray_sweep`: a fresh
  local Ray, :func:`astsmc_eval.sweep.run_sweep` with :func:`astsmc_eval.tune.classical_trainable`,
  ``trials.json`` after every trial), the points given as its starts; its wall is the sweep
  proper (``ray.init`` and shutdown left out, as the goal's figure leaves them out);
* ``plain``: the same points in 2 spawned processes without Ray, each trial started as the
  sweep's schedule starts it (:func:`bench_tune.plain`; process start and imports included);
* ``serial``: the same points one after another in this process;
* ``idle``: the ``plain`` side again, beside a fresh local Ray with 2 CPUs that runs nothing
  (started just before, as the sweep's is): what Ray's daemons cost the trials by being there.

The order of the four rotates from block to block: cyclic shifts, then their reverses (8
orders), so over 4 blocks each side runs once in each position. Each block gives

    1 + overhead(2) = wall_ray / (wall_serial / 2) = (wall_ray / wall_plain) x (wall_plain / (wall_serial / 2))

that is, Ray's own cost at 2 workers (against 2 plain processes at nearly the same moment)
times the machine's own cost of running 2 busy processes (no engine); and Ray's own cost
splits again, wall_ray / wall_plain = (wall_ray / wall_idle) x (wall_idle / wall_plain), into
its workers and Tune (against plain processes beside an idle Ray) and its daemons' presence. The bench prints each
factor per block and their means with 95 % Student t intervals over the blocks, the trials' own
time in Ray's workers against the plain processes, the sweep's time outside its trials (the
first trial's start, the schedule's wait), and the machine alone (:func:`bench_tune.machine_probe`:
2 pure-Python loops against one). The verdict on the goal's figure follows ``bench_tune``'s rule
(PASS when the whole interval lies below 10 %, FAIL above, else UNDECIDED). The objectives of
all four sides must agree bit for bit (asserted).

Ctrl-C or SIGTERM (``kill``) stops the run: it prints the summary over the blocks it has
finished (at least 2) and exits with 130, as the project's commands do, with Ray shut down. One
``sigterm_raises`` covers the run: :func:`astsmc_eval.ray_cluster.ray_session` keeps it through
each Ray session (``ray.init`` would install Ray's own handler), a Ray's start included.

Short blocks weigh the sweep's fixed start (fresh actors that import the project, a few
seconds) more than the goal's 64-trial sweep does: the per-trial figures (own time) and the
share outside the trials tell that apart.

Run: ``python benchmarks/bench_ray_pair.py [--trials 16] [--blocks 8] [--episodes 100]
[--method pid-bandwidth] [--schedule window|batch]``. The run of 2026-12-24 (docs/speed.md) had
three sides, without ``idle``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_ray_worker import points
from bench_tune import (
    GOAL,
    Setup,
    Stop,
    _plain_trial,
    add_setup_options,
    begin,
    end,
    machine_probe,
    plain,
    ray_sweep,
    verdict,
)

from astsmc_eval import sweep
from astsmc_eval.ray_cluster import ray_session
from astsmc_eval.sweep import TrialRecord
from astsmc_gym.metrics import ci95

SIDES = ("ray", "plain", "serial", "idle")
_SHIFTS = [SIDES[i:] + SIDES[:i] for i in range(len(SIDES))]
ORDERS = _SHIFTS + [o[::-1] for o in _SHIFTS]  #: block b runs its sides in ORDERS[b % 8]


def serial(setup: Setup, pts: list[dict[str, Any]]) -> tuple[float, float, list[float]]:
    """The points one after another in this process: wall [s], the trials' own time [s] and
    their objectives.
    """
    t0, own, objectives = time.perf_counter(), 0.0, []
    for p in pts:
        objective, start, end = _plain_trial(setup.method.name, p, setup.suites, setup.reference)
        own += end - start
        objectives.append(objective)
    return time.perf_counter() - t0, own, objectives


def one_block(
    setup: Setup, pts: list[dict[str, Any]], truth: list[TrialRecord], order: tuple[str, ...], schedule: str, tmp: Path
) -> dict[str, float]:
    """One block: the four sides in ``order``; their walls and own times [s], checked against
    ``truth`` (the warm-up's objectives).
    """
    x: dict[str, float] = {}
    for side in order:
        if side == "ray":
            r = ray_sweep(setup, len(pts), 2, schedule, tmp, points=pts)  # the sweep's trials: the block's points
            got = [(rec.params, rec.objective) for rec in r["records"]]
            assert got == [(t.params, t.objective) for t in truth], "Ray's trials differ from the warm-up's"
            x |= {"ray": r["sweep"], "ray_own": r["trial_time"], "wait": r["wait"], "first_start": r["first_start"]}
        elif side == "plain":
            x["plain"], x["plain_own"] = plain(setup, truth, 2, schedule)  # asserts the objectives
        elif side == "idle":
            with ray_session(None, 2):
                x["idle"], x["idle_own"] = plain(setup, truth, 2, schedule)
        else:  # serial
            x["serial"], x["serial_own"], objectives = serial(setup, pts)
            assert objectives == [t.objective for t in truth], "this process's objectives differ from the warm-up's"
    x["machine"] = machine_probe(2)
    return x


LABELS = {  #: each figure of :func:`factors`, as the summary names it
    "goal": "the goal's figure: Ray's 2 workers against one process / 2",
    "ray_plain": "  = Ray's own cost: Ray's 2 workers against 2 plain processes",
    "plain_serial": "  x the machine's: 2 plain processes against one process / 2",
    "ray_idle": "Ray's own cost = its workers and Tune: against 2 plain processes beside an idle Ray",
    "idle_plain": "  x its daemons: 2 plain processes beside an idle Ray against without",
    "own_idle_plain": "the trials' own time, plain processes beside an idle Ray against without",
    "own_ray_plain": "the trials' own time, Ray's workers against the plain processes",
    "own_plain_serial": "the trials' own time, the plain processes against one process",
    "outside": "the sweep outside its trials, share of one process / 2",
    "first_start": "  of it, the first trial's start, share",
    "wait": "  of it, the schedule's wait, share",
    "machine": "the machine alone: 2 pure-Python loops against one",
}


def factors(x: dict[str, float]) -> dict[str, float]:
    """A block's figures (fractions; module docstring), keyed as :data:`LABELS`."""
    half = x["serial"] / 2
    return {
        "goal": x["ray"] / half - 1,
        "ray_plain": x["ray"] / x["plain"] - 1,
        "plain_serial": x["plain"] / half - 1,
        "ray_idle": x["ray"] / x["idle"] - 1,
        "idle_plain": x["idle"] / x["plain"] - 1,
        "own_idle_plain": x["idle_own"] / x["plain_own"] - 1,
        "own_ray_plain": x["ray_own"] / x["plain_own"] - 1,
        "own_plain_serial": x["plain_own"] / x["serial_own"] - 1,
        "outside": (x["ray"] - x["ray_own"] / 2) / half,
        "first_start": x["first_start"] / half,
        "wait": x["wait"] / half,
        "machine": x["machine"],
    }


def main() -> int:
    """Run the blocks and print the decomposition."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_setup_options(p)
    p.add_argument("--trials", type=int, default=16, help="points per block (default 16)")
    p.add_argument("--blocks", type=int, default=8, help="blocks (default 8: each order of the four once)")
    p.add_argument("--schedule", choices=sweep.SCHEDULES, default=sweep.DEFAULT_SCHEDULE)
    args = p.parse_args()
    if args.trials < 2 or args.blocks < 2:
        p.error(f"--trials and --blocks must be at least 2, got --trials {args.trials} --blocks {args.blocks}")
    begin()
    setup = Setup(args.method, args.suites, args.episodes)
    pts = points(setup, args.trials)
    _, _, objectives = serial(setup, pts)  # warm-up: numba's kernels, and the objectives all sides must give
    truth = [TrialRecord(n, pt, v, True) for n, (pt, v) in enumerate(zip(pts, objectives, strict=True))]
    episodes = sum(s.episodes for s in setup.suites)
    print(
        f"{args.method}: {args.trials} points a block x {args.blocks} blocks, {episodes} episodes a trial, "
        f"schedule {args.schedule}"
    )
    rows: list[dict[str, float]] = []
    with Stop("block", args.blocks) as stop, tempfile.TemporaryDirectory(prefix="bench-ray-pair-") as tmp:
        for b in range(args.blocks):
            order = ORDERS[b % len(ORDERS)]
            x = one_block(setup, pts, truth, order, args.schedule, Path(tmp))
            rows.append(factors(x))
            stop.done()  # before its line: a stop that follows the line counts the block
            print(block_line(b, order, x, rows[-1]), flush=True)
    if len(rows) >= 2:
        summary(rows, args.trials)
    end()
    return stop.status


def block_line(b: int, order: tuple[str, ...], x: dict[str, float], f: dict[str, float]) -> str:
    """Block ``b``'s printed line (0-based ``b``): its walls [s], its figures ``f`` (:func:`factors`)."""
    return (
        f"block {b + 1} ({' '.join(order)}): ray {x['ray']:.2f} s, plain {x['plain']:.2f} s, "
        f"serial {x['serial']:.2f} s, idle {x['idle']:.2f} s; "
        f"goal's figure {f['goal']:+.1%} = Ray against plain {f['ray_plain']:+.1%} "
        f"x plain against serial / 2 {f['plain_serial']:+.1%}; "
        f"Ray against idle {f['ray_idle']:+.1%}, idle against plain {f['idle_plain']:+.1%}; "
        f"own time {x['ray_own']:.1f} s in Ray's workers, {x['plain_own']:.1f} s plain, "
        f"{x['idle_own']:.1f} s beside the idle Ray, "
        f"{x['serial_own']:.1f} s here; first trial's start {x['first_start']:.1f} s, schedule's wait "
        f"{x['wait']:.1f} s; machine alone {f['machine']:+.1%}; load {os.getloadavg()[0]:.2f}"
    )


def summary(rows: list[dict[str, float]], trials: int) -> None:
    """Print each figure's mean with its 95 % interval over the blocks ``rows`` (at least 2), and
    the verdict on the goal's figure.
    """
    print(f"over {len(rows)} blocks: mean +- 95 % interval (median); blocks")
    for key, name in LABELS.items():
        values = [r[key] for r in rows]
        mean, half = statistics.fmean(values), ci95(values)
        print(
            f"{name}: {mean:+.1%} +- {half:.1%} ({statistics.median(values):+.1%}); "
            + " ".join(f"{v:+.1%}" for v in values)
        )
    goal = [r["goal"] for r in rows]
    mean, half = statistics.fmean(goal), ci95(goal)
    print(
        f"{verdict(mean, half)}: the goal's figure in {trials}-trial blocks {mean:+.1%} +- {half:.1%} "
        f"(goal < {GOAL:.0%}; PASS needs the whole interval below it, FAIL above it)"
    )


if __name__ == "__main__":
    sys.exit(main())
