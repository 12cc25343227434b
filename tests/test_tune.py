"""astsmc-tune: search spaces as data, the objective and its budget, the sweep on Ray Tune
(outputs, determinism, resume from data), validation seeds only, and the shipped tuned gains.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from astsmc_baselines.classical import PID, PID_GAINS, pid_gains
from astsmc_baselines.dob import DOB_BANDWIDTHS
from astsmc_baselines.smc import ASTSMC, ASTSMC_GAINS
from astsmc_baselines.tuned_gains import TUNED_ROWS, shipped_gains, shipped_gains_file, tuned_policy
from astsmc_eval import sweep, tune, tune_shipped
from astsmc_eval.search_space import Choices, Param, space_from_data
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.suites import VALIDATION_TWINS, get_suite

ROOT = Path(__file__).resolve().parents[1]
SMALL = [
    "--trials",
    "4",
    "--episodes",
    "2",
    "--no-progress",
    "--objective",
    "deg",
    "--no-start",
    "--budget-margin",
    "1",
]


def suite_file(
    tmp_path: Path, name: str = "tiny-validation", start: int = 900_000, budget: float | str | None = None
) -> Path:
    text = f"name: {name}\nscenario: randomized\noverrides: {{duration: 1.0}}\nseeds: {{start: {start}, count: 4}}\n"
    if budget is not None:
        text += f"tv_budget: {{max: {budget}, reason: a test budget}}\n"  # a float's str reads back exactly
    path = tmp_path / f"{name}-{start}-{budget}.yaml"
    path.write_text(text)
    return path


def tune_main(capsys, *argv) -> tuple[int, str, list[str]]:
    status = tune.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return status, cap.out, cap.err.strip().splitlines()


def read_trials(out: Path) -> list[dict[str, str]]:
    with open(out / "trials.csv", newline="") as f:
        return list(csv.DictReader(f))


def no_wall(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in records]


@pytest.fixture
def no_ray(monkeypatch):
    """Fail the test if Ray would start or a rollout run (for checks that must come first)."""

    def refuse(*a, **k):
        pytest.fail("Ray started or a rollout ran before the input was checked")

    monkeypatch.setattr(tune, "ray_session", refuse)
    monkeypatch.setattr(tune, "rollout", refuse)


@pytest.fixture(scope="module")
def ray_local():
    """One local Ray (2 CPUs) for the module's sweeps; astsmc-tune uses it as it finds it."""
    ray = pytest.importorskip("ray")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    yield ray
    if started:
        ray.shutdown()


# ---------------------------------------------------------------------------- search spaces
PID_OK = "  ki: {low: [1, 1, 1], high: [2, 2, 2]}\n  kd: {low: [0, 0, 0], high: [1, 1, 1]}\n"
BAD_SPACES = {
    "unknown top-level key": ("method: pid\nparams: {kp: {low: 1, high: 2}}\nsampler: tpe\n", "['sampler']"),
    "unknown range key": (
        "method: pid\nparams:\n  kp: {low: [1, 1, 1], high: [2, 2, 2], step: 0.1}\n" + PID_OK,
        "params.kp",
    ),
    "unknown parameter": (
        "method: pid\nparams:\n  kp: {low: [1, 1, 1], high: [2, 2, 2]}\n" + PID_OK + "  kff: {low: 0, high: 1}\n",
        "unknown parameter(s) ['kff']",
    ),
    "missing parameter": (
        "method: pid\nparams:\n  kp: {low: [1, 1, 1], high: [2, 2, 2]}\n  ki: {low: [1, 1, 1], high: [2, 2, 2]}\n",
        "missing parameter(s) ['kd']",
    ),
    "low >= high": (
        "method: pid\nparams:\n  kp: {low: [1, 3, 1], high: [2, 3, 2]}\n" + PID_OK,
        "params.kp: expected low < high on every joint",
    ),
    "wrong length": (
        "method: pid\nparams:\n  kp: {low: [1, 1], high: [2, 2, 2]}\n" + PID_OK,
        "params.kp.low: kp is tuned per joint: expected 3 numbers, got [1.0, 1.0]",
    ),
    "one number for a per-joint gain": (
        "method: pid\nparams:\n  kp: {low: 1, high: 2}\n" + PID_OK,
        "kp is tuned per joint: expected 3 numbers",
    ),
    "log from zero": (
        "method: pid\nparams:\n  kp: {low: [1, 1, 1], high: [2, 2, 2]}\n  ki: {low: [1, 1, 1], high: [2, 2, 2]}\n"
        "  kd: {low: [0, 0, 0], high: [1, 1, 1], log: true}\n",
        "params.kd.low: a log scale needs bounds > 0",
    ),
    "kp from zero": (
        "method: pid\nparams:\n  kp: {low: [0, 0, 0], high: [2, 2, 2]}\n" + PID_OK,
        "params.kp: kp [V/deg] takes > 0, got the bound 0.0",
    ),
    "a string for a bound": (
        "method: pid\nparams:\n  kp: {low: ['1', 1, 1], high: [2, 2, 2]}\n" + PID_OK,
        "params.kp",
    ),
    "NaN bound": ("method: pid\nparams:\n  kp: {low: [.nan, 1, 1], high: [2, 2, 2]}\n" + PID_OK, "params.kp"),
    "choices of one": ("method: pid\nparams:\n  kp: {choices: [1]}\n" + PID_OK, "params.kp"),
    "method mismatch": (
        "method: smc\nparams: {kp: {low: 1, high: 2}}\n",
        "the file is for 'smc', the command tunes 'pid'",
    ),
    "not a mapping": ("- pid\n", "search-space file"),
    "not YAML": ("method: [pid\nparams: {\n", "is not valid YAML"),
    "python tag": ('!!python/object/apply:os.system ["touch {marker}"]\n', "search-space file"),
    "alias bomb": ("a: &a [1, 1]\nb: &b [*a, *a]\nmethod: pid\nparams: *b\n", "alias"),
}


@pytest.mark.parametrize("case", list(BAD_SPACES))
def test_a_bad_search_space_is_one_line_before_ray_starts(case, tmp_path, capsys, no_ray):
    text, expected = BAD_SPACES[case]
    marker = tmp_path / "executed"
    space, out = tmp_path / "space.yml", tmp_path / "study"
    space.write_text(text.replace("{marker}", str(marker)))
    status, _, err = tune_main(capsys, "pid", "--space", space, "--suites", suite_file(tmp_path), *SMALL, "--out", out)
    assert status == 2 and len(err) == 1, err
    assert err[0].startswith("astsmc-tune: error: ") and str(space) in err[0] and expected in err[0], err
    assert not out.exists() and not marker.exists()


def test_integer_ranges_and_choices_become_their_optuna_distributions():
    optuna = pytest.importorskip("optuna")
    params = (Param("lr", "1", per_joint=False), Param("k", "periods", per_joint=False, integer=True))
    data = {"method": "m", "params": {"lr": {"low": 1e-4, "high": 1e-2, "log": True}, "k": {"choices": [1, 2, 5]}}}
    space = space_from_data(data, "m", params)
    dist = space.distributions()
    assert dist["lr"] == optuna.distributions.FloatDistribution(1e-4, 1e-2, log=True)
    assert dist["k"] == optuna.distributions.CategoricalDistribution([1, 2, 5])
    assert isinstance(space.params["k"], Choices) and space.values({"lr": 0.001, "k": 2}) == {"lr": 0.001, "k": 2}
    bad = {"method": "m", "params": {"lr": {"low": 1e-4, "high": 1e-2}, "k": {"low": 1, "high": 9}}}
    with pytest.raises(ValueError, match="k takes whole numbers: expected integer: true"):
        space_from_data(bad, "m", params)
    bad["params"]["k"] = {"low": 1.5, "high": 9, "integer": True}
    with pytest.raises(ValueError, match="an integer range needs whole-number bounds"):
        space_from_data(bad, "m", params)
    bad["params"]["k"] = {"choices": [1, 2.5]}
    with pytest.raises(ValueError, match=r"k \[periods\] takes whole numbers > 0, got 2.5"):
        space_from_data(bad, "m", params)


@pytest.mark.parametrize("method", list(tune.METHODS))
def test_every_shipped_space_holds_the_methods_hand_made_designs_with_room(method):
    m = tune.METHODS[method]
    space = tune.method_space(m, None)
    for design in m.defaults():
        for p in m.params:
            r = space.params[p.name]
            value = np.asarray(design[p.name], dtype=float)
            low = np.where(value == 0, 0, np.asarray(r.low))  # kd = 0 (no D term) sits at the log floor
            assert np.all(value >= low) and np.all(value <= np.asarray(r.high)), (p.name, value, r)
    first = m.defaults()[0]
    for p in m.params:  # the shipped design at least 3x inside each bound (the search has room)
        r, v = space.params[p.name], np.asarray(first[p.name], dtype=float)
        nz = v > 0
        assert np.all(v[nz] >= 3 * np.asarray(r.low)[nz]) and np.all(3 * v <= np.asarray(r.high)), p.name


def test_the_hand_made_starts_are_the_shipped_controllers():
    assert tune.METHODS["pid"].defaults()[0] == {k: v.tolist() for k, v in PID_GAINS.items()}
    assert tune.METHODS["pid-bandwidth"].defaults()[1] == {"w": [40.0, 32.0, 220.0]}  # 4x the shipped bandwidths
    assert tune.METHODS["dob"].defaults() == [{k: list(map(float, v)) for k, v in DOB_BANDWIDTHS.items()}]
    (astsmc,) = tune.METHODS["astsmc"].defaults()
    assert astsmc == {"n": [2.0] * 3, "mu": [25.0, 150.0, 350.0], "eta": [25.0, 100.0, 100.0], "kappa": [2.0] * 3}
    assert ASTSMC_GAINS["kappa"] == 2.0  # Table 1, degree units


# ---------------------------------------------------------------------------- objective
def test_score_ranks_any_excess_behind_any_rms():
    suites = [get_suite("randomized-validation")]
    budget = suites[0].tv_budget
    assert budget is not None
    assert tune.score({"rms_deg": {suites[0].name: 1e5}, "tv_u": {suites[0].name: budget}}, suites) == (1e5, True)
    within = {"rms_deg": {suites[0].name: 1.0}, "tv_u": {suites[0].name: 0.8 * budget}}
    assert tune.score(within, suites, margin=0.9) == (1.0, True)
    assert tune.score(within, suites, margin=0.5) == (tune.INFEASIBLE + 0.8 / 0.5 - 1.0, False)
    worse = tune.score({"rms_deg": {suites[0].name: 0.0}, "tv_u": {suites[0].name: budget + 1e-9}}, suites)
    assert worse[1] is False and worse[0] > 1e5


@pytest.mark.parametrize(("start", "which"), [(1_000_000, "test"), (5, "training")])
def test_tuning_on_test_or_training_seeds_is_refused_before_anything_is_written(start, which, tmp_path, capsys, no_ray):
    out = tmp_path / "study"
    status, _, err = tune_main(capsys, "pid", "--suites", suite_file(tmp_path, start=start), *SMALL, "--out", out)
    assert status == 2 and len(err) == 1 and f"{start} is not a validation seed" in err[0], err
    status, _, err = tune_main(capsys, "pid", "--suites", "randomized-test", *SMALL, "--out", out)
    assert status == 2 and "1000000 is not a validation seed" in err[0]
    assert not out.exists()


def test_bad_options_an_address_and_a_used_folder_are_one_line_before_ray_starts(tmp_path, capsys, no_ray):
    suite = suite_file(tmp_path)
    used = tmp_path / "used"
    used.mkdir()
    (used / "trials.csv").write_text("x\n")
    cases = [
        (["--out", used], "is not empty"),
        (["--out", tmp_path / "a", "--write-gains", tmp_path / "g.txt"], "expected a .json file"),
        (["--out", tmp_path / "b", "--trials", "0"], "expected a positive number"),
        (["--out", tmp_path / "c", "--seed", "-1"], "expected an integer in [0, 2**32)"),
        (["--out", tmp_path / "d", "--workers", "0"], "expected a positive number"),
        (["--out", tmp_path / "e", "--address", "not an address"], "--address: expected host:port"),
    ]
    for extra, expected in cases:
        status, _, err = tune_main(capsys, "pid", "--suites", suite, "--no-progress", *extra)
        assert status == 2 and len(err) == 1 and expected in err[0], (extra, err)
    status, _, err = tune_main(capsys, "lqr", "--suites", suite)
    assert status == 2 and len(err) == 1 and "invalid choice: 'lqr'" in err[0]
    status, _, err = tune_main(capsys, "--suites", suite)
    assert status == 2 and "expected METHOD" in err[0]
    assert (used / "trials.csv").read_text() == "x\n" and not any((tmp_path / x).exists() for x in "abcde")


def test_an_address_where_no_cluster_answers_is_one_line(tmp_path, capsys, monkeypatch):
    pytest.importorskip("ray")
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:1")  # nothing listens on port 1
    t0 = time.perf_counter()
    status, _, err = tune_main(capsys, "pid", "--suites", suite_file(tmp_path), *SMALL, "--out", tmp_path / "o")
    assert status == 2 and len(err) == 1 and "no Ray cluster answers at '127.0.0.1:1'" in err[0], err
    assert time.perf_counter() - t0 < 60  # ray.init alone retries for minutes


def test_the_module_runs_with_help_and_gives_one_line_for_an_unknown_option(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "astsmc_eval.tune", "--help"], capture_output=True, text=True, cwd=tmp_path
    )
    assert res.returncode == 0 and "astsmc-tune" in res.stdout and "--resume" in res.stdout
    res = subprocess.run(
        [sys.executable, "-m", "astsmc_eval.tune", "pid", "--no-such-option"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "--no-such-option" in res.stderr


# ---------------------------------------------------------------------------- resume from data
def test_replayable_keeps_the_consecutive_trials_from_0():
    recs = [sweep.TrialRecord(n, {"x": float(n)}, float(n), True) for n in (0, 1, 2, 3, 4, 6, 7)]
    assert [r.number for r in sweep.replayable(recs)] == [0, 1, 2, 3, 4]
    assert [r.number for r in sweep.replayable(list(reversed(recs)))] == [0, 1, 2, 3, 4]
    assert sweep.replayable(recs[1:]) == []


# ---------------------------------------------------------------------------- schedules
def test_the_schedules_hear_whole_batches_or_all_but_the_last_w_minus_1_trials():
    assert [sweep.heard(n, 2, "batch") for n in range(6)] == [0, 0, 2, 2, 4, 4]
    assert [sweep.heard(n, 2, "window") for n in range(6)] == [0, 0, 1, 2, 3, 4]
    assert [sweep.heard(n, 3, "window") for n in range(5)] == [0, 0, 0, 1, 2]
    one = [sweep.heard(n, 1, "batch") for n in range(5)]
    assert one == [sweep.heard(n, 1, "window") for n in range(5)] == list(range(5))
    with pytest.raises(ValueError, match="schedule 'fifo': expected one of batch, window"):
        sweep.TellOrder(2, "fifo")


@pytest.mark.parametrize("schedule", sweep.SCHEDULES)
def test_the_order_tells_in_number_order_whatever_order_the_trials_finish_in(schedule):
    """W workers, trials finishing in a random order: every proposal n comes after the tells of
    trials 0 .. heard(n) - 1 exactly, and at most W trials run at once.
    """
    rng = np.random.default_rng(1)
    workers, trials = 3, 60
    order = sweep.TellOrder(workers, schedule)
    told: list[int] = []
    running: list[int] = []
    finished_out_of_order = 0
    while running or order.asked < trials:
        while order.asked < trials and order.may_ask():
            assert told == list(range(sweep.heard(order.asked, workers, schedule)))
            running.append(order.take())
        assert 0 < len(running) <= workers
        n = running.pop(int(rng.integers(len(running))))
        finished_out_of_order += any(m < n for m in running)
        order.finished(n, lambda n=n: told.append(n))
    assert order.asked == trials and finished_out_of_order > 10
    assert told == list(range(len(told))) and len(told) == sweep.heard(trials - 1, workers, schedule)


def _serial_points(space, trials: int, workers: int, schedule: str) -> list[dict]:
    """The sweep's points in this process: one trial after another, told as the schedule lets."""
    order = sweep.TellOrder(workers, schedule)
    study, _, _ = sweep.make_study(space, 0, [], [], order)
    points = []
    for _ in range(trials):
        number, trial = order.ask(study, space.distributions())
        order.finished(number, lambda trial=trial: study.tell(trial, trial.params["x"]))
        points.append(trial.params)
    return points


@pytest.mark.parametrize("schedule", sweep.SCHEDULES)
def test_a_sweep_gives_its_schedules_trials_and_resumes_to_them_from_any_record(schedule, tmp_path, ray_local):
    """On Ray, 2 at once, trials ending in either order: the points are the serial loop's for the
    schedule, bit for bit, past TPE's 10 random trials; a resume from the first 7 records (not a
    whole batch) gives the same trials. The two schedules' points differ once TPE proposes.
    """

    space = space_from_data(
        {"method": "m", "params": {"x": {"low": 0.1, "high": 1.0}}}, "m", (Param("x", "1", per_joint=False),)
    )
    trials = 14
    serial = _serial_points(space, trials, 2, schedule)
    first_x = serial[0]["x"]

    def sleepy_trial(config):  # local: Ray ships it by value (the tests are no importable package)
        from ray import tune as ray_tune

        # trial 0 sleeps 4 s longer, so trial 1 (and, in a window, more) ends before it however
        # slowly the two workers start; the rest end in the order their x gives
        time.sleep(0.2 + 0.8 * config["x"] + (4.0 if config["x"] == first_x else 0.0))
        ray_tune.report({"objective": float(config["x"]), "feasible": True, "worker:end": time.time()})

    records = sweep.run_sweep(sleepy_trial, space, trials=trials, workers=2, seed=0, out=tmp_path, schedule=schedule)
    assert [r.number for r in records] == list(range(trials))
    assert [r.params for r in records] == serial
    other = "batch" if schedule == "window" else "window"
    assert [r.params for r in records][11:] != _serial_points(space, trials, 2, other)[11:]
    ends = [r.metrics["worker:end"] for r in records]
    assert any(ends[n + 1] < ends[n] for n in range(trials - 1)), (
        "precondition: some trial ended before its elder",
        ends,
        [r.params for r in records],
    )
    again = sweep.run_sweep(
        sleepy_trial,
        space,
        trials=trials,
        workers=2,
        seed=0,
        out=tmp_path / "resumed",
        schedule=schedule,
        replay=records[:7],
    )
    assert [(r.number, r.params, r.objective) for r in again] == [(r.number, r.params, r.objective) for r in records]


def test_a_replay_that_the_sampler_does_not_propose_is_refused():
    pytest.importorskip("optuna")
    m = tune.METHODS["pid-bandwidth"]
    space = tune.method_space(m, None)
    study, _, _ = sweep.make_study(space, 0, [], [], sweep.TellOrder(1, "batch"))
    first = study.ask(space.distributions()).params  # what seed 0 proposes first
    good = [sweep.TrialRecord(0, first, 1.0, True)]
    order = sweep.TellOrder(1, "batch")
    study, _, _ = sweep.make_study(space, 0, [], good, order)
    assert order.may_ask()  # the replayed trial is told before the next proposal
    assert [t.params for t in study.trials] == [first] and study.trials[0].value == 1.0
    edited = [sweep.TrialRecord(0, {**first, "w_joint1": first["w_joint1"] * 1.001}, 1.0, True)]
    with pytest.raises(ValueError, match=r"trials.json: trial 0 was .* but this sweep's sampler proposes"):
        sweep.make_study(space, 0, [], edited, sweep.TellOrder(1, "batch"))
    with pytest.raises(ValueError, match="sampler proposes"):
        sweep.make_study(space, 1, [], good, sweep.TellOrder(1, "batch"))  # another seed


def test_resume_refusals_are_one_line(tmp_path, capsys, no_ray):
    status, _, err = tune_main(capsys, "--resume")
    assert status == 2 and "--resume: expected --out DIR" in err[0]
    status, _, err = tune_main(capsys, "--resume", "--out", tmp_path / "none")
    assert status == 2 and "sweep file" in err[0] and "missing" in err[0]
    status, _, err = tune_main(capsys, "--resume", "--out", tmp_path, "--seed", "3", "pid")
    assert status == 2 and "takes the sweep's settings from its sweep.json; drop METHOD, --seed" in err[0], err
    (tmp_path / "sweep.json").write_text('{"method": "pid", "__class__": "os.system"}')
    status, _, err = tune_main(capsys, "--resume", "--out", tmp_path)
    assert status == 2 and len(err) == 1 and "sweep file" in err[0], err


# ---------------------------------------------------------------------------- sweeps on Ray
def test_a_small_sweep_writes_its_outputs_and_its_best_reproduces_in_this_process(tmp_path, capsys, ray_local):
    suite_path, out, gains = suite_file(tmp_path), tmp_path / "study", tmp_path / "tuned" / "dob.json"
    status, printed, err = tune_main(
        capsys, "dob", "--suites", suite_path, *SMALL, "--out", out, "--write-gains", gains
    )
    assert status == 0, err
    names = {
        "trials.csv",
        "trials.json",
        "sweep.json",
        "best.json",
        "best_vs_trials.png",
        "command.txt",
        "ray",
        ".lock",
    }
    assert {p.name for p in out.iterdir()} == names
    # Ray's folder keeps each trial's JSON and CSV results but no TensorBoardX event files, whose
    # logger imports torch in the driver at the sweep's start (eval/sweep.py, docs/speed.md)
    ray_files = [p.name for p in (out / "ray").rglob("*") if p.is_file()]
    assert ray_files.count("result.json") == ray_files.count("progress.csv") == 4, sorted(ray_files)
    assert not [f for f in ray_files if f.startswith("events.out.tfevents")], sorted(ray_files)
    rows, records = read_trials(out), json.loads((out / "trials.json").read_text())
    assert [int(r["number"]) for r in rows] == [r["number"] for r in records] == [0, 1, 2, 3]
    best = json.loads((out / "best.json").read_text())
    assert json.loads(gains.read_text()) == best and best["method"] == "dob" and best["workers"] == 2
    assert best["trials"] == 4 and best["evaluations"] == 4 * 2 and "ray" in best["engine"]
    # the best trial, run again here (not on Ray), gives the recorded objective bit for bit
    suite = get_suite(str(suite_path)).head(2)
    r = rollout(tuned_policy(best), suite.scenario, suite.seeds, **suite.env_settings)
    rms = float(metrics.rms_score(r.error).mean())
    assert rms == best["rms_deg"]["tiny-validation"] == best["objective_value"]
    assert best["tv_u"]["tiny-validation"] == float(metrics.tv_rate(r.u, r.dt).mean())
    lowest = min(records, key=lambda d: (d["objective"], d["number"]))
    assert best["trial"] == lowest["number"] and best["wc"] == [lowest["params"][f"wc_joint{j}"] for j in (1, 2, 3)]
    assert "best: trial" in printed and "wc = [" in printed and "[rad/s]" in printed


def test_the_same_command_gives_the_same_trials_and_starts_from_the_shipped_design(tmp_path, capsys, ray_local):
    suite = suite_file(tmp_path)
    argv = ["pid-bandwidth", "--suites", suite, "--trials", "4", "--episodes", "2", "--no-progress", "--seed", "3"]
    for name in ("a", "b"):
        status, _, err = tune_main(capsys, *argv, "--out", tmp_path / name)
        assert status == 0, err
    a, b = (json.loads((tmp_path / n / "trials.json").read_text()) for n in "ab")
    assert no_wall(a) == no_wall(b)
    assert [a[0]["params"][f"w_joint{j}"] for j in (1, 2, 3)] == [10.0, 8.0, 55.0]  # trial 0: the shipped PID
    assert [a[1]["params"][f"w_joint{j}"] for j in (1, 2, 3)] == [40.0, 32.0, 220.0]  # trial 1: 4x its bandwidths
    ref = json.loads((tmp_path / "a" / "sweep.json").read_text())["reference"]["tiny-validation"]
    s = get_suite(str(suite)).head(2)
    ast = rollout(ASTSMC(dt=s.dt), s.scenario, s.seeds, **s.env_settings)
    assert ref == float(metrics.rms_score(ast.error).mean())
    for rec in a:  # relative objective: RMS / ASTSMC's RMS
        assert not rec["feasible"] or rec["objective"] == rec["metrics"]["rms_deg:tiny-validation"] / ref


def test_trials_over_the_tv_budget_rank_behind_every_feasible_one(tmp_path, capsys, ray_local):
    free, out = tmp_path / "free", tmp_path / "budget"
    status, _, err = tune_main(capsys, "pid", "--suites", suite_file(tmp_path), *SMALL, "--out", free, "--seed", "1")
    assert status == 0, err
    rows = read_trials(free)
    tv = [float(r["tv_u:tiny-validation"]) for r in rows]
    best_rms = int(np.argmin([float(r["objective"]) for r in rows]))
    below = [t for t in tv if t < tv[best_rms]]
    assert below, "precondition: the lowest-RMS trial is not the smoothest one"
    budget = (max(below) + tv[best_rms]) / 2  # the lowest-RMS trial is over it, another one within
    # the first trials are TPE's random ones: the same seed samples the same gains, only the budget differs
    status, _, err = tune_main(
        capsys, "pid", "--suites", suite_file(tmp_path, budget=budget), *SMALL, "--out", out, "--seed", "1"
    )
    assert status == 0, err
    ranked = read_trials(out)
    assert [r["kp_joint1"] for r in ranked] == [r["kp_joint1"] for r in rows]
    feasible = [r for r in ranked if r["feasible"] == "true"]
    infeasible = [r for r in ranked if r["feasible"] == "false"]
    assert feasible and infeasible and ranked[best_rms] in infeasible
    assert max(float(r["objective"]) for r in feasible) < min(float(r["objective"]) for r in infeasible)
    for r in infeasible:
        assert float(r["objective"]) == tune.INFEASIBLE + (float(r["tv_u:tiny-validation"]) / budget - 1.0)
    best = json.loads((out / "best.json").read_text())
    assert best["trial"] == int(min(feasible, key=lambda r: float(r["objective"]))["number"]) != best_rms
    assert best["tv_u"]["tiny-validation"] <= budget


def test_a_sweep_in_batches_starts_its_workers_once(tmp_path, ray_local):
    """With keep_actors, the W worker processes of the first batch run every later batch too
    (Tune alone may stop and restart W - 1 of them each batch: benchmarks/bench_tune.py);
    the trials are those of the same sweep run again.
    """

    def _pid_trial(config):  # local: Ray ships it by value (the tests are no importable package)
        from ray import tune as ray_tune

        time.sleep(0.5 + 2.0 * config["x"])  # the two of a batch run side by side and end apart
        ray_tune.report({"objective": float(config["x"]), "feasible": True, "worker:pid": float(os.getpid())})

    space = space_from_data(
        {"method": "m", "params": {"x": {"low": 0.1, "high": 1.0}}}, "m", (Param("x", "1", per_joint=False),)
    )
    records = sweep.run_sweep(_pid_trial, space, trials=6, workers=2, seed=0, out=tmp_path, schedule="batch")
    pids = {r.metrics["worker:pid"] for r in records}
    assert len(pids) == 2, pids
    assert [r.number for r in records] == list(range(6))
    again = sweep.run_sweep(_pid_trial, space, trials=6, workers=2, seed=0, out=tmp_path / "again", schedule="batch")
    assert [r.params for r in again] == [r.params for r in records]


def test_no_feasible_trial_is_one_line_and_status_2_with_the_trials_kept(tmp_path, capsys, ray_local):
    out = tmp_path / "study"
    status, _, err = tune_main(capsys, "pid", "--suites", suite_file(tmp_path, budget="0.000001"), *SMALL, "--out", out)
    assert status == 2 and len(err) == 1 and "no feasible trial in 4" in err[0]
    rows = read_trials(out)
    assert len(rows) == 4 and all(r["feasible"] == "false" and float(r["objective"]) > tune.INFEASIBLE for r in rows)
    assert not (out / "best.json").exists()


@pytest.mark.parametrize("schedule", sweep.SCHEDULES)
def test_resume_replays_the_records_and_extends_the_sweep_to_the_same_trials(schedule, tmp_path, capsys, ray_local):
    """A sweep of 3 resumed to 6 (for batch, from a sweep.json written before the schedule was
    saved, which means batch) ends with the trials of one run to 6, under its schedule.
    """
    suite = suite_file(tmp_path)
    argv = ["pid-bandwidth", "--suites", suite, "--episodes", "2", "--no-progress", "--seed", "5"]
    argv += ["--schedule", schedule]
    status, _, err = tune_main(capsys, *argv, "--trials", "6", "--out", tmp_path / "whole")
    assert status == 0, err
    status, _, err = tune_main(capsys, *argv, "--trials", "3", "--out", tmp_path / "part")
    assert status == 0, err
    saved = json.loads((tmp_path / "part" / "sweep.json").read_text())
    assert saved["schedule"] == schedule and saved["workers"] == 2
    best = json.loads((tmp_path / "part" / "best.json").read_text())
    assert ("batches of 2" if schedule == "batch" else "a window of 2") in best["engine"]
    if schedule == "batch":
        del saved["schedule"]
        (tmp_path / "part" / "sweep.json").write_text(json.dumps(saved))
    records = json.loads((tmp_path / "part" / "trials.json").read_text())
    (tmp_path / "part" / "trials.json").write_text(json.dumps([*records, {**records[0], "number": 4}]))  # a stray
    status, _, err = tune_main(capsys, "--resume", "--out", tmp_path / "part", "--schedule", "window")
    assert status == 2 and len(err) == 1 and "--resume takes the sweep's settings from its sweep.json" in err[0]
    status, printed, err = tune_main(capsys, "--resume", "--out", tmp_path / "part", "--trials", "6")
    assert status == 0, err
    assert "--resume: 3 trial(s) replayed from trials.json; 3 to run" in printed
    whole, part = (json.loads((tmp_path / n / "trials.json").read_text()) for n in ("whole", "part"))
    assert no_wall(part) == no_wall(whole)
    assert sorted(p.name for p in (tmp_path / "part" / "ray").iterdir()) == ["run-0", "run-1"]
    status, _, err = tune_main(capsys, "--resume", "--out", tmp_path / "part", "--trials", "3")
    assert status == 2 and "--trials 3: the sweep has already run 6 trials" in err[0]


def test_a_corrupt_or_hostile_trials_file_is_one_line_and_loses_nothing(tmp_path, capsys, ray_local):
    out = tmp_path / "study"
    status, _, err = tune_main(capsys, "pid-bandwidth", "--suites", suite_file(tmp_path), *SMALL, "--out", out)
    assert status == 0, err
    for text, expected in [
        ("[{]", "is not valid JSON"),
        ('{"number": 0}', "expected a list of trial records"),
        (
            '[{"number": 0, "params": {}, "objective": "x", "feasible": true, "metrics": {}, "wall_time_s": 0}]',
            "record 0",
        ),
        ('[{"py/object": "os.system"}]', "record 0"),
    ]:
        (out / "trials.json").write_text(text)
        status, _, err = tune_main(capsys, "--resume", "--out", out)
        assert status == 2 and len(err) == 1 and expected in err[0], (text, err)
        assert (out / "trials.json").read_text() == text  # nothing overwritten


@pytest.mark.slow
@pytest.mark.parametrize(
    ("sig", "schedule"),
    [(signal.SIGTERM, "batch"), (signal.SIGKILL, "window")],
    ids=["SIGTERM-batch", "SIGKILL-window"],
)
def test_a_killed_sweep_resumes_to_the_trials_of_an_uninterrupted_one(sig, schedule, tmp_path):
    """SIGTERM (status 130, 'interrupted') or SIGKILL mid-sweep, then --resume: the trials
    equal an uninterrupted run's, bit for bit, under either schedule.
    """
    suite = suite_file(tmp_path)
    argv = ["-m", "astsmc_eval.tune", "pid-bandwidth", "--suites", str(suite), "--episodes", "2", "--seed", "7"]
    argv += ["--trials", "8", "--schedule", schedule]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    whole = subprocess.run([sys.executable, *argv, "--out", str(tmp_path / "whole")], capture_output=True, text=True)
    assert whole.returncode == 0, whole.stderr
    proc = subprocess.Popen(
        [sys.executable, *argv, "--out", str(tmp_path / "cut")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env
    )
    assert proc.stdout is not None
    for line in proc.stdout:  # kill it once trial 3 is recorded
        if line.startswith(b"trial ") and b"(3/8)" in line:
            break
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    if sig == signal.SIGTERM:
        assert proc.returncode == 130 and b"interrupted" in err, err
    else:
        assert proc.returncode == -signal.SIGKILL
    done = json.loads((tmp_path / "cut" / "trials.json").read_text())
    assert 3 <= len(done) < 8
    res = subprocess.run(
        [sys.executable, "-m", "astsmc_eval.tune", "--resume", "--out", str(tmp_path / "cut")],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    a, b = (json.loads((tmp_path / n / "trials.json").read_text()) for n in ("whole", "cut"))
    assert no_wall(a) == no_wall(b) and len(a) == 8


def test_a_gains_file_scores_on_the_leaderboard_as_tuned_path(tmp_path, capsys, ray_local):
    from astsmc_eval import leaderboard
    from astsmc_eval.policies import make_policy, policy_label

    out = tmp_path / "tune-dob"
    status, _, err = tune_main(capsys, "dob", "--suites", suite_file(tmp_path), *SMALL, "--out", out)
    assert status == 0, err
    spec = f"tuned:{out / 'best.json'}"
    assert policy_label(spec) == "tune-dob"
    best = json.loads((out / "best.json").read_text())
    policy = make_policy(spec)
    assert np.array_equal(policy.wc, best["wc"]) and np.array_equal(policy.wo, best["wo"])
    board = tmp_path / "board"
    status = leaderboard.main(["--policies", "astsmc", spec, "--suites", "paper-nominal", "--out", str(board)])
    assert status == 0
    assert "| tune-dob |" in (board / "leaderboard.md").read_text()
    bad = tmp_path / "bad" / "best.json"
    bad.parent.mkdir()
    bad.write_text(json.dumps({**best, "wc": [1, -1, 1]}))
    with pytest.raises(ValueError, match=r"gains file .*bad/best.json.*gain wc: must be > 0"):
        make_policy(f"tuned:{bad}")
    bad.write_text(json.dumps({**best, "method": "os.system"}))
    with pytest.raises(ValueError, match=r"method: expected one of \['pid', 'pid-bandwidth', 'dob', 'astsmc'\]"):
        make_policy(f"tuned:{bad}")


# ---------------------------------------------------------------------------- shipped tuned gains
SHIPPED = sorted(p for row in TUNED_ROWS for p in (ROOT / "baselines" / "tuned").glob(f"{row}*.json"))


def test_every_tuned_row_has_gains_for_every_test_suite_and_shared_ones():
    from astsmc_eval.policies import make_policy

    for row in TUNED_ROWS:
        shared = shipped_gains_file(row)
        for test in VALIDATION_TWINS:
            own = shipped_gains_file(row, test)
            assert own.name == f"{row}-{test}.json" and own.is_file(), own
            assert shipped_gains(row, test)["suites"] == [VALIDATION_TWINS[test].stem]  # tuned on its twin alone
        assert shipped_gains_file(row, "paper-nominal") == shared  # no twin: the shared gains
        assert shipped_gains_file(row, "../../etc/passwd") == shared  # a name, never a path
        assert shipped_gains(row)["suites"] == [p.stem for p in VALIDATION_TWINS.values()]
    pid = make_policy("pid-tuned", suite="tracking-test")
    data = shipped_gains("pid-tuned", "tracking-test")
    assert isinstance(pid, PID) and pid.feedforward
    assert np.array_equal(pid.kp, pid_gains(data["w"])["kp"])


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_the_shipped_gains_are_the_best_feasible_trial_of_their_listed_study(path):
    data = json.loads(path.read_text())
    listed = {stem: argv for stem, argv in tune_shipped.commands()}
    assert shlex.split(data["command"])[1:] == listed[path.stem]  # the study tune_shipped lists
    # the schedule the command names is the one the study ran under (best.json's engine says it)
    assert tune.schedule_text(tune_shipped.SCHEDULE, 2) in data["engine"]
    assert data["trials"] == tune_shipped.TRIALS and data["workers"] == 2
    with open(path.with_suffix(".trials.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == data["trials"]
    best = min((r for r in rows if r["feasible"] == "true"), key=lambda r: (float(r["objective"]), int(r["number"])))
    method = tune.METHODS[data["method"]]
    for p in method.params:
        assert data[p.name] == [float(best[f"{p.name}_joint{j}"]) for j in (1, 2, 3)]
    assert data["objective_value"] == float(best["objective"])
    assert data["feasible_trials"] == sum(r["feasible"] == "true" for r in rows)


#: shipped studies replayed in part, and the trials to run: 4 (the starts and TPE's random ones)
#: for three, 14 for the cheapest (TPE's own proposals from trial 10 on, by the sweep's schedule)
REPLAYED = [(p, 4) for p in SHIPPED[:3]] + [(ROOT / "baselines" / "tuned" / "pid-tuned-randomized-test.json", 14)]


@pytest.mark.slow
@pytest.mark.parametrize(("path", "trials"), REPLAYED, ids=[f"{p.stem}-{n}" for p, n in REPLAYED])
def test_a_small_budget_replays_the_shipped_studys_first_trials(path, trials, tmp_path, capsys):
    """The shipped study's own command with --trials N: its trials are the shipped
    trials.csv's first N (the study is deterministic for its seed, W and schedule): the same
    points and flags, and scores equal to 1e-12 of their value. On one machine they are equal bit for
    bit; numpy's reductions sum in an order that depends on the CPU's vector width, and on an
    AVX-512 machine two of these scores differed from the shipped ones in their last digit.
    """
    data = json.loads(path.read_text())
    argv = shlex.split(data["command"])[1:]
    keep = [a for i, a in enumerate(argv) if a not in OUT_FLAGS and argv[i - 1] not in OUT_FLAGS]
    keep[keep.index("--trials") + 1] = str(trials)
    status, _, err = tune_main(capsys, *keep, "--out", tmp_path / "again", "--no-progress")
    assert status == 0, err
    with open(path.with_suffix(".trials.csv"), newline="") as f:
        shipped = list(csv.DictReader(f))[:trials]
    assert_same_trials(no_wall(read_trials(tmp_path / "again")), no_wall(shipped))


def assert_same_trials(fresh: list[dict[str, str]], shipped: list[dict[str, str]]) -> None:
    """The same rows and columns; a number equal to 1e-12 of its value, anything else exactly."""
    assert [list(r) for r in fresh] == [list(r) for r in shipped]
    for a, b in zip(fresh, shipped, strict=True):
        for key, x in a.items():
            try:
                close = math.isclose(float(x), float(b[key]), rel_tol=1e-12, abs_tol=0.0)
            except ValueError:
                close = x == b[key]
            assert close, (a["number"], key, x, b[key])


def test_the_trials_comparison_allows_the_last_digits_of_a_score_only():
    row = {"number": "1", "n_joint1": "4.140491086357939", "rms_deg:ood": "13.46152684769478", "feasible": "true"}
    assert_same_trials([{**row, "rms_deg:ood": "13.461526847694778"}], [row])
    for changed in ({"rms_deg:ood": "13.461526848"}, {"feasible": "false"}, {"n_joint1": "4.1404910864"}):
        with pytest.raises(AssertionError):
            assert_same_trials([{**row, **changed}], [row])
    with pytest.raises(AssertionError):
        assert_same_trials([row, row], [row])


OUT_FLAGS = ("--out", "--write-gains")


def test_the_tuning_page_shows_the_shipped_gains_files_as_tune_shipped_tables_them(monkeypatch):
    from astsmc_eval.io import read_block

    monkeypatch.chdir(ROOT)
    start, end = tune_shipped.TABLE_START, tune_shipped.TABLE_END
    assert read_block(ROOT / "docs" / "tuning.md", start, end) == f"{start}\n{tune_shipped.table()}\n{end}"
