"""Are trials slower inside Ray Tune's workers than in a plain process? Both at once, so that the
machine's drift from minute to minute hits both alike.

``bench_tune.py`` runs the Ray sweep, the one-process reference and the plain processes one
after another, and on this shared machine some of its rounds ran the same trials about 14 %
slower in Ray's workers than in the plain processes that ran a few minutes later
(docs/speed.md). That is either Ray (its worker process, Tune's trainable thread, its daemons)
or the machine being slower in that phase. This bench tells them apart: in each round a
one-worker Ray Tune sweep (``astsmc-tune``'s engine, :func:`astsmc_eval.sweep.run_sweep` with
:func:`astsmc_eval.tune.classical_trainable`) and one plain spawned process run the same N
points at the same time, one per core of the 2-core machine, and each trial's own time is
compared: Tune's ``time_total_s`` in the worker against the same evaluation timed in the plain
process (``bench_tune``'s plain processes' trial, :func:`bench_tune._plain_trial`).

The points are fixed before the round (the method's shipped starts, then TPE's random start-up
proposals of seed 0), given to the sweep as its starts, so both sides evaluate the same points
in the same order; the objectives must agree bit for bit (asserted). Each side's first trial
(numba's cache loading in a fresh process) and any trial that did not run entirely while the
other side was busy are left out (the plain process starts a few seconds earlier: the sweep's
first worker takes that long to start).

Prints, per round and pooled over the rounds: the ratio of the trials' own time, Ray's worker
against the plain process, as a mean of per-trial paired ratios with its 95 % Student t
interval, and each side's wall time. A ratio whose interval holds 1 means that Ray's worker
runs a trial as fast as a plain process does at the same moment.

Run: ``python benchmarks/bench_ray_worker.py [--trials 16] [--rounds 3] [--episodes 100]
[--method pid-bandwidth]``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from bench_tune import MARGIN, SEED, Setup, Stop, _plain_trial, add_setup_options, begin, end

from astsmc_eval import tune
from astsmc_eval.ray_cluster import one_thread, ray_session
from astsmc_eval.sweep import TellOrder, TrialRecord, make_study, run_sweep
from astsmc_gym.metrics import ci95


def points(setup: Setup, n: int) -> list[dict[str, Any]]:
    """The first ``n`` points a seed-0 study proposes with no results told: the method's shipped
    starts, then the TPE sampler's random start-up points.
    """
    study, _, _ = make_study(setup.space, SEED, setup.starts[:n], (), TellOrder(1, "batch"))
    dist = setup.space.distributions()
    return [dict(study.ask(dist).params) for _ in range(n)]


def _warm() -> int:
    """Imports the project in the plain process before the round starts; its pid."""
    import astsmc_eval.tune  # noqa: F401

    return os.getpid()


def one_round(setup: Setup, pts: list[dict[str, Any]], tmp: Path) -> dict[str, Any]:
    """The sweep on a one-CPU local Ray and the plain process, at once, over the same points."""
    ctx = multiprocessing.get_context("spawn")
    done: dict[int, tuple[TrialRecord, float]] = {}  # number -> (record, end on the wall clock)

    def on_record(rec: TrialRecord) -> None:
        done[rec.number] = (rec, time.time())

    pool = ProcessPoolExecutor(1, mp_context=ctx, initializer=one_thread)
    try:
        pool.submit(_warm).result()
        with ray_session(None, 1):
            trainable = tune.classical_trainable(setup.method, setup.space, setup.suites, setup.reference, MARGIN, None)

            # queued now, run one after another while the sweep runs
            futures = [pool.submit(_plain_trial, setup.method.name, p, setup.suites, setup.reference) for p in pts]
            t0 = time.time()
            run_sweep(
                trainable,
                setup.space,
                trials=len(pts),
                workers=1,
                seed=SEED,
                out=Path(tempfile.mkdtemp(prefix="sweep-", dir=tmp)),
                starts=pts,
                on_record=on_record,
            )
            t1 = time.time()
            plain = [f.result() for f in futures]
    finally:  # on a stop, the plain process's queued trials are dropped: only its current one finishes
        pool.shutdown(wait=True, cancel_futures=True)
    ray = [done[n] for n in sorted(done)]
    assert [r.params for r, _ in ray] == pts, "the sweep did not run the given points in order"
    for n, ((rec, _), (objective, _, _)) in enumerate(zip(ray, plain, strict=True)):
        assert rec.objective == objective, f"trial {n}: Ray's objective {rec.objective!r} != plain {objective!r}"
    ray_spans = [(end - rec.wall_time_s, end) for rec, end in ray]
    plain_spans = [(s, e) for _, s, e in plain]
    # the other side's busy span: from its first trial's start to its last trial's end
    busy_ray = (ray_spans[0][0], ray_spans[-1][1])
    busy_plain = (plain_spans[0][0], plain_spans[-1][1])
    ratios = []
    for n in range(1, len(pts)):  # trial 0: numba's cache loading in a fresh process
        (rs, re), (ps, pe) = ray_spans[n], plain_spans[n]
        if busy_plain[0] <= rs and re <= busy_plain[1] and busy_ray[0] <= ps and pe <= busy_ray[1]:
            ratios.append((re - rs) / (pe - ps))
    return {
        "ratios": ratios,
        "ray_wall": t1 - t0,
        "plain_wall": plain_spans[-1][1] - plain_spans[0][0],
        "ray_own": sum(e - s for s, e in ray_spans[1:]),
        "plain_own": sum(e - s for s, e in plain_spans[1:]),
    }


def _interval(values: list[float]) -> str:
    """``mean +- 95 % half-width (n)`` of ratios, as a percentage difference from 1."""
    if not values:
        return "none (no trial ran entirely while the other side was busy: more --trials or --episodes)"
    return f"{statistics.fmean(values) - 1:+.1%} +- {ci95(np.asarray(values)):.1%} ({len(values)} trials)"


def main() -> int:
    """Run the rounds and print the per-trial ratios."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_setup_options(p)
    p.add_argument("--trials", type=int, default=16, help="points per round (default 16)")
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args()
    if args.trials < 3 or args.rounds < 1:
        p.error(f"--trials >= 3 (the first is left out) and --rounds >= 1 expected, got {args.trials}, {args.rounds}")
    begin()
    setup = Setup(args.method, args.suites, args.episodes)
    pts = points(setup, args.trials)
    pooled: list[float] = []
    # Ctrl-C or SIGTERM: the plain process, Ray and the temporary folder go
    with Stop("round", args.rounds) as stop, tempfile.TemporaryDirectory(prefix="bench-ray-worker-") as tmp:
        for r in range(args.rounds):
            x = one_round(setup, pts, Path(tmp))
            pooled += x["ratios"]
            stop.done()
            print(
                f"round {r + 1}: a trial's own time in Ray's worker "
                f"against the plain process at the same time {_interval(x['ratios'])}; own time of trials 2-N "
                f"{x['ray_own']:.1f} s in Ray's worker, {x['plain_own']:.1f} s in the plain process; walls "
                f"{x['ray_wall']:.1f} s (sweep) and {x['plain_wall']:.1f} s (plain); "
                f"load {os.getloadavg()[0]:.2f}",
                flush=True,
            )
    if stop.finished:
        print(f"pooled over {stop.finished} round(s): Ray's worker against the plain process {_interval(pooled)}")
    end()
    return stop.status


if __name__ == "__main__":
    sys.exit(main())
