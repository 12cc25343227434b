"""astsmc-tune: a small study's outputs, determinism, the refusals (test seeds, bad search spaces,
a used folder) and the TV(u) budget's ranking."""

from __future__ import annotations

import csv
import json
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from astsmc_baselines.classical import PID, PID_GAINS, pid_gains
from astsmc_baselines.smc import ASTSMC
from astsmc_eval import tune
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.suites import get_suite

SMALL = [
    "--trials",
    "3",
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


def test_a_small_study_writes_its_trials_and_best_gains_that_reproduce_their_objective(tmp_path, capsys):
    suite_path, out, gains = suite_file(tmp_path), tmp_path / "study", tmp_path / "tuned" / "pid-tuned.json"
    status, stdout, err = tune_main(
        capsys, "pid", "--suites", suite_path, *SMALL, "--seed", "0", "--out", out, "--write-gains", gains
    )
    assert status == 0, err
    rows = read_trials(out)
    assert [int(r["number"]) for r in rows] == [0, 1, 2]
    assert set(rows[0]) >= {"kp_joint1", "ki_joint3", "kd_joint2", "objective", "feasible", "wall_time_s"}
    assert set(rows[0]) >= {"rms_deg:tiny-validation", "tv_u:tiny-validation"}
    assert all(r["feasible"] == "true" for r in rows)  # no budget on this suite
    best = json.loads((out / "best.json").read_text())
    lowest = min(rows, key=lambda r: float(r["objective"]))
    assert best["trial"] == int(lowest["number"]) and best["objective_deg"] == float(lowest["objective"])
    for p in ("kp", "ki", "kd"):
        assert best[p] == [float(lowest[f"{p}_joint{j}"]) for j in (1, 2, 3)]
    assert best["method"] == "pid" and best["feedforward"] is True
    assert (best["trials"], best["episodes_per_suite"], best["evaluations"], best["seed"]) == (3, 2, 6, 0)
    assert best["suites"] == ["tiny-validation"] and best["episodes"] == {"tiny-validation": 2}
    assert best["command"].startswith("astsmc-tune pid --suites") and "--write-gains" in best["command"]
    assert json.loads(gains.read_text()) == best
    assert (out / "command.txt").read_text() == best["command"] + "\n"
    assert (out / "best_vs_trials.png").read_bytes()[:4] == b"\x89PNG"
    assert not list(out.glob(".*"))  # no temporary file left
    assert "6 evaluations" in stdout and "kp = [" in stdout

    # re-evaluated from best.json alone, the gains give its objective exactly
    suite = get_suite(str(suite_path)).head(2)
    pid = PID(kp=best["kp"], ki=best["ki"], kd=best["kd"], feedforward=True, dt=suite.dt, u_max=suite.u_max)
    r = rollout(pid, suite.scenario, suite.seeds, **suite.env_settings)
    assert float(metrics.rms_score(r.error).mean()) == best["objective_deg"]
    assert float(metrics.tv_rate(r.u, r.dt).mean()) == best["tv_u"]["tiny-validation"]


def test_the_same_seed_gives_the_same_trials(tmp_path, capsys):
    suite_path = suite_file(tmp_path)
    columns = []
    for i, seed in enumerate((7, 7, 8)):
        out = tmp_path / f"run{i}"
        status, _, err = tune_main(capsys, "pid", "--suites", suite_path, *SMALL, "--seed", seed, "--out", out)
        assert status == 0, err
        rows = read_trials(out)
        columns.append([(r["objective"], r["kp_joint1"], r["kd_joint3"]) for r in rows])
    assert columns[0] == columns[1]  # bit-identical: the numbers as written
    assert columns[0] != columns[2]


@pytest.mark.parametrize("which", ["file", "shipped"])
def test_tuning_on_test_seeds_is_refused_before_anything_is_written(which, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(tune, "rollout", lambda *a, **k: pytest.fail("a rollout ran"))
    suite = suite_file(tmp_path, start=1_000_000) if which == "file" else "randomized-test"
    out = tmp_path / "study"
    status, _, err = tune_main(capsys, "pid", "--suites", suite, *SMALL, "--out", out)
    assert status == 2 and len(err) == 1
    assert err[0].startswith("astsmc-tune: error:") and "1000000 is not a validation seed" in err[0]
    assert not out.exists()


BAD_SPACES = {
    "unknown top-level key": ("method: pid\nparams: {}\nsampler: tpe\n", "unknown key(s) ['sampler']"),
    "unknown range key": (
        "method: pid\nparams:\n  kp: {low: [1, 1, 1], high: [2, 2, 2], step: 0.1}\n"
        "  ki: {low: [1, 1, 1], high: [2, 2, 2]}\n  kd: {low: [0, 0, 0], high: [1, 1, 1]}\n",
        "params.kp: unknown key(s) ['step']",
    ),
    "unknown parameter": (
        "method: pid\nparams:\n  kp: {low: [1, 1, 1], high: [2, 2, 2]}\n  ki: {low: [1, 1, 1], high: [2, 2, 2]}\n"
        "  kd: {low: [0, 0, 0], high: [1, 1, 1]}\n  kff: {low: [0, 0, 0], high: [1, 1, 1]}\n",
        "unknown parameter(s) ['kff']",
    ),
    "missing parameter": (
        "method: pid\nparams:\n  kp: {low: [1, 1, 1], high: [2, 2, 2]}\n  ki: {low: [1, 1, 1], high: [2, 2, 2]}\n",
        "missing parameter(s) ['kd']",
    ),
    "low >= high": (
        "method: pid\nparams:\n  kp: {low: [1, 3, 1], high: [2, 3, 2]}\n  ki: {low: [1, 1, 1], high: [2, 2, 2]}\n"
        "  kd: {low: [0, 0, 0], high: [1, 1, 1]}\n",
        "params.kp: expected low < high on every joint",
    ),
    "wrong length": (
        "method: pid\nparams:\n  kp: {low: [1, 1], high: [2, 2, 2]}\n  ki: {low: [1, 1, 1], high: [2, 2, 2]}\n"
        "  kd: {low: [0, 0, 0], high: [1, 1, 1]}\n",
        "params.kp.low: expected 3 numbers (one per joint), got [1, 1]",
    ),
    "log from zero": (
        "method: pid\nparams:\n  kp: {low: [1, 1, 1], high: [2, 2, 2]}\n  ki: {low: [1, 1, 1], high: [2, 2, 2]}\n"
        "  kd: {low: [0, 0, 0], high: [1, 1, 1], log: true}\n",
        "params.kd.low: a log scale needs bounds > 0",
    ),
    "kp from zero": (
        "method: pid\nparams:\n  kp: {low: [0, 0, 0], high: [2, 2, 2]}\n  ki: {low: [1, 1, 1], high: [2, 2, 2]}\n"
        "  kd: {low: [0, 0, 0], high: [1, 1, 1]}\n",
        "params.kp.low: kp [V/deg] must be > 0",
    ),
    "method mismatch": ("method: smc\nparams: {}\n", "the file is for 'smc', the command tunes 'pid'"),
    "not a mapping": ("- pid\n", "expected a mapping with keys ['method', 'params'], got list"),
    "not YAML": ("method: [pid\nparams: {\n", "is not valid YAML"),
    "python tag": ('!!python/object/apply:os.system ["touch {marker}"]\n', "could not determine a constructor"),
}


@pytest.mark.parametrize("case", list(BAD_SPACES))
def test_a_bad_search_space_is_refused_in_one_line_before_any_rollout(case, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(tune, "rollout", lambda *a, **k: pytest.fail("a rollout ran"))
    text, expected = BAD_SPACES[case]
    marker = tmp_path / "executed"
    space, out = tmp_path / "space.yml", tmp_path / "study"
    space.write_text(text.replace("{marker}", str(marker)))
    status, _, err = tune_main(capsys, "pid", "--space", space, "--suites", suite_file(tmp_path), *SMALL, "--out", out)
    assert status == 2 and len(err) == 1, err
    assert err[0].startswith("astsmc-tune: error: ") and str(space) in err[0] and expected in err[0]
    assert not out.exists() and not marker.exists()


def test_the_shipped_search_space_holds_the_shipped_and_the_4x_faster_pid_with_room():
    space = tune.load_space(None, tune.METHODS["pid"])
    for gains in (pid_gains([10.0, 8.0, 55.0]), pid_gains([40.0, 32.0, 220.0])):
        for p, r in space.params.items():
            low = np.array(r.low) if p != "kd" else 0.0  # kd's low bound 1e-5 stands for no D term
            assert np.all(gains[p] >= low) and np.all(gains[p] * 3 <= np.array(r.high)), p


def test_trials_over_the_tv_budget_rank_behind_every_feasible_one(tmp_path, capsys):
    free, out = tmp_path / "free", tmp_path / "budget"
    status, _, err = tune_main(capsys, "pid", "--suites", suite_file(tmp_path), *SMALL, "--out", free, "--seed", "1")
    assert status == 0, err
    rows = read_trials(free)
    tv = [float(r["tv_u:tiny-validation"]) for r in rows]
    rms = [float(r["objective"]) for r in rows]
    best_rms = int(np.argmin(rms))
    below = [t for t in tv if t < tv[best_rms]]
    assert below, "precondition: the lowest-RMS trial is not the smoothest one"
    budget = (max(below) + tv[best_rms]) / 2  # the lowest-RMS trial is over it, another one within

    # the same seed samples the same gains (TPE's first 10 trials are random): only the budget differs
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
    lowest = min(feasible, key=lambda r: float(r["objective"]))
    assert best["trial"] == int(lowest["number"]) != best_rms
    assert best["tv_u"]["tiny-validation"] <= budget


def test_no_feasible_trial_is_one_line_and_status_2_with_the_trials_kept(tmp_path, capsys):
    out = tmp_path / "study"
    status, _, err = tune_main(capsys, "pid", "--suites", suite_file(tmp_path, budget="0.000001"), *SMALL, "--out", out)
    assert status == 2 and len(err) == 1 and "no feasible trial in 3" in err[0]
    rows = read_trials(out)
    assert len(rows) == 3 and all(r["feasible"] == "false" and float(r["objective"]) > tune.INFEASIBLE for r in rows)
    assert not (out / "best.json").exists()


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


def test_a_used_output_folder_and_bad_options_are_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(tune, "rollout", lambda *a, **k: pytest.fail("a rollout ran"))
    suite = suite_file(tmp_path)
    used = tmp_path / "used"
    used.mkdir()
    (used / "trials.csv").write_text("x\n")
    cases = [
        (["--out", used], "is not empty"),
        (["--out", tmp_path / "a", "--write-gains", tmp_path / "g.txt"], "expected a .json file"),
        (["--out", tmp_path / "b", "--trials", "0"], "expected a positive integer"),
        (["--out", tmp_path / "c", "--seed", "-1"], "expected an integer in [0, 2**32)"),
    ]
    for extra, expected in cases:
        status, _, err = tune_main(capsys, "pid", "--suites", suite, "--no-progress", *extra)
        assert status == 2 and len(err) == 1 and expected in err[0], err
    status, _, err = tune_main(capsys, "lqr", "--suites", suite)
    assert status == 2 and len(err) == 1 and "invalid choice: 'lqr'" in err[0]
    assert (used / "trials.csv").read_text() == "x\n" and not (tmp_path / "a").exists()


def test_the_module_runs_with_help_and_gives_one_line_for_an_unknown_option(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "astsmc_eval.tune", "--help"], capture_output=True, text=True, cwd=tmp_path
    )
    assert res.returncode == 0 and "astsmc-tune" in res.stdout and "--write-gains" in res.stdout
    res = subprocess.run(
        [sys.executable, "-m", "astsmc_eval.tune", "pid", "--no-such-option"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "--no-such-option" in res.stderr


def test_dob_tunes_its_bandwidths_within_a_space_that_holds_its_defaults(tmp_path, capsys):
    dob = pytest.importorskip("astsmc_baselines.dob")
    space = tune.load_space(None, tune.METHODS["dob"])
    for p, r in space.params.items():
        default = dob.DOB_BANDWIDTHS[p]
        assert np.all(default >= 3 * np.array(r.low)) and np.all(default * 3 <= np.array(r.high)), p
    out = tmp_path / "dob"
    status, _, err = tune_main(capsys, "dob", "--suites", suite_file(tmp_path), *SMALL, "--out", out)
    assert status == 0, err
    best = json.loads((out / "best.json").read_text())
    assert best["method"] == "dob" and len(best["wc"]) == len(best["wo"]) == 3 and "feedforward" not in best
    assert {"wc_joint1", "wo_joint3"} <= set(read_trials(out)[0])
    status, _, err = tune_main(capsys, "pid", "--space", tune.default_space_path("dob"), "--out", tmp_path / "x")
    assert status == 2 and "the file is for 'dob', the command tunes 'pid'" in err[0]


def test_a_training_seed_is_refused_too(tmp_path, capsys):
    status, _, err = tune_main(
        capsys, "pid", "--suites", suite_file(tmp_path, start=5), *SMALL, "--out", tmp_path / "o"
    )
    assert status == 2 and len(err) == 1 and "5 is not a validation seed" in err[0]


def test_the_relative_objective_divides_by_astsmcs_rms_and_trial_0_is_the_shipped_pid(tmp_path, capsys):
    suite_path, out = suite_file(tmp_path), tmp_path / "study"
    argv = ["--trials", "2", "--episodes", "2", "--no-progress", "--seed", "1", "--out", out]
    status, _, err = tune_main(capsys, "pid", "--suites", suite_path, *argv)
    assert status == 0, err
    rows = read_trials(out)
    best = json.loads((out / "best.json").read_text())
    suite = get_suite(str(suite_path)).head(2)
    ast = rollout(ASTSMC(dt=suite.dt), suite.scenario, suite.seeds, **suite.env_settings)
    ref = float(metrics.rms_score(ast.error).mean())
    assert best["objective"] == "relative" and best["astsmc_rms_deg"] == {"tiny-validation": ref}
    for r in rows:
        assert float(r["objective"]) == float(r["rms_deg:tiny-validation"]) / ref
    assert [float(rows[0][f"kp_joint{j}"]) for j in (1, 2, 3)] == PID_GAINS["kp"].tolist()  # trial 0: shipped


TUNED = Path(__file__).resolve().parents[1] / "baselines" / "tuned"
SHIPPED = sorted(TUNED.glob("pid-tuned*.json"))


def test_every_test_suite_has_its_tuned_gains_and_the_rest_the_shared_ones():
    from astsmc_baselines.classical import tuned_pid_gains
    from astsmc_eval.policies import make_policy
    from astsmc_gym.suites import VALIDATION_TWINS

    assert {p.name for p in SHIPPED} == {"pid-tuned.json", *(f"pid-tuned-{s}.json" for s in VALIDATION_TWINS)}
    for path in SHIPPED:
        data = json.loads(path.read_text())
        suite = path.stem.removeprefix("pid-tuned-") if path.stem != "pid-tuned" else None
        gains = tuned_pid_gains(suite)
        for k, v in pid_gains(data["w"]).items():
            np.testing.assert_array_equal(gains[k], v)
        assert data["command"].startswith("astsmc-tune pid-bandwidth ") and data["trials"] == 64
        if suite is not None:  # tuned on that suite's validation twin alone
            assert data["suites"] == [VALIDATION_TWINS[suite].stem]
        pid = make_policy("pid-tuned", suite=suite)
        assert pid.feedforward and np.array_equal(pid.kp, gains["kp"])
    shared = tuned_pid_gains()["kp"]
    assert np.array_equal(tuned_pid_gains("paper-nominal")["kp"], shared)  # no twin: the shared gains
    assert np.array_equal(tuned_pid_gains("../../etc/passwd")["kp"], shared)  # a name, never a path


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_the_shipped_gains_are_the_best_feasible_trial_of_their_study(path):
    data = json.loads(path.read_text())
    with open(path.with_suffix(".trials.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == data["trials"] == 64
    best = min((r for r in rows if r["feasible"] == "true"), key=lambda r: (float(r["objective"]), int(r["number"])))
    assert data["w"] == [float(best[f"w_joint{j}"]) for j in (1, 2, 3)]
    assert data["objective_value"] == float(best["objective"])


@pytest.mark.slow
@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_a_small_budget_replays_the_shipped_studys_first_trials(path, tmp_path, capsys):
    """The shipped study's own command, with --trials 4: its trials are the shipped
    trials.csv's first four, bit for bit (the study is deterministic for its seed).
    """
    data = json.loads(path.read_text())
    argv = shlex.split(data["command"])[1:]
    keep = [a for i, a in enumerate(argv) if a not in OUT_FLAGS and argv[i - 1] not in OUT_FLAGS]
    keep[keep.index("--trials") + 1] = "4"
    status, _, err = tune_main(capsys, *keep, "--out", tmp_path / "again", "--no-progress")
    assert status == 0, err
    with open(path.with_suffix(".trials.csv"), newline="") as f:
        shipped = list(csv.DictReader(f))[:4]
    again = read_trials(tmp_path / "again")
    drop = {"wall_time_s"}
    assert [{k: v for k, v in r.items() if k not in drop} for r in again] == [
        {k: v for k, v in r.items() if k not in drop} for r in shipped
    ]


OUT_FLAGS = ("--out", "--write-gains")
