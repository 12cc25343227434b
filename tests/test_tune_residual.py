"""astsmc-tune residual: the residual agent's training settings tuned like the classical gains
(same sampler, suites, objective and budgets), on Table 1's ASTSMC, with ASHA stopping.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from astsmc_eval import tune as classical
from astsmc_train import tune
from astsmc_train.cli import build, load_hyperparams


def test_the_shipped_space_holds_sac_yml_and_the_first_trial_is_it():
    space = classical.method_space(tune.RESIDUAL, None)
    (start,) = tune.RESIDUAL.defaults()
    sac = load_hyperparams("sac")
    assert start == {
        "learning_rate": float(sac["learning_rate"].removeprefix("lin_")),
        "residual_limit": sac["env_kwargs"]["residual_limit"],
        "rate_penalty": sac["env_kwargs"]["rate_penalty"],
        "decision_period": sac["env_kwargs"]["decision_period"],
        "error_l1_weight": sac["env_kwargs"]["error_l1_weight"],
    }
    assert space.flat(start) == start  # inside the space: nothing clipped
    assert space.distributions()["decision_period"].choices == (1, 2, 5, 10, 20)


def test_a_trial_trains_on_table_1s_astsmc_with_its_settings_and_budget(tmp_path):
    values = {"learning_rate": 1e-3, "residual_limit": 4.0, "rate_penalty": 2.5, "decision_period": 2}
    values["error_l1_weight"] = 0.05
    params = tune.trial_params(values, 3000, 1500)
    env = params["env_kwargs"]
    assert env["base_kappa"] is None  # Table 1's kappa = 2 in degree units, not the slow-adaptation base
    assert (env["residual_limit"], env["rate_penalty"], env["decision_period"]) == (4.0, 2.5, 2)
    assert params["learning_rate"] == "lin_0.001" and params["n_timesteps"] == 3000 and params["eval_freq"] == 1500
    built = build(argparse.Namespace(algo="sac", seed=0, threads=1), params, tmp_path / "run")
    assert built.residual.decision_period == 2 and built.residual.base_kappa is None
    assert not (tmp_path / "run").exists()  # building writes nothing


def test_best_yml_is_a_config_astsmc_train_takes(tmp_path):
    best = {"learning_rate": 2e-4, "residual_limit": 6.0, "rate_penalty": 3.0, "decision_period": 10}
    best |= {"error_l1_weight": 0.2, "trial": 7, "trials": 64, "command": "astsmc-tune residual"}
    best |= {"objective_value": 0.5, "objective": "relative"}
    (path,) = tune.write_best_config(best, tmp_path)
    params = load_hyperparams("sac", path)
    sac = load_hyperparams("sac")
    assert params["n_timesteps"] == sac["n_timesteps"]  # the full budget, not a trial's
    assert params["learning_rate"] == "lin_0.0002" and params["env_kwargs"]["base_kappa"] is None
    assert params["env_kwargs"]["decision_period"] == 10 and params["env_kwargs"]["residual_limit"] == 6.0


def test_the_command_knows_the_residual_method_and_its_options(capsys):
    assert tune.main(["--help"]) == 0
    text = capsys.readouterr().out
    assert "residual" in text and "--trial-timesteps" in text and "--rung-timesteps" in text
    assert tune.main(["residual", "--trial-timesteps", "0", "--out", "x"]) == 2
    assert tune.main(["dob", "--rung-timesteps", "1000", "--out", "x"]) == 2
    assert "--rung-timesteps is an option of METHOD residual, not of dob" in capsys.readouterr().err


@pytest.mark.slow
def test_a_short_residual_sweep_on_ray_scores_the_untrained_agent_as_astsmc(tmp_path, capsys):
    """Budgets below SAC's learning_starts: the agent acts with its zeroed last layer, so every
    report is ASTSMC's own RMS (J = 1 exactly, relative to ASTSMC), which checks that the
    trial's evaluation is the leaderboard's; ASHA runs and best.yml is written.
    """
    suite = tmp_path / "tiny-validation.yaml"
    suite.write_text(
        "name: tiny-validation\nscenario: randomized\noverrides: {duration: 1.0}\nseeds: [900001, 900002]\n"
    )
    out = tmp_path / "sweep"
    argv = ["residual", "--trials", "2", "--suites", str(suite), "--trial-timesteps", "2000"]
    argv += ["--rung-timesteps", "1000", "--no-progress", "--out", str(out)]
    status = tune.main(argv)
    assert status == 0, capsys.readouterr().err
    records = json.loads((out / "trials.json").read_text())
    assert len(records) == 2 and all(r["objective"] == 1.0 for r in records)
    assert all(r["metrics"]["train:timesteps"] >= 1000 and r["metrics"]["train:budget"] == 2000 for r in records)
    assert all(r["stopped_early"] == (r["metrics"]["train:timesteps"] < 2000) for r in records)
    best = json.loads((out / "best.json").read_text())
    assert best["settings"] == {"trial_timesteps": 2000, "rung_timesteps": 1000}
    assert load_hyperparams("sac", out / "best.yml")["env_kwargs"]["base_kappa"] is None
    assert Path(out / "ray").is_dir()


def test_the_documented_sweeps_best_yml_is_its_best_trial_and_a_config_astsmc_train_takes():
    docs = Path(__file__).resolve().parents[1] / "docs" / "tuning"
    best = json.loads((docs / "residual-best.json").read_text())
    params = load_hyperparams("sac", docs / "residual-best.yml")
    env = params["env_kwargs"]
    assert params["learning_rate"] == f"lin_{best['learning_rate']!r}" and env["base_kappa"] is None
    for key in ("residual_limit", "rate_penalty", "decision_period", "error_l1_weight"):
        assert env[key] == best[key], key
    assert best["trials"] == 64 and best["command"] == "astsmc-tune residual --schedule batch --out runs/tune/residual"
