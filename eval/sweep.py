r"""The engine of ``astsmc-tune``: trials on Ray Tune, proposed by Optuna's TPE sampler through
Tune's search adapter, recorded as data, resumed from that data.

One sweep
---------
:func:`run_sweep` minimises a trial's ``objective`` over a :class:`~astsmc_eval.search_space.SearchSpace`:

* the sampler is ``optuna.samplers.TPESampler(seed=SEED)`` in a study of this module's
  making, handed to ``ray.tune.search.optuna.OptunaSearch``; the first trials are the
  hand-made ``starts`` (enqueued), then TPE (its first 10 trials random);
* :class:`Scheduled` wraps that searcher (as Tune's ``ConcurrencyLimiter`` does) and decides
  when the sampler proposes and what it has heard: trial n is proposed only once the sampler
  has been told the results of trials 0 .. h(n) - 1, in number order, and of no other trial
  (:func:`heard`; W = ``--workers``, the trials at once):

  - ``batch``: h(n) = W floor(n / W): trials run in batches of W, and the sampler hears a
    batch when the whole batch has finished (a worker whose trial ends first waits for the
    batch's last one);
  - ``window``: h(n) = max(0, n - W + 1): trial n is proposed as soon as trial n - W has
    finished, with trials n - W + 1 .. n - 1 still running or unheard; no batch barrier, and the
    sampler is W - 1 trials behind at every proposal.

  The sampler's history at every proposal is therefore fixed by the schedule, W and the seed,
  not by which trial happened to finish first: **the same command with the same W and schedule
  gives the same trials**, on one machine or a cluster (a trial's objective is deterministic;
  a trial stopped early by a scheduler is not, as its rungs depend on the other trials'
  timing). At most W trials run at once under either schedule; W = 1 makes the two the same;
* each trial asks Ray for one CPU (``resources``); a ``scheduler`` (ASHA for training trials)
  may stop a trial early, its last reported objective then being its value (a training trial
  reports ``train:timesteps`` and ``train:budget``, which tell a stopped one);
* Ray's own experiment folder is ``OUT/ray/run-K`` (Tune's logs and state; ``Tuner.restore``
  can read it, but it holds pickles, so this project never does, see below).

Records and resume
------------------
After every trial, the records (:class:`TrialRecord`: number, sampled point, objective,
feasibility, metrics, wall time) are written to ``OUT/trials.json`` (exact floats; what a
resume reads) by the caller's ``on_record``. A resume never unpickles Ray's state (a run
folder is data: nothing in it may execute code). It rebuilds the study instead: a fresh
sampler with the same seed, the same starts enqueued, and the longest run of consecutive
recorded trials from 0 replayed with Optuna's ask-and-tell in the schedule's order (each told
when the schedule lets the sampler hear it, those not yet due held and told later), each
proposal checked against the recorded point (a mismatch, which means another sampler, space,
seed or schedule, is a one-line error). The records after a gap are run again, and give the
same points and values. The sampler then stands exactly where an uninterrupted sweep's stood,
so a resumed sweep ends with the same trials (tested).
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

from pydantic import Field

from astsmc_eval.ray_cluster import require_ray
from astsmc_eval.search_space import SearchSpace
from astsmc_gym.schema import StrictModel

__all__ = [
    "DEFAULT_SCHEDULE",
    "MAX_TRIALS",
    "SCHEDULES",
    "STUDY",
    "Schedule",
    "TellOrder",
    "TrialData",
    "TrialRecord",
    "heard",
    "keep_actors",
    "make_study",
    "replayable",
    "run_sweep",
    "scheduled",
]

MAX_TRIALS = 100_000  #: trials in one sweep
STUDY = "astsmc-tune"  #: the Optuna study's name
METRIC = "objective"  #: what every trial reports and the sampler minimises


class TrialData(StrictModel):
    """One record of ``trials.json`` (what :func:`replayable` reads back)."""

    number: Annotated[int, Field(ge=0, lt=MAX_TRIALS)]
    params: dict[str, float | int]
    objective: float
    feasible: bool
    metrics: dict[str, float]
    wall_time_s: Annotated[float, Field(ge=0)]
    stopped_early: bool = False


@dataclass
class TrialRecord:
    """A finished trial.

    Attributes:
        number: its number in the study (0 = the first start).
        params: the sampled point (names of ``SearchSpace.keys()`` -> number).
        objective: the value the sampler was told (lower is better).
        feasible: within every budget (an infeasible trial's objective ranks it behind every
            feasible one).
        metrics: what the trial measured (``rms_deg:SUITE`` [deg], ``tv_u:SUITE`` [V/s], ...).
        wall_time_s: the trial's own time [s].
        stopped_early: a scheduler stopped it before its full budget.
    """

    number: int
    params: dict[str, Any]
    objective: float
    feasible: bool
    metrics: dict[str, float] = field(default_factory=dict)
    wall_time_s: float = 0.0
    stopped_early: bool = False

    def as_data(self) -> dict[str, Any]:
        """The form written to ``trials.json``."""
        return {
            "number": self.number,
            "params": dict(self.params),
            "objective": self.objective,
            "feasible": self.feasible,
            "metrics": dict(self.metrics),
            "wall_time_s": self.wall_time_s,
            "stopped_early": self.stopped_early,
        }

    @classmethod
    def from_data(cls, data: TrialData) -> TrialRecord:
        """A record read back (already validated by :class:`TrialData`)."""
        return cls(**data.model_dump())


Schedule = Literal["batch", "window"]  #: when the sampler proposes and what it has heard (module docstring)
SCHEDULES: tuple[Schedule, ...] = get_args(Schedule)
#: astsmc-tune's schedule unless --schedule says otherwise: no worker waits for a batch's slowest
#: trial (docs/speed.md); the shipped studies name theirs, ``batch`` (:mod:`astsmc_eval.tune_shipped`)
DEFAULT_SCHEDULE: Schedule = "window"


def heard(number: int, workers: int, schedule: str) -> int:
    """How many trials the sampler has been told, trials 0 .. h - 1, when it proposes trial
    ``number``: ``batch`` h = W floor(n / W), ``window`` h = max(0, n - W + 1).

    Raises:
        ValueError: an unknown schedule.
    """
    if schedule == "batch":
        return workers * (number // workers)
    if schedule == "window":
        return max(0, number - workers + 1)
    raise ValueError(f"schedule {schedule!r}: expected one of {', '.join(SCHEDULES)}")


class TellOrder:
    """The sweep's order of ask and tell (:func:`heard`), shared by the Tune searcher
    (:func:`run_sweep`), the replay of a resume (:func:`make_study`) and any serial reference.

    A finished trial's tell is held (:meth:`finished`) until the schedule lets the sampler
    hear it; :meth:`may_ask` tells what is due, in number order, and says whether the next
    trial may be proposed; :meth:`take` gives it its number.
    """

    def __init__(self, workers: int, schedule: str) -> None:
        heard(0, workers, schedule)  # an unknown schedule is an error here
        self.workers, self.schedule = workers, schedule
        self.asked = 0  #: trials proposed (the next one's number)
        self.told = 0  #: trials the sampler has heard (0 .. told - 1)
        self._held: dict[int, Callable[[], None]] = {}

    def may_ask(self) -> bool:
        """Tell the held trials that are due for the next proposal; whether it may be made now
        (every trial it must hear has finished).
        """
        due = heard(self.asked, self.workers, self.schedule)
        while self.told < due and self.told in self._held:
            self._held.pop(self.told)()
            self.told += 1
        return self.told == due

    def take(self) -> int:
        """The number of the trial just proposed."""
        self.asked += 1
        return self.asked - 1

    def ask(self, study: Any, distributions: dict[str, Any]) -> tuple[int, Any]:
        """The next trial from an Optuna ``study`` whose earlier trials have all finished, with
        what is due told first: ``(number, trial)``.

        Raises:
            RuntimeError: a trial the next one must hear has not finished (a bug, not input).
        """
        if not self.may_ask():
            raise RuntimeError(f"trial {self.asked} is not due: an earlier trial has not finished")
        trial = study.ask(distributions)
        return self.take(), trial

    def finished(self, number: int, tell: Callable[[], None]) -> None:
        """Trial ``number`` finished; ``tell()`` tells the sampler, when it is due."""
        self._held[number] = tell


def replayable(records: Sequence[TrialRecord]) -> list[TrialRecord]:
    """The records a resume replays: the longest run of consecutive numbers from 0 (the rest
    are run again).
    """
    by_number = {r.number: r for r in records}
    run = []
    while len(run) in by_number:
        run.append(by_number[len(run)])
    return run


def make_study(
    space: SearchSpace,
    seed: int,
    starts: Sequence[Mapping[str, Any]],
    replay: Sequence[TrialRecord],
    order: TellOrder,
) -> tuple[Any, Any, Any]:
    """The Optuna study a sweep proposes from, with ``replay`` (consecutive records from 0)
    asked in ``order`` (fresh) and told as it lets: ``(study, sampler, storage)``. The replayed
    trials whose tells are not due yet stay held in ``order``.

    Raises:
        ValueError: when a replayed proposal differs from its record (another seed, space,
            schedule or sampler version made the records).
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=seed)
    storage = optuna.storages.InMemoryStorage()
    study = optuna.create_study(storage=storage, sampler=sampler, study_name=STUDY, direction="minimize")
    for start in starts:
        study.enqueue_trial(dict(start))
    dist = space.distributions()
    for rec in replay:
        number, trial = order.ask(study, dist)  # every earlier record has finished
        if trial.number != rec.number or rec.number != number or trial.params != rec.params:
            raise ValueError(
                f"trials.json: trial {rec.number} was {rec.params}, but this sweep's sampler proposes "
                f"{trial.params} there (the records come from another seed, space, schedule or Optuna version)"
            )
        order.finished(number, lambda trial=trial, value=rec.objective: study.tell(trial, value))
    return study, sampler, storage


def scheduled(searcher: Any, order: TellOrder) -> Any:
    """``searcher`` (a Tune ``Searcher``) wrapped in :class:`Scheduled`, which proposes in
    ``order`` (the class is made here, as Ray is an optional extra).
    """
    from ray.tune.search import ConcurrencyLimiter, Searcher

    class Scheduled(ConcurrencyLimiter):  # type: ignore[misc]
        """A Tune ``ConcurrencyLimiter`` of W that proposes and tells in the sweep's order.

        :meth:`suggest` proposes only when ``order`` lets it (else None, and Tune asks again
        later); each trial's completion reaches the wrapped searcher (which tells Optuna) when
        it is due, in number order. ``numbers`` maps Tune's trial ids to the study's trial
        numbers. It is a limiter, not a bare ``Searcher``: Tune keeps W trials pending only for
        a searcher it finds a ``ConcurrencyLimiter`` in, and one otherwise, which ran the trials
        one after another.
        """

        def __init__(self) -> None:
            super().__init__(searcher, max_concurrent=order.workers)
            self.order = order
            self.numbers: dict[str, int] = {}

        def suggest(self, trial_id: str) -> dict | None:
            if not self.order.may_ask():
                return None
            suggestion = self.searcher.suggest(trial_id)
            if suggestion not in (None, Searcher.FINISHED):
                self.numbers[trial_id] = self.order.take()
            return suggestion  # type: ignore[no-any-return]

        def on_trial_complete(self, trial_id: str, result: dict | None = None, error: bool = False) -> None:
            if trial_id in self.numbers:
                self.order.finished(
                    self.numbers[trial_id],
                    lambda: self.searcher.on_trial_complete(trial_id, result=result, error=error),
                )

        def get_state(self) -> dict:  # what Tune's experiment checkpoint keeps of the wrapper
            return {"numbers": dict(self.numbers), "asked": self.order.asked, "told": self.order.told}

        def set_state(self, state: dict) -> None:
            raise NotImplementedError("a sweep resumes from trials.json, not from Tune's state")

        def restore(self, checkpoint_path: str) -> None:
            raise NotImplementedError("a sweep resumes from trials.json, not from Tune's state")

    return Scheduled()


def run_sweep(
    trainable: Callable[[dict[str, Any]], None],
    space: SearchSpace,
    *,
    trials: int,
    workers: int,
    seed: int,
    out: Path,
    schedule: Schedule = DEFAULT_SCHEDULE,
    starts: Sequence[Mapping[str, Any]] = (),
    replay: Sequence[TrialRecord] = (),
    on_record: Callable[[TrialRecord], None] | None = None,
    scheduler: Any = None,
    resources: Mapping[str, float] | None = None,
) -> list[TrialRecord]:
    """Run a sweep on the Ray already started (:func:`astsmc_eval.ray_cluster.ray_session`).

    Args:
        trainable: a Tune function trainable: ``trainable(config)`` reports, with
            ``ray.tune.report``, dicts holding ``objective`` (float), ``feasible`` (bool) and
            any other floats (its metrics), the last report being its result.
        space: where the points come from.
        trials: the sweep's total number of trials, the replayed ones included.
        workers: trials at once, W (module docstring).
        seed: the TPE sampler's seed.
        out: the sweep's folder; Ray's experiment goes to ``out/ray/run-K``.
        schedule: ``batch`` or ``window`` (:data:`SCHEDULES`, module docstring).
        starts: hand-made points (flat, inside the space), the first trials.
        replay: records of an earlier run of the same sweep, consecutive from 0
            (:func:`replayable`).
        on_record: called with each finished trial's record, in the driver.
        scheduler: a Tune trial scheduler (None: every trial runs to its end).
        resources: what a trial asks Ray for (default one CPU).

    Returns:
        the records, the replayed ones included, by number.

    Raises:
        ValueError: a trial failed (its error's first line), or see :func:`make_study`.
    """
    require_ray()
    os.environ.setdefault("TUNE_DISABLE_SIGINT_HANDLER", "1")  # Ctrl-C interrupts, --resume continues
    # Tune's default loggers, less TensorBoardX's: it imports torch in the driver, 1.6 CPU-s at the
    # sweep's start on the cores the first trials need, which then start 1.5 s later
    # (benchmarks/bench_sweep_start.py, docs/speed.md); the JSON and CSV loggers below still write
    # each trial's result.json and progress.csv in Ray's folder
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    from ray import tune
    from ray.tune.logger import CSVLoggerCallback, JsonLoggerCallback
    from ray.tune.search.optuna import OptunaSearch

    records = {r.number: r for r in replay}
    todo = trials - len(records)
    if todo <= 0:
        return [records[n] for n in sorted(records)]
    order = TellOrder(workers, schedule)
    _, sampler, storage = make_study(space, seed, starts, replay, order)
    search = scheduled(
        OptunaSearch(
            space=space.distributions(), metric=METRIC, mode="min", sampler=sampler, storage=storage, study_name=STUDY
        ),
        order,
    )
    failures: list[str] = []

    class Recorder(tune.Callback):  # type: ignore[misc]
        """Turns each finished Tune trial into a :class:`TrialRecord`, in the driver."""

        def on_trial_complete(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
            result = trial.last_result or {}
            number = search.numbers[trial.trial_id]
            value = float(result.get(METRIC, math.inf))
            rec = TrialRecord(
                number=number,
                params=dict(trial.config),
                objective=value,
                feasible=bool(result.get("feasible", False)),
                metrics={
                    k: float(v)
                    for k, v in result.items()
                    if ":" in k and isinstance(v, int | float) and not isinstance(v, bool)
                },
                wall_time_s=float(result.get("time_total_s", 0.0)),
                stopped_early=_stopped_early(result),
            )
            records[number] = rec
            if on_record is not None:
                on_record(rec)

        def on_trial_error(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
            failures.append(f"trial {dict(trial.config)}: {_first_error_line(trial)}")

    run = len(list((out / "ray").glob("run-*"))) if (out / "ray").is_dir() else 0
    tuner = tune.Tuner(
        tune.with_resources(trainable, dict(resources or {"cpu": 1})),
        tune_config=tune.TuneConfig(search_alg=search, scheduler=scheduler, num_samples=todo, reuse_actors=True),
        run_config=tune.RunConfig(
            storage_path=str((out / "ray").resolve()),
            name=f"run-{run}",
            verbose=0,
            callbacks=[Recorder(), JsonLoggerCallback(), CSVLoggerCallback()],
            failure_config=tune.FailureConfig(fail_fast=True),
        ),
    )
    t0 = time.perf_counter()
    try:
        with keep_actors(workers):
            tuner.fit()
    except Exception as e:  # Tune wraps a trial's exception; fail_fast re-raises it here
        if not failures:
            raise ValueError(f"the sweep failed after {time.perf_counter() - t0:.0f} s: {_first_line(e)}") from None
    if failures:
        raise ValueError(f"{len(failures)} trial(s) failed; the first: {failures[0]}")
    return [records[n] for n in sorted(records)]


@contextlib.contextmanager
def keep_actors(workers: int) -> Iterator[None]:
    """For the block, Tune keeps the actors of up to ``workers`` finished trials for the next
    ones, so a sweep in batches of W starts W worker processes once, not every batch.

    Ray Tune's actor cache (``ray.tune.utils.object_cache._ObjectCache``, Ray 2.x) keeps as many
    finished actors as there are staged trials, plus one. In batches (``ConcurrencyLimiter(batch=
    True)``) no trial is staged until the whole batch has finished, so W - 1 actors were stopped
    and started again, imports and all, every batch: 48 of 137 s of a 16-trial sweep at W = 2
    (``benchmarks/bench_tune.py``, docs/speed.md). The patch lets the cache hold up to W actors
    (each keeps its one CPU, so no trial waits for a CPU a cached actor holds beyond the W of a
    batch) and flushes them only when forced (the end of the sweep) or beyond W; the class's
    methods are restored afterwards. On a Ray whose cache lacks these methods it does nothing.
    The trials' values do not depend on it (tested).
    """
    try:
        from ray.tune.utils import object_cache

        cls = object_cache._ObjectCache
        cache, flush = cls.cache_object, cls.flush_cached_objects
    except (ImportError, AttributeError):
        yield
        return
    if workers <= 1:
        yield
        return

    def cache_object(self: Any, key: Any, obj: Any) -> bool:
        if self._num_cached_objects >= workers:
            return bool(cache(self, key, obj))
        self._cached_objects[key].append(obj)
        self._num_cached_objects += 1
        return True

    def flush_cached_objects(self: Any, force_all: bool = False) -> Any:
        return flush(self, force_all) if force_all or self._num_cached_objects > workers else iter(())

    cls.cache_object, cls.flush_cached_objects = cache_object, flush_cached_objects
    try:
        yield
    finally:
        cls.cache_object, cls.flush_cached_objects = cache, flush


def _stopped_early(result: Mapping[str, Any]) -> bool:
    """Whether a training trial ended before its budget: its last report's ``train:timesteps``
    below its ``train:budget`` (a trial that reports neither ran to its end).
    """
    if "train:budget" not in result:
        return False
    return float(result.get("train:timesteps", 0.0)) < float(result["train:budget"])


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    lines = [ln for ln in text.splitlines() if ln.strip()]
    return lines[-1] if lines else type(e).__name__


def _first_error_line(trial: Any) -> str:
    """The last line of a failed trial's error (the exception, after Ray's traceback)."""
    path = getattr(trial, "error_file", None)
    try:
        text = Path(path).read_text()[-4000:] if path else ""
    except OSError:
        text = ""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    return lines[-1] if lines else "see Ray's error file in the sweep's ray/ folder"
