r"""``astsmc-tune``: tune a controller on validation suites with the shared metric, on Ray Tune,
with an equal and stated budget for every method.

Run::

    astsmc-tune METHOD [--space FILE] [--suites S1 S2 ...] [--trials N] [--episodes K]
                [--workers W] [--schedule {batch,window}] [--address ADDRESS] [--seed SEED] [--out DIR]
                [--write-gains FILE] [--no-progress]
    astsmc-tune --resume --out DIR [--trials N] [--address ADDRESS]

(or ``python -m astsmc_train.tune``, which adds the residual agent's training settings as
METHOD ``residual``; ``python -m astsmc_eval.tune`` knows the classical methods only). The
classical METHODs (controllers in :mod:`astsmc_baselines.tuned_gains`, units deg, s, V):

* ``pid``: the gains kp [V/deg], ki [V/(deg s)], kd [V s/deg] of the PID with feed-forward;
* ``pid-bandwidth``: its bandwidths w [rad/s], gains placed on the nominal model;
* ``dob``: the disturbance-observer servo's bandwidths wc, wo [rad/s];
* ``astsmc``: the paper's ASTSMC's n [1/s], mu, eta (in the units of ds/dt) and kappa
  [1/deg^2].

Each is tuned per joint, in a search space read from a YAML data file
(:mod:`astsmc_eval.search_space`), by default the shipped ``astsmc_eval/search_spaces/METHOD.yml``.

Objective
---------
For settings g and suites s = 1..S (by default the validation twins of the test suites,
``astsmc_gym.suites.VALIDATION_TWINS``: randomized, ood, tracking and realistic, 100 episodes
each), RMS_s(g) is the leaderboard's headline on suite s: the mean over its episodes of the
mean over the joints of sqrt(mean_k e_k^2) [deg], e from the true state. With ``--objective
relative`` (the default)

.. math::

    J(g) = \frac{1}{S}\sum_{s=1}^{S} \frac{RMS_s(g)}{RMS_s(\mathrm{ASTSMC})}

so that each suite weighs the same whatever its scale; ``--objective deg`` uses the plain mean
of RMS_s [deg]. A suite with a ``tv_budget`` B_s [V/s] bounds the mean total variation of the
command per second, TV_s(g) = mean over episodes and joints of sum_k |u_{k+1} - u_k| / (K_s
dt_s). Settings with TV_s > m B_s on any suite are **infeasible** (m = ``--budget-margin``,
default 0.9: settings tuned to the edge of a budget on the validation episodes went over it on
the test episodes) and scored

.. math::

    J(g) = 10^6 + \sum_s \max\left(0,\ \frac{TV_s(g)}{m B_s} - 1\right)

which ranks them behind every feasible trial and, among themselves, by how far they exceed
their budgets, giving the sampler a way back. The first trials are hand-made designs (clipped
into the space; ``--no-start`` leaves them out): the controller's shipped gains and, for the
PID, 4x its bandwidths. The best trial is the feasible trial of lowest J (the lowest number on
a tie); when no trial is feasible the study ends with status 2 and one line saying so.

Only validation seeds are accepted (900 000-999 999, ``astsmc_gym.suites.VALIDATION_SEEDS``):
a suite with a test seed (>= 1 000 000) or a training seed is refused with one line.

Engine and budget
-----------------
Trials run on Ray Tune (:mod:`astsmc_eval.sweep`; the ``scale`` extra), on this machine or on
a cluster by ``--address``/``RAY_ADDRESS`` (:mod:`astsmc_eval.ray_cluster`), one CPU each,
``--workers`` W at once (default 2). Optuna's ``TPESampler(seed=SEED)`` proposes through Tune's
``OptunaSearch``, on the ``--schedule``: ``window`` (the default): trial n is proposed once
trial n - W has finished, the sampler having heard trials 0..n-W exactly, so no worker waits
for a batch's slowest trial; ``batch`` (the shipped studies'): batches of W, the sampler
hearing a batch's results when the whole batch is done. Under either, the same command with
the same W gives the same trials. A classical study costs **trials x suites x
episodes evaluations**; methods compared as tuned get the same N (default 64), suites and K.
The counts, the summed trial time (CPU-seconds) and the wall time are printed and saved.

Outputs (in ``--out``, a new or empty folder; every file written atomically)
------------------------------------------------------------------------------
* ``trials.csv``: one row per trial: ``number``, each sampled number (``kp_joint1`` ...),
  ``objective``, ``rms_deg:SUITE`` [deg] and ``tv_u:SUITE`` [V/s] per suite, ``feasible``,
  ``stopped_early``, ``wall_time_s``; rewritten after every trial;
* ``trials.json``: the same records with exact floats, which ``--resume`` reads;
* ``sweep.json``: the sweep's settings (method, space, suites, seed, W, schedule, starts, the
  objective's scale), which ``--resume`` reads (a folder without ``schedule`` ran in batches);
* ``best.json``: ``{"method", the tuned gains (3 numbers each), "objective", "objective_value",
  "rms_deg", "tv_u", "trial", "trials", "suites", "episodes", "evaluations", "seed",
  "workers", "engine", "space", "cpu_time_s", "wall_time_s", "command", ...}``: a gains file
  that ``astsmc-leaderboard --policies tuned:out/tune-dob/best.json`` scores directly;
  ``--write-gains FILE`` writes the same content to FILE;
* ``best_vs_trials.png`` (with matplotlib): the best feasible objective so far against the
  trial number;
* ``command.txt``; ``ray/run-K/``: Ray Tune's own experiment folder.

``--resume`` continues an interrupted sweep from ``trials.json`` and ``sweep.json`` (data only:
Ray's pickled state is never loaded), and ends with the trials an uninterrupted sweep gives;
``--trials N`` with it extends a sweep to N trials. The folder has one writer (``OUT/.lock``).
"""

from __future__ import annotations

import argparse
import csv
import io
import shlex
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib.resources import as_file, files
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field

from astsmc_baselines.classical import PID_BANDWIDTH, PID_GAINS, pid_gains
from astsmc_baselines.dob import DOB_BANDWIDTHS
from astsmc_baselines.smc import ASTSMC, ASTSMC_GAINS
from astsmc_baselines.tuned_gains import tuned_policy
from astsmc_eval.cli import Parser, bounded_int, positive_int
from astsmc_eval.cli import run as cli_run
from astsmc_eval.io import (
    check_out_dir,
    check_writable,
    lock_folder,
    sigterm_raises,
    write_atomic,
    write_json_atomic,
    write_with,
)
from astsmc_eval.ray_cluster import check_address, one_thread, ray_session, require_ray
from astsmc_eval.search_space import Param, SearchSpace, load_space, space_from_data
from astsmc_eval.sweep import (
    DEFAULT_SCHEDULE,
    MAX_TRIALS,
    SCHEDULES,
    Schedule,
    TrialData,
    TrialRecord,
    replayable,
    run_sweep,
)
from astsmc_gym import metrics
from astsmc_gym.datafiles import read_data_file, read_json
from astsmc_gym.evaluation import rollout
from astsmc_gym.schema import StrictModel, check
from astsmc_gym.suites import VALIDATION_SEEDS, VALIDATION_TWINS, Suite, get_suite

__all__ = [
    "INFEASIBLE",
    "METHODS",
    "Method",
    "SweepData",
    "astsmc_reference",
    "best_trial",
    "evaluate",
    "load_suites",
    "main",
    "schedule_text",
    "score",
]

PROG = "astsmc-tune"
INFEASIBLE = 1e6  #: an infeasible trial's objective: INFEASIBLE + the sum of its TV(u) / budget - 1 over suites
MAX_WORKERS = 4096  #: --workers: trials at once (a batch)
MAX_TRIALS_BYTES = 64 << 20  #: trials.json
DEFAULT_TRIALS = 64  #: the equal budget every method gets by default
DEFAULT_BUDGET_MARGIN = 0.9  #: --budget-margin by default (module docstring)
TWINS = [p.stem for p in VALIDATION_TWINS.values()]  #: the default suites: the test suites' validation twins
DEFAULT_WORKERS = 2  #: trials at once by default (the 2-core reference machine)


# ---------------------------------------------------------------------------- methods
@dataclass(frozen=True)
class Method:
    """A tunable method: its parameters, its hand-made starts, and how a trial runs.

    Attributes:
        name: the METHOD of the command line and the ``method`` of the files.
        params: the tuned parameters (:class:`~astsmc_eval.search_space.Param`).
        default: the hand-made designs a study starts from (name -> values each).
        trainable: ``trainable(method, space, suites, reference, margin, args)``: the Tune
            function trainable of a trial (default :func:`classical_trainable`).
        scheduler: ``scheduler(args)``: a Tune trial scheduler, or None to run every trial
            to its end.
        outputs: ``outputs(best_data, out)``: files written beside best.json (e.g. the
            residual's ``best.yml`` for ``astsmc-train --config``); the paths.
        fixed: settings every trial uses, saved in best.json beside the tuned ones.
        unit_cost: what one trial costs, in words, for the budget line.
        options: the method's own command-line options (flag -> ``add_argument`` keywords),
            saved in sweep.json's ``settings``.
    """

    name: str
    params: tuple[Param, ...]
    default: Callable[[], Sequence[Mapping[str, Any]]] = tuple
    trainable: Callable[..., Callable[[dict[str, Any]], None]] | None = None
    scheduler: Callable[[argparse.Namespace], Any] | None = None
    outputs: Callable[[Mapping[str, Any], Path], list[Path]] | None = None
    fixed: Mapping[str, Any] = field(default_factory=dict)
    unit_cost: str = "episodes"
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def defaults(self) -> list[dict[str, Any]]:
        """The hand-made starts, as plain numbers (lists of 3 per joint)."""
        return [{p.name: _plain(d[p.name]) for p in self.params} for d in self.default()]

    def policy(self, values: Mapping[str, Any], suite: Suite) -> Any:
        """The controller of a classical method with tuned ``values`` on ``suite``."""
        return tuned_policy({"method": self.name, **values}, dt=suite.dt, u_max=suite.u_max)


def _plain(v: Any) -> Any:
    try:
        return [float(x) for x in v]
    except TypeError:
        return float(v)


METHODS: dict[str, Method] = {
    "pid": Method(
        name="pid",
        params=(Param("kp", "V/deg"), Param("ki", "V/(deg s)", strict=False), Param("kd", "V s/deg", strict=False)),
        default=lambda: (PID_GAINS, pid_gains(4.0 * PID_BANDWIDTH)),  # the shipped PID, 4x its bandwidths
        fixed={"feedforward": True},
    ),
    "pid-bandwidth": Method(
        name="pid-bandwidth",
        params=(Param("w", "rad/s"),),
        default=lambda: ({"w": PID_BANDWIDTH}, {"w": 4.0 * PID_BANDWIDTH}),
        fixed={"feedforward": True},
    ),
    "dob": Method(
        name="dob",
        params=(Param("wc", "rad/s"), Param("wo", "rad/s")),
        default=lambda: (DOB_BANDWIDTHS,),
    ),
    "astsmc": Method(
        name="astsmc",
        params=(
            Param("n", "1/s"),
            Param("mu", "deg^0.5/s^1.5"),
            Param("eta", "deg/s^3"),
            Param("kappa", "1/deg^2", strict=False),
        ),
        default=lambda: ({k: [float(v)] * 3 if isinstance(v, float) else v for k, v in ASTSMC_GAINS.items()},),
    ),
}


def default_space_path(method: str) -> Any:
    """The shipped search space of ``method`` (package data ``astsmc_eval/search_spaces``)."""
    return files("astsmc_eval") / "search_spaces" / f"{method}.yml"


def method_space(method: Method, path: str | Path | None) -> SearchSpace:
    """The search space of ``method`` from ``path`` (None: the shipped one)."""
    if path is not None:
        return load_space(path, method.name, method.params)
    with as_file(default_space_path(method.name)) as p:
        return load_space(p, method.name, method.params)


# ---------------------------------------------------------------------------- suites
def load_suites(names: Sequence[str], episodes: int | None = None) -> list[Suite]:
    """The suites by name or path, each cut to its first ``episodes`` episodes (at most).

    Raises:
        ValueError: one line for an unknown suite or a bad file, a test seed (>= 1 000 000)
            in a suite, or two suites of the same name.
    """
    suites: list[Suite] = []
    for name in names:
        s = get_suite(name)
        outside = [seed for seed in s.seeds if seed not in VALIDATION_SEEDS]
        if outside:
            raise ValueError(
                f"suite {s.name!r} ({name}): seed {outside[0]} is not a validation seed; tuning and validation "
                f"use only seeds {VALIDATION_SEEDS.start}-{VALIDATION_SEEDS.stop - 1} (never a test or training seed)"
            )
        if any(s.name == t.name for t in suites):
            raise ValueError(f"--suites: two suites are named {s.name!r}; expected distinct suites")
        suites.append(s if episodes is None else s.head(min(episodes, s.episodes)))
    return suites


# ---------------------------------------------------------------------------- objective
def evaluate(policy: Callable[[Suite], Any], suites: Sequence[Suite]) -> dict[str, dict[str, float]]:
    """Run ``policy(suite)`` on every episode of every suite: ``{"rms_deg": {suite: mean RMS
    [deg]}, "tv_u": {suite: mean TV(u) [V/s]}}`` (the leaderboard's metrics, each suite's env
    settings).
    """
    rms, tv = {}, {}
    for s in suites:
        r = rollout(policy(s), s.scenario, s.seeds, **s.env_settings)
        rms[s.name] = float(metrics.rms_score(r.error).mean())
        tv[s.name] = float(metrics.tv_rate(r.u, r.dt).mean())
    return {"rms_deg": rms, "tv_u": tv}


def score(
    result: Mapping[str, Mapping[str, float]],
    suites: Sequence[Suite],
    reference: Mapping[str, float] | None = None,
    margin: float = 1.0,
) -> tuple[float, bool]:
    """The objective J (module docstring) of an :func:`evaluate` result and whether it is
    feasible; with ``reference`` (suite -> RMS [deg]) each suite's RMS is divided by it first;
    feasible means TV(u) <= ``margin`` x the suite's budget.
    """
    excess = sum(
        max(0.0, result["tv_u"][s.name] / (margin * s.tv_budget) - 1.0) for s in suites if s.tv_budget is not None
    )
    if excess > 0:
        return INFEASIBLE + excess, False
    values = [result["rms_deg"][s.name] / (1.0 if reference is None else reference[s.name]) for s in suites]
    return sum(values) / len(values), True


def report(result: Mapping[str, Mapping[str, float]], suites: Sequence[Suite], reference: Any, margin: float) -> dict:
    """What a trial reports to Tune: ``objective``, ``feasible`` and the metrics per suite."""
    value, feasible = score(result, suites, reference, margin)
    out: dict[str, Any] = {"objective": value, "feasible": feasible}
    for s in suites:
        out[f"rms_deg:{s.name}"] = result["rms_deg"][s.name]
        out[f"tv_u:{s.name}"] = result["tv_u"][s.name]
    return out


def astsmc_reference(suites: Sequence[Suite]) -> dict[str, float]:
    """The paper's ASTSMC's mean RMS [deg] on each suite: the scale of ``--objective relative``."""
    return evaluate(lambda s: ASTSMC(dt=s.dt), suites)["rms_deg"]


def _classical_trial(
    config: dict[str, Any], *, method: Method, space: SearchSpace, suites: list[Suite], reference: Any, margin: float
) -> None:
    """One trial of a classical method (runs in a Ray worker): evaluate, report once."""
    from ray import tune

    one_thread()
    values = space.values(config)
    result = evaluate(lambda s: method.policy(values, s), suites)
    tune.report(report(result, suites, reference, margin))


def classical_trainable(
    method: Method, space: SearchSpace, suites: list[Suite], reference: Any, margin: float, args: Any
) -> Callable[[dict[str, Any]], None]:
    """The Tune trainable of a classical method's trials."""
    from ray import tune

    return tune.with_parameters(
        _classical_trial, method=method, space=space, suites=suites, reference=reference, margin=margin
    )


def best_trial(records: Sequence[TrialRecord]) -> TrialRecord | None:
    """The feasible record of lowest objective (lowest number on a tie); None if none is feasible."""
    feasible = [r for r in records if r.feasible]
    return min(feasible, key=lambda r: (r.objective, r.number)) if feasible else None


# ---------------------------------------------------------------------------- sweep settings
class SweepData(StrictModel):
    """``sweep.json``: what a sweep was started with (what ``--resume`` continues)."""

    method: str
    space: dict[str, Any]
    suites: Annotated[list[str], Field(min_length=1, max_length=64)]
    episodes: dict[str, int]
    episodes_per_suite: int | None
    trials: Annotated[int, Field(ge=1, le=MAX_TRIALS)]
    workers: Annotated[int, Field(ge=1, le=MAX_WORKERS)]
    schedule: Schedule = "batch"  # sweeps before the window schedule ran in batches, whatever the default
    seed: Annotated[int, Field(ge=0, lt=2**32)]
    objective: str
    budget_margin: Annotated[float, Field(gt=0, le=1)]
    reference: dict[str, float] | None
    starts: list[dict[str, float | int]]
    settings: dict[str, Any] = Field(default_factory=dict)
    command: str


# ---------------------------------------------------------------------------- outputs
def to_csv(records: Sequence[TrialRecord], space: SearchSpace, suites: Sequence[str]) -> str:
    """trials.csv: one row per trial (floats written exactly, as Python's repr)."""
    extra = sorted({k for r in records for k in r.metrics} - {f"{m}:{s}" for s in suites for m in ("rms_deg", "tv_u")})
    cols = ["number", *space.keys(), "objective"]
    cols += [c for s in suites for c in (f"rms_deg:{s}", f"tv_u:{s}")] + extra
    cols += ["feasible", "stopped_early", "wall_time_s"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in records:
        row: dict[str, Any] = {"number": r.number, **r.params, "objective": r.objective, **r.metrics}
        row.update(feasible=str(r.feasible).lower(), stopped_early=str(r.stopped_early).lower())
        row["wall_time_s"] = r.wall_time_s
        w.writerow({c: row.get(c, "") for c in cols})
    return buf.getvalue()


def plot(records: Sequence[TrialRecord], path: Path, title: str, ylabel: str) -> None:
    """best_vs_trials.png: each feasible trial's objective and the best so far; the
    infeasible trials as marks along the top.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    best, so_far = [], float("nan")
    for r in records:
        if r.feasible and not (r.objective >= so_far):  # NaN so far: the first feasible
            so_far = r.objective
        best.append(so_far)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    ok = [r for r in records if r.feasible]
    ax.plot([r.number for r in ok], [r.objective for r in ok], "o", color="0.6", ms=3, label="trial")
    ax.step([r.number for r in records], best, where="post", color="tab:blue", label="best so far")
    bad = [r.number for r in records if not r.feasible]
    if bad:
        ax.plot(bad, [1.0] * len(bad), "x", color="tab:red", transform=ax.get_xaxis_transform(), clip_on=False)
        ax.plot([], [], "x", color="tab:red", label="over the TV(u) budget")
    ax.set_xlabel("trial")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def read_records(out: Path) -> list[TrialRecord]:
    """The records of ``out/trials.json`` (none if the file is missing).

    Raises:
        ValueError: one line naming the file, when it is not a list of trial records.
    """
    path = out / "trials.json"
    if not path.exists():
        return []
    where = f"trials file {str(path)!r}"
    data = read_json(path, MAX_TRIALS_BYTES, where)
    if not isinstance(data, list):
        raise ValueError(f"{where}: expected a list of trial records, got {type(data).__name__}")
    return [TrialRecord.from_data(check(TrialData, d, f"{where}: record {i}")) for i, d in enumerate(data)]


# ---------------------------------------------------------------------------- command line
def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, 2**32), got {text!r}")
    return value


def _fraction(text: str) -> float:
    """An argparse ``type``: a number in (0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}") from None
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}")
    return value


def _check_new_out(path: str) -> Path:
    out = check_out_dir(path)
    if out.is_dir() and any(out.iterdir()):
        raise ValueError(
            f"--out: {str(out)!r} is not empty; expected a new or empty folder (a study never overwrites; "
            "--resume continues one)"
        )
    return out


def _check_gains_file(path: str) -> Path:
    p = Path(path)
    if p.suffix.lower() != ".json":
        raise ValueError(f"--write-gains: expected a .json file, got {path!r}")
    return check_writable(p, "--write-gains", "a .json file", is_file=True)


#: options a resumed sweep takes from its sweep.json (giving one with --resume is an error)
_SAVED = (
    "method",
    "space",
    "suites",
    "objective",
    "budget_margin",
    "no_start",
    "episodes",
    "seed",
    "workers",
    "schedule",
)


def parser(methods: Mapping[str, Method]) -> Parser:
    """The command line of ``astsmc-tune`` over ``methods``."""
    p = Parser(prog=PROG, description="Tune a controller on validation suites (Ray Tune, Optuna TPE).")
    p.add_argument("method", metavar="METHOD", nargs="?", choices=list(methods), help=f"what to tune: {list(methods)}")
    p.add_argument("--space", help="search-space YAML file (default: the shipped astsmc_eval/search_spaces/METHOD.yml)")
    p.add_argument(
        "--suites",
        "--suite",
        nargs="+",
        help=f"suite names or YAML/JSON paths, validation seeds only (default: the validation twins {TWINS})",
    )
    p.add_argument(
        "--objective",
        choices=("relative", "deg"),
        help="relative (default): the mean over suites of RMS / ASTSMC's RMS; deg: the mean RMS [deg]",
    )
    p.add_argument(
        "--budget-margin",
        type=_fraction,
        help=f"feasible: TV(u) at most this fraction of each suite's budget (default {DEFAULT_BUDGET_MARGIN})",
    )
    p.add_argument("--no-start", action="store_true", default=None, help="do not start from the hand-made designs")
    p.add_argument("--trials", type=bounded_int(1, MAX_TRIALS), help=f"trials (default {DEFAULT_TRIALS})")
    p.add_argument("--episodes", type=positive_int, help="use only the first K episodes of each suite (default: all)")
    p.add_argument(
        "--workers",
        type=bounded_int(1, MAX_WORKERS),
        help=f"trials at once, one CPU each (default {DEFAULT_WORKERS}); the trials depend on it",
    )
    p.add_argument(
        "--schedule",
        choices=SCHEDULES,
        help=f"when the sampler proposes (default {DEFAULT_SCHEDULE}): 'batch' in batches of W, told a batch when "
        "it has all finished; 'window' trial n once trial n-W has finished, told trials 0..n-W; both give the "
        "same trials for the same command",
    )
    p.add_argument(
        "--address",
        help="a running Ray cluster (host:port; default: RAY_ADDRESS, else Ray on this machine). On a cluster, "
        "--out must be on a filesystem every node shares",
    )
    p.add_argument("--seed", type=_seed, help="seed of the TPE sampler (default 0)")
    p.add_argument("--out", help="output folder, new or empty (default: out/tune-METHOD)")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out from its trials.json")
    p.add_argument("--write-gains", metavar="FILE", help="also write best.json's content to this .json file")
    p.add_argument("--no-progress", action="store_true", help="no line per trial")
    for method in methods.values():  # each method's own options
        for option, kwargs in method.options.items():  # default None: _settings tells a given one
            p.add_argument(option, **{**kwargs, "default": None})
    return p


def schedule_text(schedule: Schedule, workers: int) -> str:
    """A schedule of W workers in words, as best.json's ``engine`` names it."""
    if schedule == "batch":
        return f"batches of {workers}"
    return f"a window of {workers}"


def _fmt(values: Any) -> str:
    if isinstance(values, list):
        return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"
    return f"{values:.4g}"


def _dest(flag: str) -> str:
    """The argparse destination of an option ``--some-flag``: ``some_flag``."""
    return flag.lstrip("-").replace("-", "_")


def _method_options(args: argparse.Namespace, method: Method, methods: Mapping[str, Method]) -> dict[str, Any]:
    """``method``'s own options (given, or their defaults); another method's option is an error."""
    for other in methods.values():
        for flag in other.options:
            if other.name != method.name and getattr(args, _dest(flag), None) is not None:
                raise ValueError(f"{flag} is an option of METHOD {other.name}, not of {method.name}")
    return {
        _dest(flag): kw["default"] if getattr(args, _dest(flag)) is None else getattr(args, _dest(flag))
        for flag, kw in method.options.items()
    }


def _settings(args: argparse.Namespace, methods: Mapping[str, Method], command: str) -> tuple[Method, SweepData]:
    """The sweep's settings: from the command line, or (``--resume``) from ``OUT/sweep.json``."""
    if args.resume:
        if not args.out:
            raise ValueError("--resume: expected --out DIR, the folder of the sweep to continue")
        own = [_dest(f) for m in methods.values() for f in m.options]
        given = [k for k in (*_SAVED, *own) if getattr(args, k, None) not in (None, False)]
        if given:
            flags = ", ".join("--" + k.replace("_", "-") if k != "method" else "METHOD" for k in given)
            raise ValueError(f"--resume takes the sweep's settings from its sweep.json; drop {flags}")
        path = Path(args.out) / "sweep.json"
        saved = check(SweepData, read_data_file(path, "sweep"), f"sweep file {str(path)!r}")
        if saved.method not in methods:
            raise ValueError(f"sweep file {str(path)!r}: method {saved.method!r} is not one of {list(methods)}")
        if args.trials is not None:
            saved = saved.model_copy(update={"trials": args.trials})
        return methods[saved.method], saved
    if args.method is None:
        raise ValueError(f"expected METHOD, one of {list(methods)} (or --resume --out DIR)")
    method = methods[args.method]
    space = method_space(method, args.space)
    starts = [] if args.no_start else [space.flat(d) for d in method.defaults()]
    trials = args.trials or DEFAULT_TRIALS
    data = SweepData(
        method=method.name,
        space=space.as_data(),
        suites=list(args.suites or TWINS),
        episodes={},  # the suites' episodes, once _main has loaded them
        episodes_per_suite=args.episodes,
        trials=trials,
        workers=args.workers or DEFAULT_WORKERS,
        schedule=args.schedule or DEFAULT_SCHEDULE,
        seed=0 if args.seed is None else args.seed,
        objective=args.objective or "relative",
        budget_margin=DEFAULT_BUDGET_MARGIN if args.budget_margin is None else args.budget_margin,
        reference=None,
        starts=starts[:trials],
        settings=_method_options(args, method, methods),
        command=command,
    )
    return method, data


def _main(args: argparse.Namespace, argv: Sequence[str] | None, methods: Mapping[str, Method]) -> int:
    given = sys.argv[1:] if argv is None else list(argv)
    command = shlex.join([PROG, *given])
    t_start = time.perf_counter()
    method, sweep = _settings(args, methods, command)  # every input is checked before Ray starts
    space = space_from_data(sweep.space, method.name, method.params, "sweep space")
    suites = load_suites(sweep.suites, sweep.episodes_per_suite)
    episodes = {s.name: s.episodes for s in suites}
    if not args.resume:
        sweep = sweep.model_copy(update={"episodes": episodes})
    elif episodes != sweep.episodes:
        raise ValueError(
            f"--resume: the suites {sweep.suites} changed since the sweep began (episodes {sweep.episodes})"
        )
    out = Path(args.out) if args.resume else _check_new_out(args.out or f"out/tune-{method.name}")
    gains_file = _check_gains_file(args.write_gains) if args.write_gains else None
    address = check_address(args.address)
    require_ray()
    import optuna
    import ray

    out.mkdir(parents=True, exist_ok=True)
    with lock_folder(out, PROG):
        replay = replayable(read_records(out)) if args.resume else []
        if args.resume and sweep.trials < len(replay):
            raise ValueError(f"--trials {sweep.trials}: the sweep has already run {len(replay)} trials")
        if args.episodes is not None and any(s.episodes < args.episodes for s in suites):
            short = {s.name: s.episodes for s in suites if s.episodes < args.episodes}
            print(f"{PROG}: --episodes {args.episodes}: these suites have fewer, all used: {short}", file=sys.stderr)
        if sweep.objective == "relative" and sweep.reference is None:
            sweep = sweep.model_copy(update={"reference": astsmc_reference(suites)})
        write_json_atomic(out / "sweep.json", sweep.model_dump())
        write_atomic(out / "command.txt", command + "\n")
        records: dict[int, TrialRecord] = {r.number: r for r in replay}
        unit = " deg" if sweep.objective == "deg" else " (relative to ASTSMC)"

        def on_record(rec: TrialRecord) -> None:
            records[rec.number] = rec
            done = [records[n] for n in sorted(records)]
            write_json_atomic(out / "trials.json", [r.as_data() for r in done])
            write_atomic(out / "trials.csv", to_csv(done, space, [s.name for s in suites]))
            if not args.no_progress:
                b = best_trial(done)
                best = "none feasible" if b is None else f"best {b.objective:.4f}{unit} (trial {b.number})"
                status = f"{rec.objective:.4f}{unit}" if rec.feasible else "over the TV(u) budget"
                print(f"trial {rec.number} ({len(done)}/{sweep.trials}): {status}, {rec.wall_time_s:.1f} s; {best}")

        if replay:
            print(f"--resume: {len(replay)} trial(s) replayed from trials.json; {sweep.trials - len(replay)} to run")
        with sigterm_raises(), ray_session(address, sweep.workers):
            trainable = (method.trainable or classical_trainable)(
                method, space, suites, sweep.reference, sweep.budget_margin, argparse.Namespace(**sweep.settings)
            )
            done = run_sweep(
                trainable,
                space,
                trials=sweep.trials,
                workers=sweep.workers,
                seed=sweep.seed,
                out=out,
                schedule=sweep.schedule,
                starts=sweep.starts,
                replay=replay,
                on_record=on_record,
                scheduler=method.scheduler(argparse.Namespace(**sweep.settings)) if method.scheduler else None,
            )
        return _finish(method, space, sweep, suites, done, out, gains_file, t_start, optuna, ray)


def _finish(
    method: Method,
    space: SearchSpace,
    sweep: SweepData,
    suites: list[Suite],
    records: list[TrialRecord],
    out: Path,
    gains_file: Path | None,
    t_start: float,
    optuna: Any,
    ray: Any,
) -> int:
    """Write best.json, the plot and the summary of a finished sweep."""
    wall = time.perf_counter() - t_start
    episodes = sweep.episodes
    evaluations = sweep.trials * sum(episodes.values())
    cpu = sum(r.wall_time_s for r in records)
    budget = (
        f"{sweep.trials} trials x {len(suites)} suite(s) x {'/'.join(map(str, episodes.values()))} {method.unit_cost}"
        f" = {evaluations} evaluations, {cpu:.0f} CPU-s in trials, {sweep.workers} at once"
    )
    ylabel = "objective: mean RMS [deg]" if sweep.objective == "deg" else "objective: mean RMS / ASTSMC's RMS"
    try:
        plot(records, out / "best_vs_trials.png", f"{method.name}: {budget}", ylabel)
        png = ",best_vs_trials.png"
    except ImportError:
        png = ""
        print(f"{PROG}: no best_vs_trials.png: matplotlib is missing (pip install 'astsmc-gym[plot]')", file=sys.stderr)
    best = best_trial(records)
    if best is None:
        budgets = {s.name: s.tv_budget for s in suites if s.tv_budget is not None}
        raise ValueError(
            f"no feasible trial in {sweep.trials}: every trial exceeded a TV(u) budget {budgets} [V/s]; "
            f"see {str(out / 'trials.csv')!r} (widen the search space towards lower gains or raise --trials)"
        )
    values = space.values(best.params)
    data: dict[str, Any] = {
        "method": method.name,
        **values,
        **dict(method.fixed),
        "objective": sweep.objective,
        "objective_value": best.objective,
        "astsmc_rms_deg": sweep.reference,
        "rms_deg": {s.name: best.metrics.get(f"rms_deg:{s.name}") for s in suites},
        "tv_u": {s.name: best.metrics.get(f"tv_u:{s.name}") for s in suites},
        "trial": best.number,
        "trials": sweep.trials,
        "feasible_trials": sum(r.feasible for r in records),
        "starts": sweep.starts,
        "budget_margin": sweep.budget_margin,
        "episodes_per_suite": sweep.episodes_per_suite,
        "suites": list(episodes),
        "episodes": episodes,
        "evaluations": evaluations,
        "seed": sweep.seed,
        "workers": sweep.workers,
        "engine": f"ray {ray.__version__} (Tune, OptunaSearch, {schedule_text(sweep.schedule, sweep.workers)}), "
        f"optuna {optuna.__version__} TPESampler(seed={sweep.seed})",
        "settings": sweep.settings,
        "space": space.as_data(),
        "cpu_time_s": cpu,
        "wall_time_s": wall,
        "command": sweep.command,
    }
    write_json_atomic(out / "best.json", data)
    if gains_file is not None:
        write_json_atomic(gains_file, data)
    extra = method.outputs(data, out) if method.outputs else []
    units = {p.name: p.unit for p in method.params}
    print(f"{PROG} {method.name}: {budget}; {wall:.1f} s wall")
    what = "deg (mean RMS over the suites)" if sweep.objective == "deg" else "(mean over the suites of RMS / ASTSMC's)"
    print(f"best: trial {best.number}, objective {best.objective:.4f} {what}")
    for name in space.params:
        print(f"  {name} = {_fmt(values[name])} [{units[name]}]")
    names = ",".join(["trials.csv", "trials.json", "sweep.json", "best.json"] + [p.name for p in extra])
    print(f"wrote {out}/{{{names}{png},command.txt}}" + (f" and {gains_file}" if gains_file else ""))
    return 0


def main(argv: list[str] | None = None, methods: Mapping[str, Method] | None = None) -> int:
    """Command line; returns the exit status (the contract of :mod:`astsmc_eval.cli`)."""
    methods = METHODS if methods is None else methods
    return cli_run(PROG, parser(methods), lambda args: _main(args, argv, methods), argv)


if __name__ == "__main__":
    raise SystemExit(main())
