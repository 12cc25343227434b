r"""``astsmc-tune``: tune a classical controller's gains on validation suites with the shared
metric, in one process, with an equal and stated budget (Optuna's TPE sampler).

Run::

    astsmc-tune METHOD [--space FILE] [--suites S1 S2 ...] [--trials N] [--episodes K]
                [--seed SEED] [--out DIR] [--write-gains FILE] [--no-progress]

(or ``python -m astsmc_eval.tune ...``). ``METHOD`` is ``pid``: the gains of
``astsmc_baselines.classical.PID(kp, ki, kd, feedforward=True, dt=suite.dt, u_max=suite.u_max)``,
per joint (units deg, s, V); or ``dob``: the servo and observer bandwidths w_c, w_o [rad/s] of
``astsmc_baselines.dob.DOBServo(wc, wo, dt=suite.dt, u_max=suite.u_max)``, per joint. The
search space is a YAML data file (read with ``yaml.safe_load``, never executed), by default the
shipped ``astsmc_eval/search_spaces/METHOD.yml``, e.g. ``pid.yml``::

    method: pid
    params:
      kp: {low: [0.05, 0.05, 0.05], high: [50, 50, 50], log: true}   # [V/deg]
      ki: {low: [...], high: [...], log: true}                        # [V/(deg s)]
      kd: {low: [...], high: [...], log: true}                        # [V s/deg]

Every parameter has one (low, high) pair per joint, sampled independently per joint
(``log: true``: on a log scale, which needs low > 0). The file is checked strictly (unknown
keys, wrong lengths, low >= high, non-positive bounds on a log scale, another method) before any
evaluation.

Objective
---------
For gains g and suites s = 1..S (by default the validation twins of the test suites,
``astsmc_gym.suites.VALIDATION_TWINS``: randomized, ood, tracking and realistic, 100 episodes
each), RMS_s(g) is the leaderboard's headline on suite s: the mean over its episodes of the
mean over the joints of sqrt(mean_k e_k^2) [deg], e from the true state
(``metrics.rms_score(r.error).mean()`` of the suite's ``rollout``, its env settings). With
``--objective relative`` (the default)

.. math::

    J(g) = \frac{1}{S}\sum_{s=1}^{S} \frac{RMS_s(g)}{RMS_s(\mathrm{ASTSMC})}

so that each suite weighs the same whatever its scale (the step suites' RMS of 5-9 deg would
otherwise drown the tracking suite's hundredths); ``--objective deg`` uses the plain mean of
RMS_s [deg]. A suite with a ``tv_budget`` B_s [V/s] bounds the mean total variation of the
command per second, TV_s(g) = mean over episodes and joints of sum_k |u_{k+1} - u_k| / (K_s
dt_s) (``metrics.tv_rate(r.u, r.dt).mean()``). Gains with TV_s > m B_s on any suite are
**infeasible** (m = ``--budget-margin``, default 0.9: gains tuned to the edge of a budget on
the validation episodes went over it on the test episodes) and scored

.. math::

    J(g) = 10^6 + \sum_s \max\left(0,\ \frac{TV_s(g)}{m B_s} - 1\right)

which ranks them behind every feasible trial and, among themselves, by how far they exceed
their budgets as fractions of each budget (budgets differ by 25x between suites), giving TPE a
way back towards the feasible gains. The first trials are hand-made designs (clipped into the
space; ``--no-start`` leaves them out): the controller's shipped gains and, for the PID, 4x
its bandwidths, what a user tries in a few minutes. A study therefore never ends worse than
those on its own objective. The best trial is the feasible trial of lowest J (the
lowest trial number on a tie); when no trial is feasible the study ends with status 2 and one
line saying so (trials.csv is still written, best.json not).

Only validation seeds are accepted (900 000-999 999, ``astsmc_gym.suites.VALIDATION_SEEDS``):
a suite with a test seed (>= 1 000 000) or a training seed is refused with one line.

Budget
------
A study costs **trials x suites x episodes evaluations**: N trials, each running every one of
the S suites' E_s episodes once (N * sum_s E_s episodes; each 10 s of simulated time, 10 000
periods at 1 kHz, on the shipped suites; a suite with fewer than K episodes runs all of them,
with a notice). Methods compared as tuned get the same N, suites and K. The count is printed
in the summary and saved in best.json (``evaluations``). The sampler is
``optuna.samplers.TPESampler(seed=SEED)`` (its first 10 trials are random, then TPE): the same
seed gives the same trials, and the objective is deterministic, so the same command gives the
same trials.csv (but for the wall times).

Outputs (in ``--out``, a new or empty folder, each file written atomically)
-------------------------------------------------------------------------------
* ``trials.csv``: one row per trial: ``number``, each parameter per joint (``kp_joint1`` ...),
  ``objective`` (J above), ``rms_deg:SUITE`` [deg] and ``tv_u:SUITE`` [V/s] per suite,
  ``feasible``, ``wall_time_s``; rewritten after every trial.
* ``best.json``: ``{"method": "pid", "kp": [3], "ki": [3], "kd": [3], "feedforward": true,
  (for dob: "wc": [3], "wo": [3]),
  "objective_deg", "trial", "trials", "episodes_per_suite" (K, null for all), "suites" (names),
  "episodes" (per suite), "evaluations", "seed", "sampler", "rms_deg", "tv_u", "space",
  "wall_time_s", "command"}``; ``--write-gains FILE`` writes the same content to FILE.
* ``best_vs_trials.png`` (with matplotlib): the best feasible objective so far against the trial
  number.
* ``command.txt``: the command line.

The shipped tuned gains (``baselines/tuned/pid-tuned.json``) come from::

    astsmc-tune pid --trials 64 --episodes 100 --seed 0 \
        --suites randomized-validation ood-validation tracking-validation realistic-validation \
        --out runs/tune-pid --write-gains baselines/tuned/pid-tuned.json

(the suites: the validation twins of the test suites, ``astsmc_gym.suites.VALIDATION_TWINS``;
64 x 4 x 100 = 25 600 evaluations).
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
from typing import Any

from astsmc_baselines.classical import PID, PID_BANDWIDTH, PID_GAINS, pid_gains
from astsmc_baselines.smc import ASTSMC
from astsmc_eval.cli import Parser, positive_int
from astsmc_eval.cli import run as cli_run
from astsmc_eval.io import check_out_dir, check_writable, write_atomic, write_json_atomic, write_with
from astsmc_gym import metrics
from astsmc_gym.datafiles import read_data_file
from astsmc_gym.evaluation import rollout
from astsmc_gym.params import N_JOINTS
from astsmc_gym.suites import VALIDATION_SEEDS, VALIDATION_TWINS, Suite, get_suite

__all__ = [
    "INFEASIBLE",
    "METHODS",
    "Method",
    "Param",
    "Range",
    "SearchSpace",
    "best_trial",
    "default_space_path",
    "evaluate",
    "load_space",
    "load_suites",
    "main",
    "score",
    "space_from_data",
    "study",
]

PROG = "astsmc-tune"
INFEASIBLE = 1e6  #: an infeasible trial's objective: INFEASIBLE + the sum of its TV(u) / budget - 1 over suites
TUNE_EXTRA_HINT = "pip install 'astsmc-gym[tune]' (optuna)"
_SPACE_KEYS = ("method", "params")
_RANGE_KEYS = ("low", "high", "log")


# ---------------------------------------------------------------------------- methods
@dataclass(frozen=True)
class Param:
    """One tuned gain: its name, unit and whether it must be > 0 (else >= 0)."""

    name: str
    unit: str
    positive: bool


@dataclass(frozen=True)
class Method:
    """A tunable controller: its gains, the settings it is tuned with, and how to build it.

    Attributes:
        name: the METHOD of the command line and the ``method`` of the files.
        params: the tuned gains, each per joint.
        fixed: settings every trial uses (saved in best.json beside the gains).
        build: ``build(gains, suite)``: the policy for ``gains`` (name -> 3 floats) on ``suite``.

    """

    name: str
    params: tuple[Param, ...]
    fixed: Mapping[str, Any]
    build: Callable[[Mapping[str, list[float]], Suite], Any]
    default: Callable[[], Sequence[Mapping[str, Any]]] = tuple

    def defaults(self) -> list[dict[str, list[float]]]:
        """The hand-made designs a study starts from (name -> 3 floats each), its first trials:
        the controller's shipped gains and what a user tries in a few minutes.
        """
        return [{p.name: [float(x) for x in d[p.name]] for p in self.params} for d in self.default()]


def _build_pid(gains: Mapping[str, list[float]], suite: Suite) -> PID:
    return PID(**gains, feedforward=True, dt=suite.dt, u_max=suite.u_max)


def _build_pid_bandwidth(gains: Mapping[str, list[float]], suite: Suite) -> PID:
    return PID.from_bandwidth(gains["w"], feedforward=True, dt=suite.dt, u_max=suite.u_max)


def _build_dob(gains: Mapping[str, list[float]], suite: Suite) -> Any:
    from astsmc_baselines.dob import DOBServo  # imported when used: pid needs nothing of it

    return DOBServo(**gains, dt=suite.dt, u_max=suite.u_max)


METHODS: dict[str, Method] = {
    "pid": Method(
        name="pid",
        params=(Param("kp", "V/deg", True), Param("ki", "V/(deg s)", False), Param("kd", "V s/deg", False)),
        fixed={"feedforward": True},
        build=_build_pid,
        default=lambda: (PID_GAINS, pid_gains(4.0 * PID_BANDWIDTH)),  # the shipped PID, 4x its bandwidths
    ),
    "pid-bandwidth": Method(
        name="pid-bandwidth",
        params=(Param("w", "rad/s", True),),
        fixed={"feedforward": True},
        build=_build_pid_bandwidth,
        default=lambda: ({"w": PID_BANDWIDTH}, {"w": 4.0 * PID_BANDWIDTH}),
    ),
    "dob": Method(
        name="dob",
        params=(Param("wc", "rad/s", True), Param("wo", "rad/s", True)),
        fixed={},
        build=_build_dob,
        default=lambda: (__import__("astsmc_baselines.dob", fromlist=["DOB_BANDWIDTHS"]).DOB_BANDWIDTHS,),
    ),
}


# ---------------------------------------------------------------------------- search space
@dataclass(frozen=True)
class Range:
    """Bounds of one gain, per joint: low < high, sampled on a log scale when ``log``."""

    low: tuple[float, ...]
    high: tuple[float, ...]
    log: bool = False


@dataclass(frozen=True)
class SearchSpace:
    """A method's search space: one :class:`Range` per gain, in the method's order."""

    method: str
    params: dict[str, Range] = field(default_factory=dict)

    def clip(self, name: str, values: Sequence[float]) -> list[float]:
        """``values`` (3, one per joint) of gain ``name`` clipped into the space's range."""
        r = self.params[name]
        return [min(max(float(values[j]), r.low[j]), r.high[j]) for j in range(N_JOINTS)]

    def as_data(self) -> dict[str, Any]:
        """The written form (what the YAML file holds)."""
        return {
            "method": self.method,
            "params": {k: {"low": list(r.low), "high": list(r.high), "log": r.log} for k, r in self.params.items()},
        }


def _check_keys(data: Mapping[str, Any], valid: Sequence[str], unknown_msg: str, missing_msg: str) -> None:
    """Raise ``ValueError(unknown_msg.format(keys))`` for keys not in ``valid``, then
    ``ValueError(missing_msg.format(keys))`` for keys of ``valid`` that ``data`` lacks.
    """
    unknown = sorted(set(map(str, data)) - set(valid))
    if unknown:
        raise ValueError(unknown_msg.format(unknown))
    missing = [k for k in valid if k not in data]
    if missing:
        raise ValueError(missing_msg.format(missing))


def default_space_path(method: str) -> Any:
    """The shipped search space of ``method`` (package data ``astsmc_eval/search_spaces``)."""
    return files("astsmc_eval") / "search_spaces" / f"{method}.yml"


def load_space(path: str | Path | None, method: Method) -> SearchSpace:
    """Read and check a search-space file (``None``: the shipped one of ``method``).

    Raises:
        ValueError: one line naming the file and the bad entry (see :func:`space_from_data`),
            or saying that the file is missing, unreadable or not YAML.

    """
    if path is None:
        with as_file(default_space_path(method.name)) as p:
            data = read_data_file(p, "search-space")
            where = f"search-space file {str(p)!r}"
    else:
        data = read_data_file(path, "search-space")
        where = f"search-space file {str(path)!r}"
    return space_from_data(data, method, where)


def _bounds(value: Any, where: str) -> tuple[float, ...]:
    ok = (
        isinstance(value, list)
        and len(value) == N_JOINTS
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    )
    if not ok:
        raise ValueError(f"{where}: expected {N_JOINTS} numbers (one per joint), got {value!r}")
    out = tuple(float(v) for v in value)
    if not all(abs(v) < float("inf") for v in out):
        raise ValueError(f"{where}: expected finite numbers, got {value!r}")
    return out


def space_from_data(data: Any, method: Method, where: str = "search space") -> SearchSpace:
    """Check the written form of a search space against ``method`` and build it.

    Raises:
        ValueError: one line naming ``where`` and the bad entry: not a mapping, an unknown or
            missing key, another method, bounds that are not 3 finite numbers, low >= high on
            a joint, a bound <= 0 on a log scale, or a bound the gain cannot take (kp > 0,
            ki, kd >= 0).

    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a mapping with keys {list(_SPACE_KEYS)}, got {type(data).__name__}")
    _check_keys(
        data,
        _SPACE_KEYS,
        f"{where}: unknown key(s) {{}}; valid keys are {list(_SPACE_KEYS)}",
        f"{where}: missing key(s) {{}}; a search space needs {list(_SPACE_KEYS)}",
    )
    if data["method"] != method.name:
        raise ValueError(f"{where}: method: the file is for {data['method']!r}, the command tunes {method.name!r}")
    params = data["params"]
    names = [p.name for p in method.params]
    if not isinstance(params, Mapping):
        raise ValueError(f"{where}: params: expected a mapping of {names} to ranges, got {params!r}")
    _check_keys(
        params,
        names,
        f"{where}: params: unknown parameter(s) {{}}; {method.name} has {names}",
        f"{where}: params: missing parameter(s) {{}}; {method.name} needs {names}",
    )
    ranges = {}
    for p in method.params:
        at = f"{where}: params.{p.name}"
        spec = params[p.name]
        if not isinstance(spec, Mapping):
            raise ValueError(f"{at}: expected {{low: [3 numbers], high: [3 numbers], log: true|false}}, got {spec!r}")
        unknown = sorted(set(map(str, spec)) - set(_RANGE_KEYS))
        if unknown:
            raise ValueError(f"{at}: unknown key(s) {unknown}; valid keys are {list(_RANGE_KEYS)}")
        if "low" not in spec or "high" not in spec:
            raise ValueError(f"{at}: expected both low and high (one number per joint), got {dict(spec)!r}")
        log = spec.get("log", False)
        if not isinstance(log, bool):
            raise ValueError(f"{at}.log: expected true or false, got {log!r}")
        low, high = _bounds(spec["low"], f"{at}.low"), _bounds(spec["high"], f"{at}.high")
        if not all(lo < hi for lo, hi in zip(low, high, strict=True)):
            raise ValueError(f"{at}: expected low < high on every joint, got low {list(low)}, high {list(high)}")
        if log and min(low) <= 0:
            raise ValueError(f"{at}.low: a log scale needs bounds > 0, got {list(low)}")
        if min(low) < 0 or (p.positive and min(low) <= 0):
            bound = "> 0" if p.positive else ">= 0"
            raise ValueError(f"{at}.low: {p.name} [{p.unit}] must be {bound}, got {list(low)}")
        ranges[p.name] = Range(low, high, log)
    return SearchSpace(method.name, ranges)


# ---------------------------------------------------------------------------- suites
def load_suites(names: Sequence[str], episodes: int | None = None) -> list[Suite]:
    """The suites by name or path, each cut to its first ``episodes`` episodes (at most).

    Raises:
        ValueError: one line for an unknown suite or a bad file, a test seed (>= 1 000 000)
            in a suite, or two suites of the same name.

    """
    suites = []
    for name in names:
        s = get_suite(name)
        outside = [seed for seed in s.seeds if seed not in VALIDATION_SEEDS]
        if outside:
            raise ValueError(
                f"suite {s.name!r} ({name}): seed {outside[0]} is not a validation seed; tuning uses only seeds "
                f"{VALIDATION_SEEDS.start}-{VALIDATION_SEEDS.stop - 1} (never a test or training seed)"
            )
        if any(s.name == t.name for t in suites):
            raise ValueError(f"--suites: two suites are named {s.name!r}; expected distinct suites")
        suites.append(s if episodes is None else s.head(min(episodes, s.episodes)))
    return suites


# ---------------------------------------------------------------------------- objective
def evaluate(method: Method, gains: Mapping[str, list[float]], suites: Sequence[Suite]) -> dict[str, dict[str, float]]:
    """Run ``gains`` on every episode of every suite: ``{"rms_deg": {suite: mean RMS [deg]},
    "tv_u": {suite: mean TV(u) [V/s]}}`` (the leaderboard's metrics, env settings of each suite).
    """
    rms, tv = {}, {}
    for s in suites:
        r = rollout(method.build(gains, s), s.scenario, s.seeds, **s.env_settings)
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


def astsmc_reference(suites: Sequence[Suite]) -> dict[str, float]:
    """The paper's ASTSMC's mean RMS [deg] on each suite: the scale of ``--objective relative``."""
    out = {}
    for s in suites:
        r = rollout(ASTSMC(dt=s.dt), s.scenario, s.seeds, **s.env_settings)
        out[s.name] = float(metrics.rms_score(r.error).mean())
    return out


def _param_names(space: SearchSpace) -> list[str]:
    return [f"{p}_joint{j + 1}" for p in space.params for j in range(N_JOINTS)]


def study(
    method: Method,
    space: SearchSpace,
    suites: Sequence[Suite],
    trials: int,
    seed: int,
    on_trial: Callable[[list[dict[str, Any]]], None] | None = None,
    reference: Mapping[str, float] | None = None,
    starts: Sequence[Mapping[str, list[float]]] = (),
    margin: float = 1.0,
) -> list[dict[str, Any]]:
    """Run ``trials`` trials of TPE (seed ``seed``) minimising J (relative to ``reference``
    when given); ``starts``, gains inside the space, are the first trials. Returns one record
    per trial:
    ``number``, the sampled gains (``kp_joint1`` ...), ``gains`` (name -> 3 floats),
    ``objective``, ``rms_deg``, ``tv_u``, ``feasible``, ``wall_time_s``. ``on_trial(records)``
    is called after each trial.
    """
    optuna = _require_optuna()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    opt = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed))
    for start in starts:
        opt.enqueue_trial({f"{name}_joint{j + 1}": float(v[j]) for name, v in start.items() for j in range(N_JOINTS)})
    records: list[dict[str, Any]] = []

    def objective(trial: Any) -> float:
        gains = {
            name: [trial.suggest_float(f"{name}_joint{j + 1}", r.low[j], r.high[j], log=r.log) for j in range(N_JOINTS)]
            for name, r in space.params.items()
        }
        t0 = time.perf_counter()
        result = evaluate(method, gains, suites)
        value, feasible = score(result, suites, reference, margin)
        trial.set_user_attr("feasible", feasible)
        trial.set_user_attr("rms_deg", result["rms_deg"])
        trial.set_user_attr("tv_u", result["tv_u"])
        flat = {f"{name}_joint{j + 1}": v[j] for name, v in gains.items() for j in range(N_JOINTS)}
        records.append(
            {
                "number": trial.number,
                **flat,
                "gains": gains,
                "objective": value,
                **result,
                "feasible": feasible,
                "wall_time_s": time.perf_counter() - t0,
            }
        )
        if on_trial is not None:
            on_trial(records)
        return value

    opt.optimize(objective, n_trials=trials, show_progress_bar=False)
    return records


def best_trial(records: Sequence[Mapping[str, Any]]) -> Mapping[str, Any] | None:
    """The feasible record of lowest objective (lowest number on a tie); None if none is feasible."""
    feasible = [r for r in records if r["feasible"]]
    return min(feasible, key=lambda r: (r["objective"], r["number"])) if feasible else None


# ---------------------------------------------------------------------------- outputs
def to_csv(records: Sequence[Mapping[str, Any]], space: SearchSpace, suites: Sequence[Suite]) -> str:
    """trials.csv: one row per trial (floats written exactly, as Python's repr)."""
    cols = ["number", *_param_names(space), "objective"]
    cols += [c for s in suites for c in (f"rms_deg:{s.name}", f"tv_u:{s.name}")]
    cols += ["feasible", "wall_time_s"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in records:
        row = {c: r[c] for c in cols if c in r}
        for s in suites:
            row[f"rms_deg:{s.name}"] = r["rms_deg"][s.name]
            row[f"tv_u:{s.name}"] = r["tv_u"][s.name]
        row["feasible"] = "true" if r["feasible"] else "false"
        w.writerow(row)
    return buf.getvalue()


def plot(records: Sequence[Mapping[str, Any]], path: Path, title: str) -> None:
    """best_vs_trials.png: each feasible trial's objective and the best so far [deg]; the
    infeasible trials as marks along the top.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["number"] for r in records]
    best, so_far = [], float("nan")
    for r in records:
        if r["feasible"] and not (r["objective"] >= so_far):  # NaN so far: the first feasible
            so_far = r["objective"]
        best.append(so_far)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    ok = [r for r in records if r["feasible"]]
    ax.plot([r["number"] for r in ok], [r["objective"] for r in ok], "o", color="0.6", ms=3, label="trial")
    ax.step(n, best, where="post", color="tab:blue", label="best so far")
    bad = [r["number"] for r in records if not r["feasible"]]
    if bad:
        ax.plot(bad, [1.0] * len(bad), "x", color="tab:red", transform=ax.get_xaxis_transform(), clip_on=False)
        ax.plot([], [], "x", color="tab:red", label="over the TV(u) budget")
    ax.set_xlabel("trial")
    ax.set_ylabel("objective: mean RMS [deg]")
    ax.set_title(title, fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


# ---------------------------------------------------------------------------- command line
def _require_optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise ValueError(f"{PROG} needs the tune extra: {TUNE_EXTRA_HINT}") from None
    return optuna


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, 2**32), got {text!r}")
    return value


def _check_new_out(path: str) -> Path:
    out = check_out_dir(path)
    if out.is_dir() and any(out.iterdir()):
        raise ValueError(f"--out: {str(out)!r} is not empty; expected a new or empty folder (a study never overwrites)")
    return out


def _check_gains_file(path: str) -> Path:
    p = Path(path)
    if p.suffix.lower() != ".json":
        raise ValueError(f"--write-gains: expected a .json file, got {path!r}")
    return check_writable(p, "--write-gains", "a .json file", is_file=True)


def _fraction(text: str) -> float:
    """An argparse ``type``: a number in (0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}") from None
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}")
    return value


def parser() -> Parser:
    """The command line of ``astsmc-tune``."""
    p = Parser(
        prog=PROG,
        description="Tune a classical controller's gains on validation suites (Optuna TPE, one process).",
    )
    p.add_argument("method", metavar="METHOD", choices=list(METHODS), help=f"the controller to tune: {list(METHODS)}")
    p.add_argument("--space", help="search-space YAML file (default: the shipped astsmc_eval/search_spaces/METHOD.yml)")
    p.add_argument(
        "--suites",
        "--suite",
        nargs="+",
        default=[p.stem for p in VALIDATION_TWINS.values()],
        help="suite names or YAML/JSON paths, validation seeds only (default: the validation twins of the "
        f"test suites, {[p.stem for p in VALIDATION_TWINS.values()]})",
    )
    p.add_argument(
        "--objective",
        choices=("relative", "deg"),
        default="relative",
        help="relative (default): the mean over suites of RMS / ASTSMC's RMS, so every suite weighs the same; "
        "deg: the mean RMS [deg]",
    )
    p.add_argument(
        "--budget-margin",
        type=_fraction,
        default=0.9,
        help="a trial is feasible when its TV(u) is at most this fraction of each suite's budget (default 0.9: "
        "room for the test episodes' spread)",
    )
    p.add_argument(
        "--no-start",
        action="store_true",
        help="do not start from the hand-made designs (the shipped gains, 4x their bandwidths)",
    )
    p.add_argument("--trials", type=positive_int, default=64, help="number of trials (default: 64)")
    p.add_argument("--episodes", type=positive_int, help="use only the first K episodes of each suite (default: all)")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the TPE sampler (default: 0)")
    p.add_argument("--out", help="output folder, new or empty (default: out/tune-METHOD)")
    p.add_argument("--write-gains", metavar="FILE", help="also write best.json's content to this .json file")
    p.add_argument("--no-progress", action="store_true", help="no line per trial")
    return p


def _fmt(values: Sequence[float]) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"


def _main(args: Any, argv: Sequence[str] | None) -> int:
    given = sys.argv[1:] if argv is None else list(argv)
    command = shlex.join([PROG, *given])
    t_start = time.perf_counter()
    method = METHODS[args.method]
    space = load_space(args.space, method)  # every input is checked before any evaluation
    suites = load_suites(args.suites, args.episodes)
    out = _check_new_out(args.out or f"out/tune-{method.name}")
    gains_file = _check_gains_file(args.write_gains) if args.write_gains else None
    optuna = _require_optuna()
    episodes = {s.name: s.episodes for s in suites}
    evaluations = args.trials * sum(episodes.values())
    simulated = args.trials * sum(s.episodes * s.scenario.duration for s in suites)
    if args.episodes is not None and any(s.episodes < args.episodes for s in suites):
        short = {n: e for n, e in episodes.items() if e < args.episodes}
        print(f"{PROG}: --episodes {args.episodes}: these suites have fewer, all used: {short}", file=sys.stderr)
    write_atomic(out / "command.txt", command + "\n")

    def on_trial(records: list[dict[str, Any]]) -> None:
        write_atomic(out / "trials.csv", to_csv(records, space, suites))
        if not args.no_progress:
            r, b = records[-1], best_trial(records)
            unit = " deg" if args.objective == "deg" else " (relative to ASTSMC)"
            best = "none feasible" if b is None else f"best {b['objective']:.4f}{unit} (trial {b['number']})"
            status = f"{r['objective']:.4f}{unit}" if r["feasible"] else "over the TV(u) budget"
            n = r["number"]
            print(f"trial {n} ({n + 1}/{args.trials}): {status}, {r['wall_time_s']:.1f} s; {best}", flush=True)

    reference = astsmc_reference(suites) if args.objective == "relative" else None
    starts = [] if args.no_start else method.defaults()[: args.trials]
    starts = [  # clipped into the space (e.g. a kd of 0 to a log range's floor)
        {
            k: [min(max(v[j], space.params[k].low[j]), space.params[k].high[j]) for j in range(N_JOINTS)]
            for k, v in s.items()
        }
        for s in starts
    ]
    records = study(method, space, suites, args.trials, args.seed, on_trial, reference, starts, args.budget_margin)
    wall = time.perf_counter() - t_start
    title = f"{method.name}: {args.trials} trials x {len(suites)} suite(s) = {evaluations} evaluations"
    title += "\n" + ", ".join(episodes)
    try:
        plot(records, out / "best_vs_trials.png", title)
        png = ",best_vs_trials.png"
    except ImportError:
        png = ""
        print(f"{PROG}: no best_vs_trials.png: matplotlib is missing (pip install 'astsmc-gym[plot]')", file=sys.stderr)
    budget = (
        f"{args.trials} trials x {len(suites)} suite(s) x {'/'.join(map(str, episodes.values()))} episodes "
        f"= {evaluations} evaluations ({simulated:.0f} s simulated)"
    )
    best = best_trial(records)
    if best is None:
        budgets = {s.name: s.tv_budget for s in suites if s.tv_budget is not None}
        raise ValueError(
            f"no feasible trial in {args.trials}: every trial exceeded a TV(u) budget {budgets} [V/s]; "
            f"see {str(out / 'trials.csv')!r} (widen the search space towards lower gains or raise --trials)"
        )
    data: dict[str, Any] = {
        "method": method.name,
        **{name: list(best["gains"][name]) for name in space.params},
        **dict(method.fixed),
        "objective": args.objective,
        "objective_value": best["objective"],
        "objective_deg": best["objective"] if reference is None else None,
        "astsmc_rms_deg": reference,
        "starts": starts,
        "budget_margin": args.budget_margin,
        "trial": best["number"],
        "trials": args.trials,
        "episodes_per_suite": args.episodes,
        "suites": list(episodes),
        "episodes": episodes,
        "evaluations": evaluations,
        "seed": args.seed,
        "sampler": f"optuna.samplers.TPESampler(seed={args.seed}), optuna {optuna.__version__}",
        "rms_deg": best["rms_deg"],
        "tv_u": best["tv_u"],
        "space": space.as_data(),
        "wall_time_s": wall,
        "command": command,
    }
    write_json_atomic(out / "best.json", data)
    if gains_file is not None:
        write_json_atomic(gains_file, data)
    units = {p.name: p.unit for p in method.params}
    print(f"{PROG} {method.name}: {budget} in {wall:.1f} s")
    what = "deg (mean RMS over the suites)" if reference is None else "(mean over the suites of RMS / ASTSMC's RMS)"
    print(f"best: trial {best['number']}, objective {best['objective']:.4f} {what}")
    for name in space.params:
        print(f"  {name} = {_fmt(best['gains'][name])} [{units[name]}]")
    print(f"wrote {out}/{{trials.csv,best.json{png},command.txt}}" + (f" and {gains_file}" if gains_file else ""))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Command line; returns the exit status (the contract of :mod:`astsmc_eval.cli`)."""
    return cli_run(PROG, parser(), lambda args: _main(args, argv), argv)


if __name__ == "__main__":
    raise SystemExit(main())
