"""Trials per minute of a classical-gain sweep on Ray Tune, and Ray's overhead against the same
trials in one process, measured in the same run (goal: overhead < 10 % at 2 workers).

For W = 1 and W = 2 workers, each round runs ``astsmc-tune``'s engine as the command does
(:func:`astsmc_eval.sweep.run_sweep` on :func:`astsmc_eval.ray_cluster.ray_session`, the
trainable :func:`astsmc_eval.tune.classical_trainable`, ``trials.json`` written after every
trial), and the same trials in this process: a fresh study of the sweep's seed and starts
(:func:`astsmc_eval.sweep.make_study`) asks, evaluates each proposal (``space.values`` ->
:func:`astsmc_eval.tune.evaluate` -> :func:`astsmc_eval.tune.report`) and tells, one trial after
another, in the order of the sweep's ``--schedule`` (:class:`astsmc_eval.sweep.TellOrder`). The
serial reference therefore includes the sampler's ask and tell, as the sweep does; its proposals
and objectives must equal the Ray sweep's bit for bit (asserted).

The machine drifts: the same serial trials can take 10 % longer in one phase of a run than in
another (docs/speed.md), as much as the goal. So the serial reference brackets the sweep: its
first half of the batches runs just before the Ray sweep and its second half just after, and
the bench prints how much the two halves' time per trial differ (the drift it saw).

The same-run ASTSMC reference of ``--objective relative`` is computed once, before the rounds
(it also compiles the kernels in this process; Ray's fresh workers load them from numba's
cache, which counts as Ray's overhead).

Prints, for each W (the min over ``--repeats`` rounds of each time):

* Ray start-up (``ray.init`` on this machine with W CPUs) and shutdown, separately;
* the sweep proper (``run_sweep``, Ray already running) and the serial loop: trials per minute;
* overhead(W) = wall_ray(W) / (wall_serial(W) / W) - 1, ideal linear scaling as the reference,
  for the sweep proper and with start-up included; the scaling wall_ray(1) / wall_ray(2);
* the machine alone (:func:`machine_probe`, at W = 2): the slowdown of W copies of a pure-Python
  loop run at once against one copy alone, no Ray and no project code. On cores that scale
  perfectly it is 0; it is the floor of the goal's figure on this machine, whatever the engine;
* the host's steal time in each phase (``/proc/stat``, Linux guests): the share of the busy CPUs'
  time (1 in one process, W on Ray and in the plain processes) that the host gave to others
  while the serial reference, the Ray sweep and the plain processes ran; a phase with more steal
  than the others ran on a slower machine;
* where the time went: the trials' own time in the workers (Tune's ``time_total_s``) against
  the same trials here and in the plain processes, the driver's CPU time and that of Ray's own
  processes (GCS, raylet, ...); and, of the sweep's time outside its trials, the schedule's own
  wait (:func:`schedule_wait`: workers idle because the sampler must hear earlier trials first,
  the batch barrier under ``batch``) and the wait for the first trial to start (Tune's set-up
  and the first actors' start, imports included: the earliest of the trials' starts as the
  driver sees them, each record's arrival less the trial's own time, from the sweep's call).

PASS/FAIL is against overhead(2) < 10 % for the sweep proper; the exit status is 0 either way
unless ``--check`` is given. The machine is shared: the load average at start and end is printed.
Ctrl-C or SIGTERM stops the run with a line saying in which round, the summary over the rounds
it finished (what :mod:`pool_bench_tune` reads) and exit status 130 (:class:`Stop`).

Paired rounds (``--repeats`` R >= 2): the machine's speed drifts from minute to minute, by as
much as the goal, so a run's min over rounds mixes phases. Each round's overhead is its own
(its Ray sweep against the serial reference that bracketed it, and against the plain processes
that ran just after it), and the bench prints their mean with a 95 % Student t interval over
the rounds. The verdict is then PASS when the whole interval of the 2-worker overhead lies
below the goal, FAIL when it lies above, and UNDECIDED when it straddles it. Short rounds
(``--trials 16``) and ``--workers 2`` (skip W = 1) give more rounds for the same time.

Run: ``python benchmarks/bench_tune.py [--trials 16] [--episodes 100] [--method pid-bandwidth]
[--schedule batch|window] [--repeats 1] [--workers 1 2] [--check]``.
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import multiprocessing
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits

from astsmc_eval import sweep, tune
from astsmc_eval.io import sigterm_raises, write_json_atomic
from astsmc_eval.ray_cluster import one_thread, ray_session
from astsmc_eval.sweep import TellOrder, TrialRecord, heard, make_study, run_sweep
from astsmc_gym.metrics import ci95
from astsmc_gym.suites import VALIDATION_TWINS

GOAL = 0.10  #: overhead of Ray at 2 workers against ideal scaling of one process
SEED = 0
MARGIN = tune.DEFAULT_BUDGET_MARGIN  #: astsmc-tune's default --budget-margin


def begin() -> None:
    """What every bench on Ray does first: one BLAS and OpenMP thread in this process (its
    trials run here or in processes it spawns), and the load average printed (the machine is
    shared).
    """
    threadpool_limits(1)
    os.environ["OMP_NUM_THREADS"] = "1"
    load0 = os.getloadavg()
    print(f"load average at start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} ({os.cpu_count()} cores)")


def end() -> None:
    """The load average at the end of a bench's run (:func:`begin` prints it at the start)."""
    load1 = os.getloadavg()
    print(f"load average at end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")


class Stop:
    """A bench's run of ``total`` units (rounds, blocks) that Ctrl-C or SIGTERM may end early.

    As a context manager it makes SIGTERM raise as Ctrl-C does (:func:`sigterm_raises`, so
    the ``with`` blocks inside it clean up: temporary folders, Ray, child processes). On
    either it prints where the run stopped and carries on after the block, so that the bench
    prints its summary over the units it finished (:meth:`done` counts them: call it before
    printing the unit's line, so that a stop which follows the line counts the unit). ``status``
    is 0 when every unit finished, else 130, the project's exit status for Ctrl-C and kill alike.
    """

    def __init__(self, unit: str, total: int) -> None:
        self.unit, self.total, self.finished = unit, total, 0
        self._signals = contextlib.ExitStack()

    def done(self) -> None:
        """One more unit finished."""
        self.finished += 1

    @property
    def status(self) -> int:
        """The bench's exit status: 0 when every unit finished, else 130."""
        return 0 if self.finished == self.total else 130

    def __enter__(self) -> Stop:
        self._signals.enter_context(sigterm_raises())
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: Any) -> bool:
        self._signals.close()
        if kind is None or not issubclass(kind, KeyboardInterrupt):  # Terminated (SIGTERM) is one
            return False
        print(
            f"stopped (Ctrl-C or SIGTERM) in {self.unit} {self.finished + 1} of {self.total}; "
            f"the summary is over the {self.finished} finished {self.unit}(s)",
            flush=True,
        )
        return True


def add_setup_options(p: argparse.ArgumentParser) -> None:
    """``--method``, ``--suites`` and ``--episodes``: what a :class:`Setup` is built from (the
    benches on Ray share them).
    """
    p.add_argument("--method", default="pid-bandwidth", choices=[m for m in tune.METHODS])
    p.add_argument("--suites", nargs="+", default=[s.stem for s in VALIDATION_TWINS.values()])
    p.add_argument("--episodes", type=int, default=100, help="episodes per suite (default 100)")


class Setup:
    """What every sweep of the run shares: the method, its space and starts, the suites and the
    ASTSMC reference of ``--objective relative``.
    """

    def __init__(self, method: str, suites: list[str], episodes: int) -> None:
        self.method = tune.METHODS[method]
        self.space = tune.method_space(self.method, None)
        self.suites = tune.load_suites(suites, episodes)
        self.starts = [self.space.flat(d) for d in self.method.defaults()]
        self.reference = tune.astsmc_reference(self.suites)


def steal() -> float:
    """CPU time the host has stolen from this virtual machine since boot, summed over its CPUs
    [s] (``/proc/stat``'s ``steal`` column); 0 where the kernel does not report it.
    """
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def _cpu(proc: Any) -> float:
    try:
        t = proc.cpu_times()
        return t.user + t.system
    except Exception:  # gone, or not ours to read
        return 0.0


def _tree() -> dict[int, tuple[str, float]]:
    """The descendants of this process (Ray's own processes and its workers): pid -> (kind, CPU s)."""
    import psutil

    out = {}
    for p in psutil.Process().children(recursive=True):
        try:
            title = " ".join(p.cmdline())[:80]
        except Exception:
            title = ""
        # a worker runs tasks and actors under a "ray::" title (ray::IDLE between them, the actor's class
        # or the task's name while busy); Ray's own processes (raylet, gcs_server, the log monitor, the
        # dashboard and its agent) keep their program's name
        worker = title.startswith("ray::") or "default_worker.py" in title
        kind = "worker" if worker else "ray"
        out[p.pid] = (kind, _cpu(p))
    return out


def ray_sweep(
    setup: Setup, trials: int, workers: int, schedule: str, tmp: Path, points: list[dict[str, Any]] | None = None
) -> dict[str, Any]:
    """Run the sweep on a fresh local Ray with ``workers`` CPUs; its times and records. Its first
    trials are ``points`` (default: the method's hand-made designs, ``setup.starts``).
    """
    out = Path(tempfile.mkdtemp(prefix=f"w{workers}-", dir=tmp))
    records: dict[int, TrialRecord] = {}
    starts: list[float] = []  # each trial's start as the driver sees it: its record's arrival less its own time

    def on_record(rec: TrialRecord) -> None:  # what astsmc-tune does after every trial (its trials.json)
        starts.append(time.perf_counter() - rec.wall_time_s)
        records[rec.number] = rec
        write_json_atomic(out / "trials.json", [records[n].as_data() for n in sorted(records)])

    t0 = time.perf_counter()
    with ray_session(None, workers):  # keeps the caller's SIGTERM handler (main's, or bench_ray_pair's)
        t1 = time.perf_counter()
        before, driver0 = _tree(), time.process_time()
        trainable = tune.classical_trainable(setup.method, setup.space, setup.suites, setup.reference, MARGIN, None)
        run_sweep(
            trainable,
            setup.space,
            trials=trials,
            workers=workers,
            seed=SEED,
            out=out,
            schedule=schedule,
            starts=(setup.starts if points is None else points)[:trials],
            on_record=on_record,
        )
        t2 = time.perf_counter()
        driver, after = time.process_time() - driver0, _tree()
    t3 = time.perf_counter()
    cpu = {"ray": 0.0, "worker": 0.0}
    for pid, (kind, c) in after.items():
        cpu[kind] += c - before.get(pid, (kind, 0.0))[1]
    done = tune.read_records(out)  # the sweep's trials.json, as the serial loop takes them
    return {
        "init": t1 - t0,
        "sweep": t2 - t1,
        "shutdown": t3 - t2,
        "records": done,
        "trial_time": sum(r.wall_time_s for r in done),
        "wait": schedule_wait([r.wall_time_s for r in done], workers, schedule),
        "first_start": min(starts) - t1,
        "driver_cpu": driver,
        "ray_cpu": cpu["ray"],
    }


def schedule_wait(times: list[float], workers: int, schedule: str) -> float:
    """The sweep's wall time spent waiting on its schedule [s]: the wall time of trials of these
    durations on ``workers`` workers with no overhead at all, trial n starting (in number order)
    on the first free worker once trials 0 .. heard(n) - 1 have ended
    (:func:`astsmc_eval.sweep.heard`), minus the ideal sum / W. Under ``batch`` it is the sum
    over the batches of the slowest trial's time minus the batch's mean (the batch barrier).
    """
    ends: list[float] = []
    free = [0.0] * workers
    for n, t in enumerate(times):
        ready = max(ends[: heard(n, workers, schedule)], default=0.0)
        start = max(ready, heapq.heappop(free))
        ends.append(start + t)
        heapq.heappush(free, start + t)
    return max(ends, default=0.0) - sum(times) / workers


class Serial:
    """The sweep's trials in this process, one after another through the same sampler in the
    schedule's order, in parts (:meth:`run`), so that they can bracket the Ray sweep;
    :meth:`check` asserts the same points and the same objectives as the sweep's, bit for bit.
    """

    def __init__(self, setup: Setup, trials: int, workers: int, schedule: str) -> None:
        self.setup = setup
        self.order = TellOrder(workers, schedule)
        self.study, _, _ = make_study(setup.space, SEED, setup.starts[:trials], (), self.order)
        self.done: list[tuple[dict[str, Any], float]] = []  # (params, objective) of each trial
        self.walls: list[float] = []  # wall time of each part [s]
        self.trial_time = 0.0  # the trials' own time [s]

    def run(self, trials: int) -> None:
        """The next ``trials`` trials."""
        t0 = time.perf_counter()
        dist = self.setup.space.distributions()
        for _ in range(trials):
            number, trial = self.order.ask(self.study, dist)
            t = time.perf_counter()
            v = self.setup.space.values(trial.params)
            result = tune.evaluate(lambda s, v=v: self.setup.method.policy(v, s), self.setup.suites)
            value = tune.report(result, self.setup.suites, self.setup.reference, MARGIN)["objective"]
            self.trial_time += time.perf_counter() - t
            self.order.finished(number, lambda trial=trial, value=value: self.study.tell(trial, value))
            self.done.append((trial.params, value))
        self.walls.append(time.perf_counter() - t0)

    def check(self, records: list[TrialRecord]) -> None:
        """The Ray sweep's trials are these, bit for bit."""
        assert len(records) == len(self.done), f"Ray ran {len(records)} trials, the serial loop {len(self.done)}"
        for rec, (params, value) in zip(records, self.done, strict=True):
            assert rec.params == params, f"trial {rec.number}: serial {params} != Ray {rec.params}"
            assert rec.objective == value, f"trial {rec.number}: serial objective {value!r} != Ray's {rec.objective!r}"


def _plain_trial(method: str, params: dict[str, Any], suites: list[Any], reference: Any) -> tuple[float, float, float]:
    """One trial in a plain worker process: its objective, and its start and end on the wall
    clock [s since the epoch] (``time.time``, which the processes of one machine share). Its own
    time, end - start, counts what Tune's ``time_total_s`` counts in Ray's workers: the
    evaluation and the report.
    """
    start = time.time()
    m = tune.METHODS[method]
    values = tune.method_space(m, None).values(params)
    result = tune.evaluate(lambda s: m.policy(values, s), suites)
    objective = tune.report(result, suites, reference, MARGIN)["objective"]
    return objective, start, time.time()


KERNEL_N = 20_000_000  #: iterations of the machine probe's pure-Python loop (about 1-2 s here)


def _kernel(n: int = KERNEL_N) -> float:
    """A pure-Python integer loop, no memory traffic and no library: its wall time [s]."""
    t, x = time.perf_counter(), 0
    for i in range(n):
        x += i * i
    return time.perf_counter() - t


def machine_probe(workers: int, pairs: int = 3) -> float:
    """The machine's own cost of running ``workers`` busy processes at once, with no engine and
    no project code: the slowdown of a pure-Python loop (:func:`_kernel`) when ``workers`` copies
    run together against one copy alone, mean over ``pairs`` alternations, as a fraction
    (0 on cores that scale perfectly). Processes are started (and warmed) before timing.

    This is the floor of the goal's figure: overhead(W) against the one-process time divided
    by W cannot be lower on this machine than what this kernel shows, whatever the engine.
    """
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        list(pool.map(_kernel, [1000] * workers))  # start and warm every process
        ratios = []
        for _ in range(pairs):
            alone = pool.submit(_kernel).result()
            together = max(f.result() for f in [pool.submit(_kernel) for _ in range(workers)])
            ratios.append(together / alone - 1)
    return statistics.fmean(ratios)


def plain(setup: Setup, records: list[TrialRecord], workers: int, schedule: str) -> tuple[float, float]:
    """Wall time of the same trials in ``workers`` spawned processes without Ray, each trial n
    submitted (in number order) once trials 0 .. heard(n) - 1 have ended, as the sweep's schedule
    starts them (the machine's own scaling; process start-up and imports included), and the
    trials' own time in those processes [s]; asserts the objectives.
    """
    t0, own = time.perf_counter(), 0.0
    ctx = multiprocessing.get_context("spawn")
    running: dict[Future[tuple[float, float, float]], TrialRecord] = {}
    ended: set[int] = set()

    def collect(futures: set[Future[tuple[float, float, float]]]) -> None:
        nonlocal own
        for f in futures:
            objective, start, end = f.result()
            r = running.pop(f)
            assert objective == r.objective, f"trial {r.number}: plain objective != Ray's"
            own += end - start
            ended.add(r.number)

    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=one_thread) as pool:
        for rec in records:
            while len(running) == workers or not ended.issuperset(range(heard(rec.number, workers, schedule))):
                collect(wait(running, return_when=FIRST_COMPLETED).done)
            running[pool.submit(_plain_trial, setup.method.name, rec.params, setup.suites, setup.reference)] = rec
        collect(set(running))
    return time.perf_counter() - t0, own


@contextlib.contextmanager
def tune_cache_only(off: bool) -> Iterator[None]:
    """With ``off``, the sweep runs without :func:`astsmc_eval.sweep.keep_actors` (Tune's own
    actor cache, which restarts W - 1 workers every batch): ``--tune-cache`` measures that.
    """
    if not off:
        yield
        return
    saved = sweep.keep_actors
    sweep.keep_actors = lambda workers: contextlib.nullcontext()  # type: ignore[assignment]
    try:
        yield
    finally:
        sweep.keep_actors = saved


def main() -> int:
    """Run the rounds and print the speeds, the overheads and the breakdown."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_setup_options(p)
    p.add_argument("--trials", type=int, default=16)
    p.add_argument(
        "--schedule",
        choices=sweep.SCHEDULES,
        default=sweep.DEFAULT_SCHEDULE,
        help=f"the sweep's schedule (default {sweep.DEFAULT_SCHEDULE}, astsmc-tune's)",
    )
    p.add_argument("--repeats", type=int, default=1, help="rounds; each time is the min over them, and >= 2 pairs them")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2], choices=[1, 2], help="W to run (default 1 2)")
    p.add_argument("--check", action="store_true", help="exit 1 unless the 2-worker overhead passes the goal")
    p.add_argument(
        "--tune-cache",
        action="store_true",
        help="run the sweeps on Tune's own actor cache, without astsmc_eval.sweep.keep_actors (for comparison)",
    )
    args = p.parse_args()
    if args.trials < 1 or args.repeats < 1 or args.episodes < 1:
        p.error(f"--trials, --repeats and --episodes >= 1 expected, got {args.trials}, {args.repeats}, {args.episodes}")
    begin()
    t = time.perf_counter()
    setup = Setup(args.method, args.suites, args.episodes)
    episodes = sum(s.episodes for s in setup.suites)
    print(
        f"{args.method}: {args.trials} trials x {len(setup.suites)} suites ({episodes} episodes a trial), "
        f"schedule {args.schedule}; "
        f"ASTSMC reference {time.perf_counter() - t:.1f} s"
    )
    runs: dict[int, list[dict[str, Any]]] = {w: [] for w in sorted(set(args.workers))}
    # Ctrl-C or SIGTERM: the temporary folder goes, Ray shuts down, the finished rounds are summarised
    with Stop("round", args.repeats) as stop, tempfile.TemporaryDirectory(prefix="bench-tune-") as tmp:
        for r in range(args.repeats):
            for w in runs:
                ref = Serial(setup, args.trials, w, args.schedule)
                first = args.trials // (2 * w) * w  # the first half of the batches, before the sweep
                s0 = steal()
                ref.run(first)
                s1 = steal()
                with tune_cache_only(args.tune_cache):
                    ray = ray_sweep(setup, args.trials, w, args.schedule, Path(tmp))
                s2 = steal()
                ref.run(args.trials - first)
                s3 = steal()
                records = ray.pop("records")
                ref.check(records)
                ray["plain"], ray["plain_trial_time"] = (
                    plain(setup, records, w, args.schedule) if w > 1 else (sum(ref.walls), ref.trial_time)
                )
                # stolen share of the busy CPUs' time: 1 busy CPU in one process, w on Ray and in the plain ones
                ray["steal_serial"] = (s1 - s0 + s3 - s2) / sum(ref.walls)
                ray["steal_ray"] = (s2 - s1) / ((ray["init"] + ray["sweep"] + ray["shutdown"]) * w)
                ray["steal_plain"] = (steal() - s3) / (ray["plain"] * w) if w > 1 else ray["steal_serial"]
                ray["machine"] = machine_probe(w) if w > 1 else 0.0
                drift = (ref.walls[1] / (args.trials - first)) / (ref.walls[0] / first) - 1 if first else 0.0
                runs[w].append({**ray, "serial": sum(ref.walls), "serial_trial_time": ref.trial_time, "drift": drift})
                if w == max(runs):
                    stop.done()  # before the round's last line: a stop that follows the line counts the round
                x = runs[w][-1]
                print(
                    f"  round {r + 1}, W={w}: ray.init {x['init']:.1f} s, sweep {x['sweep']:.1f} s, "
                    f"shutdown {x['shutdown']:.1f} s; same trials in one process {x['serial']:.1f} s "
                    f"({ref.walls[0]:.1f} s before the sweep, {ref.walls[1]:.1f} s after: {drift:+.1%} per trial)"
                    + (
                        f", in {w} plain processes {x['plain']:.1f} s; the trials' own time {x['trial_time']:.1f} s "
                        f"in Ray's workers, {x['plain_trial_time']:.1f} s in the plain processes; the sweep "
                        f"outside its trials {x['sweep'] - x['trial_time'] / w:.1f} s, of which the schedule's wait "
                        f"{x['wait']:.1f} s and the first trial's start {x['first_start']:.1f} s into the sweep; "
                        "the machine alone "
                        "(pure-Python loop, "
                        f"{w} at once against one) {x['machine']:+.1%}"
                        if w > 1
                        else ""
                    )
                    + f" (objectives equal); the host's steal {x['steal_serial']:.1%} of the CPU time in one "
                    f"process, {x['steal_ray']:.1%} on Ray"
                    + (f", {x['steal_plain']:.1%} in the plain processes" if w > 1 else "")
                    + f"; load {os.getloadavg()[0]:.2f}",
                    flush=True,
                )
    runs = {w: rs[: stop.finished] for w, rs in runs.items()}  # a stopped round's first W is dropped
    if not stop.finished:
        end()
        return stop.status
    best = {
        w: {k: min(x[k] for x in rs) for k in rs[0] if k not in ("drift", "machine") and not k.startswith("steal")}
        for w, rs in runs.items()
    }
    n = args.trials
    print(f"min over {stop.finished} round(s) of each time:")
    for w, b in best.items():
        over = b["sweep"] / (b["serial"] / w) - 1
        over_init = (b["init"] + b["sweep"]) / (b["serial"] / w) - 1
        print(
            f"W={w}: Ray {n / b['sweep'] * 60:.1f} trials/min (sweep {b['sweep']:.1f} s; ray.init {b['init']:.1f} s, "
            f"shutdown {b['shutdown']:.1f} s); one process {n / b['serial'] * 60:.1f} trials/min "
            f"({b['serial']:.1f} s); overhead {over:+.1%} ({over_init:+.1%} with ray.init)"
        )
        print(
            f"     trials' own time: {b['trial_time']:.1f} s in Ray's workers vs {b['serial_trial_time']:.1f} s "
            f"here ({b['trial_time'] / b['serial_trial_time'] - 1:+.1%}); outside the trials "
            f"{b['sweep'] - b['trial_time'] / w:.1f} s of the sweep's wall (the schedule's wait {b['wait']:.1f} s); "
            f"CPU: driver {b['driver_cpu']:.1f} s, "
            f"Ray's processes {b['ray_cpu']:.1f} s"
        )
        if w > 1:
            print(
                f"     the same trials in {w} plain processes (no Ray): {b['plain']:.1f} s, "
                f"{b['serial'] / b['plain']:.2f}x one process (the machine's own scaling now); "
                f"Ray against them {b['sweep'] / b['plain'] - 1:+.1%}; the trials' own time there "
                f"{b['plain_trial_time']:.1f} s (Ray's workers against them "
                f"{b['trial_time'] / b['plain_trial_time'] - 1:+.1%}); the machine alone "
                f"{statistics.fmean(x['machine'] for x in runs[w]):+.1%} (mean over rounds)"
            )
    if 1 in best and 2 in best:
        b1, b2 = best[1], best[2]
        print(
            f"scaling 1 -> 2 workers: wall_ray(1) / wall_ray(2) = {b1['sweep'] / b2['sweep']:.2f} "
            f"(ideal 2.00; with ray.init {(b1['sweep'] + b1['init']) / (b2['sweep'] + b2['init']):.2f})"
        )
    if stop.finished > 1:
        outcome = paired_summary(runs)
    else:
        w = max(runs)
        over = best[w]["sweep"] / (best[w]["serial"] / w) - 1
        outcome = "PASS" if over < GOAL else "FAIL"
        print(f"{outcome}: overhead at {w} worker(s) {over:+.1%} (goal < {GOAL:.0%} at 2, the sweep proper)")
    end()
    return stop.status or (1 if args.check and outcome != "PASS" else 0)


def verdict(mean: float, half: float) -> str:
    """The verdict on an overhead of ``mean`` +- ``half`` (a 95 % interval, fractions) against
    :data:`GOAL`: PASS when the whole interval lies below it, FAIL above it, else UNDECIDED.
    """
    return "PASS" if mean + half < GOAL else "FAIL" if mean - half > GOAL else "UNDECIDED"


def paired_summary(runs: dict[int, list[dict[str, Any]]]) -> str:
    """Print each round's own overheads and their mean with a 95 % interval over the rounds;
    returns the verdict on the 2-worker overhead (PASS, FAIL or UNDECIDED; module docstring).
    """
    result, line = "UNDECIDED", ""
    print("paired rounds: each round's own overhead, mean +- 95 % interval over the rounds (median)")
    for w, rs in runs.items():
        kinds = {"against one process / W": [x["sweep"] / (x["serial"] / w) - 1 for x in rs]}
        if w > 1:
            kinds["against W plain processes"] = [x["sweep"] / x["plain"] - 1 for x in rs]
            kinds["(the machine's scaling: one process / W plain)"] = [x["serial"] / x["plain"] for x in rs]
            kinds["the trials' own time, Ray's workers against W plain processes"] = [
                x["trial_time"] / x["plain_trial_time"] - 1 for x in rs
            ]
            kinds["the machine alone: W pure-Python loops at once against one"] = [x["machine"] for x in rs]
            kinds["the sweep's time outside its trials, share of one process / W"] = [
                (x["sweep"] - x["trial_time"] / w) / (x["serial"] / w) for x in rs
            ]
            kinds["of it, the schedule's wait (idle workers), share of one process / W"] = [
                x["wait"] / (x["serial"] / w) for x in rs
            ]
            kinds["of it, the wait for the first trial to start (Tune's set-up, the actors' start), share"] = [
                x["first_start"] / (x["serial"] / w) for x in rs
            ]
        for phase in ("serial", "ray", "plain") if w > 1 else ("serial", "ray"):
            kinds[f"the host's steal, share of the busy CPUs' time ({phase})"] = [x[f"steal_{phase}"] for x in rs]
        for name, values in kinds.items():
            mean, half, med = statistics.fmean(values), ci95(values), statistics.median(values)
            if name.startswith("("):  # a ratio, not an overhead
                summary, cells = f"{mean:.2f}x +- {half:.2f}", " ".join(f"{v:.2f}x" for v in values)
            else:
                summary, cells = f"{mean:+.1%} +- {half:.1%} ({med:+.1%})", " ".join(f"{v:+.1%}" for v in values)
            print(f"W={w} {name}: {summary}; rounds: {cells}")
            if w == 2 and name.startswith("against one"):
                result = verdict(mean, half)
                line = (
                    f"overhead at 2 workers {mean:+.1%} +- {half:.1%} over {len(values)} rounds (goal < {GOAL:.0%}, "
                    "the sweep proper; PASS needs the whole interval below it, FAIL above it)"
                )
    if line:
        print(f"{result}: {line}")
    if 2 in runs:
        probe = [x["machine"] for x in runs[2]]
        low = statistics.fmean(probe) - ci95(probe)
        if low > GOAL:
            print(
                f"the machine alone is over the goal (its interval's low end {low:+.1%}): no engine can pass "
                "against the one-process time halved on this machine now"
            )
    return result


if __name__ == "__main__":
    sys.exit(main())
