"""Training configs: one strict schema (astsmc_train.config), rl-baselines3-zoo's layout, no folder
for a rejected config, and the shipped files running unmodified with rl_zoo3."""

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from astsmc_eval import leaderboard
from astsmc_eval.policies import load_residual_agent
from astsmc_gym.datafiles import read_data_file
from astsmc_train.cli import ALGOS, HYPERPARAMS, PROJECT_SECTION, load_hyperparams, main
from astsmc_train.config import PROJECT_ONLY_KEYS, TrainConfig

ENV = "ThreeDofArmResidual-v0"


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"per_joint": "false"}, "per_joint: input should be a valid boolean, got 'false'"),
        ({"per_joint": 0}, "per_joint: input should be a valid boolean, got 0"),
        ({"n_timesteps": -100}, "n_timesteps: input should be greater than or equal to 1, got -100"),
        ({"n_timesteps": 1e5}, "n_timesteps: input should be a valid integer"),
        ({"n_timesteps": True}, "n_timesteps: input should be a valid integer"),
        ({"n_envs": 1_000_000}, "n_envs: input should be less than or equal to 1024"),
        ({"buffer_size": 10**9}, "buffer_size: input should be less than or equal to 10000000"),
        ({"learning_rate": "3e-4"}, "learning_rate"),
        ({"learning_rate": "exp_0.1"}, "learning_rate"),
        ({"gamma": 1.5}, "gamma: input should be less than or equal to 1"),
        ({"env_kwargs": {"observer": "yes"}}, "env_kwargs.observer: input should be a valid boolean"),
        ({"env_kwargs": {"decision_period": 2.5}}, "env_kwargs.decision_period: input should be a valid integer"),
        ({"env_kwargs": {"bogus": 1}}, "env_kwargs: unknown key(s) ['bogus']"),
        ({"policy_kwargs": "dict(net_arch=[64, 64])"}, "policy_kwargs"),
        ({"policy_kwargs": {"net_arch": [0]}}, "policy_kwargs.net_arch"),
        ({"joint_weights": [1.0, 1.0]}, "joint_weights: list should have at least 3 items"),
        ({"seed": 3}, "'seed' is set by astsmc-train --seed, not in a config file"),
        ({"device": "cuda"}, "'device' is set by astsmc-train (always the CPU)"),
        ({"n_epochs": 4}, "unknown key(s) ['n_epochs'] for SAC"),
        ({"bogus": 1}, "unknown key(s) ['bogus'] for SAC"),
        ({"eval_episodes": 10_000}, "eval_episodes: input should be less than or equal to 100"),
        ({"scenario": "windy"}, "scenario: expected one of the presets ["),
        ({"scenario": 3}, "scenario: input should be a valid string"),
        ({"eval_suite": "realistic-test"}, "seed 4000000 is not a validation seed"),
        ({"eval_suite": "nowhere"}, "nowhere"),
        ({"initial_adaptation": -0.5}, "initial_adaptation: -0.5 needs the adaptation channel"),
        ({"initial_adaptation": -1.0, "env_kwargs": {"adaptation_range": 10.0}}, "initial_adaptation: input should be"),
        ({"env_kwargs": {"adaptation_range": 0.5}}, "env_kwargs.adaptation_range: input should be greater than"),
        ({"env_kwargs": {"command_rate_penalty": -1.0}}, "env_kwargs.command_rate_penalty: input should be greater"),
        ({"best_within_budget": "yes"}, "best_within_budget: input should be a valid boolean, got 'yes'"),
        ({"teacher": "pid-tuned", "anchor_smoothness": True}, "anchor_smoothness: true keeps the fit's terms in the"),
        ({"anchor_smoothness": True}, "anchor_smoothness: a warm-start setting, it needs a teacher"),
    ],
)
def test_config_files_are_checked_strictly_in_one_line(extra, message, tmp_path):
    cfg = tmp_path / "c.yml"
    cfg.write_text(yaml.safe_dump(extra))
    with pytest.raises(ValueError) as info:
        load_hyperparams("sac", cfg)
    text = str(info.value)
    assert message in text and "\n" not in text and str(cfg) in text


@pytest.mark.parametrize(
    ("algo", "extra", "message"),
    [  # every integer SB3 argument has an upper bound (the census: 1e30 and 10**12 were accepted)
        ("sac", {"batch_size": 10**30}, "batch_size: input should be less than or equal to 100000, got 10"),
        ("sac", {"batch_size": 4096, "buffer_size": 1000}, "batch_size: expected at most buffer_size (1000), got 4096"),
        ("td3", {"batch_size": 101, "buffer_size": 100}, "batch_size: expected at most buffer_size (100), got 101"),
        ("sac", {"gradient_steps": 10**12}, "gradient_steps: input should be less than or equal to 1000"),
        ("sac", {"gradient_steps": -2}, "gradient_steps: input should be greater than or equal to -1"),
        ("sac", {"train_freq": 10**12}, "train_freq: input should be less than or equal to 100000"),
        ("sac", {"learning_starts": 10**10}, "learning_starts: input should be less than or equal to 1000000000"),
        (
            "sac",
            {"target_update_interval": 10**12},
            "target_update_interval: input should be less than or equal to 1000000",
        ),
        ("sac", {"sde_sample_freq": 10**7}, "sde_sample_freq: input should be less than or equal to 1000000"),
        ("sac", {"stats_window_size": 10**5}, "stats_window_size: input should be less than or equal to 10000"),
        ("td3", {"policy_delay": 1001}, "policy_delay: input should be less than or equal to 1000"),
        ("ppo", {"n_steps": 100_001}, "n_steps: input should be less than or equal to 100000"),
        ("ppo", {"n_steps": 20_000, "n_envs": 1000}, "n_steps * n_envs should be at most 10000000 (PPO's rollout"),
        ("ppo", {"n_epochs": 1001}, "n_epochs: input should be less than or equal to 1000"),
        ("ppo", {"batch_size": 100_001}, "batch_size: input should be less than or equal to 100000"),
    ],
)
def test_integer_sb3_arguments_have_upper_bounds(algo, extra, message, tmp_path, capsys):
    cfg = tmp_path / "c.yml"
    cfg.write_text(yaml.safe_dump(extra))
    with pytest.raises(ValueError) as info:
        load_hyperparams(algo, cfg)
    text = str(info.value)
    assert message in text and "\n" not in text and str(cfg) in text
    # through the command line: one line, exit 2, and no run folder (it used to train, or hang)
    out = tmp_path / "o" / "run"
    argv = ["--algo", algo, "--config", str(cfg), "--out", str(out), "--timesteps", "1", "--no-progress"]
    assert main([*argv, "--threads", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("algo", "extra"),
    [  # the bounds themselves are accepted
        ("sac", {"batch_size": 100_000, "buffer_size": 100_000, "gradient_steps": 1000, "train_freq": 100_000}),
        ("sac", {"gradient_steps": -1, "learning_starts": 10**9, "sde_sample_freq": -1, "stats_window_size": 10_000}),
        ("sac", {"target_update_interval": 10**6, "sde_sample_freq": 10**6}),
        ("td3", {"policy_delay": 1000, "batch_size": 1000, "buffer_size": 1000}),
        ("ppo", {"n_steps": 100_000, "n_envs": 100, "n_epochs": 1000, "batch_size": 100_000}),
    ],
)
def test_integer_sb3_arguments_are_accepted_up_to_their_bounds(algo, extra, tmp_path):
    cfg = tmp_path / "c.yml"
    cfg.write_text(yaml.safe_dump(extra))
    params = load_hyperparams(algo, cfg)
    assert {k: params[k] for k in extra} == extra


def test_zoo_layout_keeps_this_projects_keys_out_of_the_algorithms_entry(tmp_path):
    cfg = tmp_path / "zoo.yml"
    cfg.write_text(yaml.safe_dump({ENV: {"warmup_std": 0.2}}))
    with pytest.raises(ValueError, match=r"\['warmup_std'\] belong under astsmc-train"):
        load_hyperparams("sac", cfg)
    cfg.write_text(yaml.safe_dump({ENV: {"batch_size": 32}, PROJECT_SECTION: {"warmup_std": 0.2}}))
    params = load_hyperparams("sac", cfg)
    assert params["batch_size"] == 32 and params["warmup_std"] == 0.2
    cfg.write_text(yaml.safe_dump({ENV: {"batch_size": 32}, PROJECT_SECTION: {"batch_size": 64}}))
    with pytest.raises(ValueError, match=r"\['batch_size'\] are given under both"):
        load_hyperparams("sac", cfg)


@pytest.mark.parametrize("algo", ALGOS)
def test_shipped_files_hold_only_zoo_and_sb3_keys_in_the_env_entry(algo):
    table = yaml.safe_load((HYPERPARAMS / f"{algo}.yml").read_text())
    assert set(table) == {ENV, PROJECT_SECTION}
    assert not set(table[ENV]) & set(PROJECT_ONLY_KEYS)
    assert load_hyperparams(algo)["n_timesteps"] >= 1


def test_a_hostile_config_runs_nothing_and_a_rejected_one_leaves_no_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "evil.yml"
    cfg.write_text("!!python/object/apply:os.system ['touch MARKER']\n")
    out = tmp_path / "run"
    assert main(["--out", str(out), "--config", str(cfg), "--no-progress"]) == 2
    assert "is not valid YAML" in capsys.readouterr().err
    assert not (tmp_path / "MARKER").exists() and not out.exists()
    cfg.write_text(yaml.safe_dump({"per_joint": "false"}))
    assert main(["--out", str(out), "--config", str(cfg), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "per_joint" in err and not out.exists()


@pytest.mark.slow
def test_the_shipped_sac_file_runs_unmodified_with_rl_zoo3(tmp_path):
    """rl_zoo3 trains on it as is (project keys in their own section, 10 s episodes)."""
    pytest.importorskip("rl_zoo3")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", ENV, "--gym-packages", "astsmc_gym"]
    cmd += ["--conf-file", str(HYPERPARAMS / "sac.yml"), "-n", "640", "--log-folder", "logs", "--seed", "0"]
    cmd += ["--eval-freq", "-1", "--num-threads", "1"]
    done = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    run = tmp_path / "logs" / "sac" / f"{ENV}_1"
    assert (run / f"{ENV}.zip").is_file()
    saved = (run / ENV / "config.yml").read_text()
    assert "decision_period: 5" in saved and "warmup_std" not in saved
    # and the zoo's model scores on the leaderboard as a residual, with the file's settings
    policy = load_residual_agent(run / f"{ENV}.zip")
    assert policy.period == 5 and policy.limit_v == 10.0
    suite = tmp_path / "s.yaml"
    suite.write_text("name: s\nscenario: paper-nominal\noverrides: {duration: 0.2}\nseeds: [1000000]\n")
    argv = ["--policies", f"residual:{run / f'{ENV}.zip'}", "--suite", str(suite), "--out", str(tmp_path / "b")]
    assert leaderboard.main([*argv, "--no-progress"]) == 0
    assert "ThreeDofArmResidual-v0" in (tmp_path / "b" / "leaderboard.md").read_text()


def test_a_zoo_config_is_read_as_data_and_other_python_tags_are_refused(tmp_path, monkeypatch):
    """rl_zoo3 saves config.yml as an OrderedDict; it reads as pairs, and nothing else is built."""
    monkeypatch.chdir(tmp_path)
    good = "!!python/object/apply:collections.OrderedDict\n- - - env_kwargs\n    - {decision_period: 5}\n"
    path = tmp_path / "config.yml"
    path.write_text(good)
    assert read_data_file(path, "config", ordered_pairs=True) == {"env_kwargs": {"decision_period": 5}}
    with pytest.raises(ValueError, match="is not valid YAML"):
        read_data_file(path, "config")  # only where a zoo config is expected
    for evil in (
        "!!python/object/apply:os.system ['touch MARKER']\n",
        "!!python/object/apply:collections.OrderedDict\n- !!python/object/apply:os.system ['touch MARKER']\n",
        "!!python/object/apply:collections.OrderedDict\n- [[a, 1, 2]]\n",
    ):
        path.write_text(evil)
        with pytest.raises(ValueError, match="is not valid YAML"):
            read_data_file(path, "config", ordered_pairs=True)
    assert not (tmp_path / "MARKER").exists()


# --- fuzz: every rejection of a training config or of a command line is one clear line --------

_json = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**12), 10**12) | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=8,
)
_keys = st.sampled_from([*TrainConfig.model_fields, "seed", "device", "bogus", "n_steps"])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(extra=st.dictionaries(_keys, _json, max_size=4), algo=st.sampled_from(ALGOS))
def test_fuzz_training_configs_are_accepted_or_refused_in_one_line(extra, algo, tmp_path_factory):
    cfg = tmp_path_factory.mktemp("cfg") / "c.json"
    cfg.write_text(json.dumps(extra))
    try:
        params = load_hyperparams(algo, cfg)
    except ValueError as e:
        assert ("\n" not in str(e) and str(cfg) in str(e)) or "eval_episodes" in str(e), str(e)
    else:
        assert isinstance(params["n_timesteps"], int) and params["n_timesteps"] >= 1
        assert isinstance(params.get("per_joint", False), bool)


_flags = st.sampled_from(
    ["--algo", "--timesteps", "--seed", "--seeds", "--jobs", "--threads", "--out", "--config", "--bogus", "-x"]
)
_words = st.text(alphabet="-0123456789abcxyz./:", max_size=6)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(argv=st.lists(st.one_of(_flags, _words), max_size=5))
def test_fuzz_command_lines_of_astsmc_train_fail_in_one_line(argv, tmp_path_factory):
    """Without a valid --out and budget nothing trains: every outcome is exit 2 with one line."""
    out = str(tmp_path_factory.mktemp("o") / "file")
    Path(out).write_text("a file, not a folder")
    buffer = io.StringIO()
    with contextlib.redirect_stderr(buffer), contextlib.redirect_stdout(io.StringIO()):
        status = main([*argv, "--out", out, "--timesteps", "0"])
    err = buffer.getvalue().strip()
    assert status == 2 and err and "\n" not in err and "Traceback" not in err, err
