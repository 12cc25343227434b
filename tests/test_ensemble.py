"""Ensembles: ``astsmc-train --seeds``, the manifest, the mean of the members' actions."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from astsmc_eval.ensemble import MeanAgent, StackedActors, read_manifest, write_manifest
from astsmc_eval.policies import load_residual_agent, make_policy, policy_label
from astsmc_train.cli import main

TINY = {
    "learning_starts": 100,
    "eval_freq": 300,
    "checkpoint_freq": 300,
    "eval_episodes": 2,
    "n_envs": 4,
    "batch_size": 32,
    "policy_kwargs": {"net_arch": [8, 8]},
}


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray for this module's ensembles (``ray_session`` reuses it; starting Ray
    costs seconds).
    """
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        yield ray
        return
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def ensemble(tmp_path_factory, local_ray):
    tmp = tmp_path_factory.mktemp("ensemble")
    cfg = tmp / "tiny.yml"
    cfg.write_text(yaml.safe_dump(TINY))
    out = tmp / "ens"
    argv = ["--algo", "sac", "--timesteps", "600", "--seeds", "3", "4", "--jobs", "2", "--out", str(out)]
    assert main([*argv, "--config", str(cfg), "--no-progress"]) == 0
    return out


class Constant:
    def __init__(self, value):
        self.value = np.asarray(value, dtype=np.float64)
        self.calls = []

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        self.calls.append(deterministic)
        return np.tile(self.value, (len(obs), 1)), None


def test_mean_agent_averages_the_members_deterministic_actions():
    a, b = Constant([1.0, -1.0, 0.5]), Constant([0.0, 0.0, -0.5])
    action, state = MeanAgent([a, b]).predict(np.zeros((2, 33)), deterministic=False)
    np.testing.assert_array_equal(action, [[0.5, -0.5, 0.0]] * 2)
    assert state is None and a.calls == [True] and b.calls == [True]  # never the members' exploration
    with pytest.raises(ValueError, match="at least one member"):
        MeanAgent([])


@pytest.mark.slow
def test_stacked_actors_equal_the_members_own_predict(ensemble):
    import gymnasium as gym
    from stable_baselines3 import PPO, TD3

    from astsmc_eval.models import load_sb3_policy

    rng = np.random.default_rng(1)
    sac = [load_sb3_policy(ensemble / f"seed_{s}" / "best_model.zip") for s in (3, 4)]
    env = gym.make("Pendulum-v1")  # action space [-2, 2]: the rescaling is exercised
    td3 = [TD3("MlpPolicy", env, seed=s, policy_kwargs={"net_arch": [16, 8]}, device="cpu") for s in (0, 1)]
    for models, n_obs in ((sac, 14), (td3, 3)):
        obs = rng.uniform(-3, 3, (7, n_obs)).astype(np.float32)
        stacked = StackedActors.from_sb3(models)
        own = np.stack([m.predict(obs, deterministic=True)[0] for m in models])
        np.testing.assert_allclose(stacked(obs), own, rtol=0, atol=2e-6)
        assert not np.allclose(own[0], own[1])
        mean, _ = MeanAgent(models).predict(obs[0])  # one observation
        np.testing.assert_allclose(mean, own[:, 0].mean(axis=0), rtol=0, atol=2e-6)
    # what it cannot stack: another algorithm, or members of different shapes
    assert StackedActors.from_sb3([PPO("MlpPolicy", env, n_steps=64, device="cpu")]) is None
    other = TD3("MlpPolicy", env, seed=2, policy_kwargs={"net_arch": [16, 16]}, device="cpu")
    assert StackedActors.from_sb3([td3[0], other]) is None
    assert MeanAgent([td3[0], other]).stacked is None  # falls back to the members' predict


@pytest.mark.slow
def test_an_ensemble_run_trains_one_member_per_seed(ensemble):
    manifest = yaml.safe_load((ensemble / "ensemble.yml").read_text())
    assert manifest["members"] == ["seed_3/best_model.zip", "seed_4/best_model.zip"]
    assert manifest["seeds"] == [3, 4] and "--seeds 3 4" in manifest["command"]
    for s in (3, 4):
        run = ensemble / f"seed_{s}"
        assert yaml.safe_load((run / "args.yml").read_text())["seed"] == s
        assert yaml.safe_load((run / "config.yml").read_text())["n_timesteps"] == 600
        log = (ensemble / f"seed_{s}.log").read_text()
        assert log.startswith("astsmc-train: Ray worker pid ") and "env-steps/s" in log  # a Ray task's output
    # the members saw different episodes and seeds: different weights
    w3 = (ensemble / "seed_3" / "final_model.zip").read_bytes()
    assert w3 != (ensemble / "seed_4" / "final_model.zip").read_bytes()


@pytest.mark.slow
def test_the_ensemble_acts_with_the_mean_of_its_members(ensemble):
    policy = make_policy(f"residual:{ensemble}")
    members = [load_residual_agent(ensemble / f"seed_{s}" / "best_model.zip") for s in (3, 4)]
    assert isinstance(policy.agent.agent, MeanAgent) and policy.period == members[0].period
    assert policy.agent.agent.stacked is not None  # SB3 SAC members: evaluated together
    obs = np.random.default_rng(0).uniform(-2, 2, (5, 33)).astype(np.float32)
    each = [m.agent.predict(obs, deterministic=True)[0] for m in members]
    np.testing.assert_allclose(policy.agent.predict(obs)[0], (each[0] + each[1]) / 2, rtol=0, atol=1e-7)
    assert not np.allclose(each[0], each[1])  # the test would pass trivially otherwise
    assert policy_label(f"residual:{ensemble}") == "ens"
    assert policy_label(f"residual:{ensemble / 'ensemble.yml'}") == "ens"


@pytest.mark.slow
def test_resume_continues_only_the_unfinished_members(ensemble, local_ray, tmp_path):
    run = tmp_path / "ens"
    shutil.copytree(ensemble, run)
    (run / "ensemble.yml").unlink()
    (run / "seed_4" / "final_model.zip").unlink()  # as if the run had been stopped during seed 4
    config = yaml.safe_load((run / "seed_4" / "config.yml").read_text())
    config["n_timesteps"] = 900
    (run / "seed_4" / "config.yml").write_text(yaml.safe_dump(config))
    finished = (run / "seed_3" / "final_model.zip").stat().st_mtime_ns
    assert main(["--out", str(run), "--resume", "--no-progress"]) == 0  # seeds etc. come from args.yml
    assert (run / "seed_3" / "final_model.zip").stat().st_mtime_ns == finished
    assert "resuming from model_" in (run / "seed_4.log").read_text()
    assert read_manifest(run / "ensemble.yml") == [run / f"seed_{s}" / "best_model.zip" for s in (3, 4)]


@pytest.mark.slow
def test_a_failed_member_is_named_and_no_manifest_is_written(ensemble, local_ray, tmp_path, capsys):
    run = tmp_path / "ens"
    shutil.copytree(ensemble, run)
    (run / "ensemble.yml").unlink()
    (run / "seed_4" / "final_model.zip").unlink()
    (run / "seed_4" / "config.yml").write_text("n_envs: 4\n")  # a member that cannot start
    assert main(["--out", str(run), "--resume", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "members of seeds [4] failed" in err and "seed_4.log" in err
    assert not (run / "ensemble.yml").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seeds", "1", "-2"], "--seeds: expected non-negative"),
        (["--seeds", "1", "1"], "--seeds: expected distinct seeds"),
        (["--seeds", "1", "2", "--jobs", "0"], "--jobs: expected a positive number"),
    ],
)
def test_bad_ensemble_arguments(argv, message, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    assert message in capsys.readouterr().err and not (tmp_path / "o").exists()


@pytest.mark.slow
def test_bad_manifests_are_refused_by_name(ensemble, tmp_path):
    def manifest(text):  # beside the members (a manifest may name only files in its folder)
        p = ensemble / "bad-manifest.yml"
        p.write_text(text)
        return p

    member = ensemble / "seed_3" / "best_model.zip"
    with pytest.raises(ValueError, match="no such file"):
        read_manifest(tmp_path / "nothing.yml")
    with pytest.raises(ValueError, match="not valid YAML"):
        read_manifest(manifest("members: [a\n"))
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['member'\]"):
        read_manifest(manifest(f"member: [{member}]\n"))
    with pytest.raises(ValueError, match="members: list should have at least 1 item"):
        read_manifest(manifest("members: []\n"))
    with pytest.raises(ValueError, match="combine: input should be 'mean'"):
        read_manifest(manifest(f"combine: median\nmembers: [{member}]\n"))
    with pytest.raises(ValueError, match=r"member model files missing: \['gone.zip'\]"):
        read_manifest(manifest(f"members: [{member}, gone.zip]\n"))
    with pytest.raises(ValueError, match=r"seeds\[0\]: input should be a valid integer"):
        read_manifest(manifest(f"members: [{member}]\nseeds: ['3']\n"))
    with pytest.raises(ValueError, match=r"members must lie in the manifest's folder .*\['\.\./x/model\.zip'\]"):
        read_manifest(manifest("members: [../x/model.zip]\n"))
    with pytest.raises(ValueError, match="not valid YAML: nested too deeply"):
        read_manifest(manifest("[" * 100_000))


@pytest.mark.slow
def test_members_with_other_residual_settings_are_refused(ensemble, tmp_path):
    for s in (3, 4):
        shutil.copytree(ensemble / f"seed_{s}", tmp_path / f"seed_{s}")
    config = yaml.safe_load((tmp_path / "seed_4" / "config.yml").read_text())
    config["env_kwargs"]["decision_period"] = 7
    (tmp_path / "seed_4" / "config.yml").write_text(yaml.safe_dump(config))
    write_manifest(tmp_path / "ensemble.yml", [tmp_path / f"seed_{s}" / "best_model.zip" for s in (3, 4)])
    with pytest.raises(ValueError, match=r"seed_4/best_model\.zip'.* other residual settings.*decision_period: 7 vs 5"):
        load_residual_agent(tmp_path / "ensemble.yml")


@pytest.mark.slow
def test_training_figures_of_an_ensemble(ensemble, tmp_path):
    from astsmc_eval.analysis.training_figures import main as figures
    from astsmc_eval.analysis.training_figures import member_runs, validation_episodes

    assert member_runs(ensemble) == [ensemble / "seed_3", ensemble / "seed_4"]
    assert validation_episodes(ensemble).episodes == 2  # the members' eval_episodes
    figures([str(ensemble), "--out", str(tmp_path)])
    for name in ("learning_curve.png", "tracking_residual-randomized-test.png", "tracking_residual-realistic-test.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_a_model_file_loads_once_and_reloads_when_it_changes(ensemble, tmp_path):
    import os

    from astsmc_eval.models import load_sb3_policy

    path = tmp_path / "m.zip"
    shutil.copy(ensemble / "seed_3" / "best_model.zip", path)
    first = load_sb3_policy(path)
    assert load_sb3_policy(path) is first  # the leaderboard builds a policy per suite
    assert first.replay_buffer is None or first.replay_buffer.buffer_size == 1  # no 1 M-entry buffer
    shutil.copy(ensemble / "seed_4" / "best_model.zip", path)
    os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 10**9))
    second = load_sb3_policy(path)
    assert second is not first
    obs = np.zeros((1, 14), np.float32)
    assert not np.array_equal(first.predict(obs, deterministic=True)[0], second.predict(obs, deterministic=True)[0])
