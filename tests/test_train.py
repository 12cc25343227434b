"""astsmc-train: a smoke run, its files, do-no-harm, resume after SIGKILL, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from astsmc_baselines.residual import astsmc_base
from astsmc_eval.models import load_sb3_policy
from astsmc_eval.policies import load_residual_agent
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.suites import SUITE_DIR, VALIDATION_SUITE, load_suite
from astsmc_train.cli import main

TINY = {
    "learning_starts": 200,
    "eval_freq": 400,
    "checkpoint_freq": 400,
    "eval_episodes": 2,
    "n_envs": 4,
    "batch_size": 64,
    "policy_kwargs": {"net_arch": [16, 16]},
}


def write_config(path: Path, **extra) -> Path:
    path.write_text(yaml.safe_dump({**TINY, **extra}))
    return path


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("train")
    out = tmp / "run"
    status = main(
        [
            "--algo",
            "sac",
            "--timesteps",
            "800",
            "--seed",
            "3",
            "--out",
            str(out),
            "--config",
            str(write_config(tmp / "tiny.yml")),
            "--no-progress",
        ]
    )
    assert status == 0
    return out


@pytest.mark.slow
def test_smoke_run_writes_a_loadable_model_and_its_config(smoke):
    for name in ("config.yml", "args.yml", "command.txt", "validation.json", "best_model.zip", "final_model.zip"):
        assert (smoke / name).exists(), name
    config = yaml.safe_load((smoke / "config.yml").read_text())
    assert config["n_timesteps"] == 800 and config["n_envs"] == 4 and config["policy_kwargs"] == {"net_arch": [16, 16]}
    assert yaml.safe_load((smoke / "args.yml").read_text())["seed"] == 3
    assert (smoke / "command.txt").read_text().startswith("astsmc-train --algo sac --timesteps 800")
    assert config["per_joint"] is True  # sac.yml's default: one policy for the three joints
    model = load_sb3_policy(smoke / "final_model.zip")
    action, _ = model.predict(np.zeros((6, 14), dtype=np.float32), deterministic=True)
    assert action.shape == (6, 1) and np.all(np.abs(action) <= 1.0)
    arm_action, _ = load_residual_agent(smoke / "final_model.zip").agent.predict(np.zeros((2, 33), np.float32))
    assert arm_action.shape == (2, 3)
    assert list((smoke / "tb").rglob("events.out.tfevents.*"))


@pytest.mark.slow
def test_the_agent_starts_as_astsmc(smoke):
    """Do no harm: zeroed last layer, so the first validation equals ASTSMC's score."""
    curve = json.loads((smoke / "validation.json").read_text())["curve"]
    suite = load_suite(VALIDATION_SUITE).head(2)
    kappa = yaml.safe_load((smoke / "config.yml").read_text())["env_kwargs"].get("base_kappa")
    base = astsmc_base(1e-3, kappa)  # the ASTSMC the run composes with
    astsmc = float(metrics.rms_score(rollout(base, suite.scenario, suite.seeds).error).mean())
    # the first validation comes after one step of the 4 episodes x 3 joints
    assert curve[0]["timesteps"] <= 4 * 3 and curve[0]["rms_deg"] == pytest.approx(astsmc, rel=1e-12)
    assert [p["timesteps"] for p in curve] == sorted(p["timesteps"] for p in curve)


@pytest.mark.slow
def test_pure_rl_run_saves_the_base_switched_off(tmp_path):
    out = tmp_path / "pure"
    argv = ["--algo", "sac", "--timesteps", "200", "--no-base", "--out", str(out), "--no-progress"]
    assert main([*argv, "--config", str(write_config(tmp_path / "tiny.yml", eval_freq=10**6))]) == 0
    env_kwargs = yaml.safe_load((out / "config.yml").read_text())["env_kwargs"]
    assert env_kwargs["base"] is False and env_kwargs["residual_limit"] is None and "base_kappa" not in env_kwargs
    policy = load_residual_agent(out / "final_model.zip")
    assert policy.controller is None and policy.limit_v == 10.0


@pytest.mark.slow
def test_per_joint_run_trains_one_policy_for_the_three_joints(tmp_path):
    """``per_joint: true``: the saved agent takes 14 entries and gives one action; the loader
    wraps it back into an agent of the arm, which starts as ASTSMC (zeroed last layer).
    """
    from astsmc_gym.per_joint import JointSharedAgent

    out = tmp_path / "pj"
    argv = ["--algo", "sac", "--timesteps", "600", "--seed", "1", "--out", str(out), "--no-progress"]
    assert main([*argv, "--config", str(write_config(tmp_path / "pj.yml", per_joint=True))]) == 0
    assert yaml.safe_load((out / "config.yml").read_text())["per_joint"] is True
    model = load_sb3_policy(out / "final_model.zip")
    assert model.observation_space.shape == (14,) and model.action_space.shape == (1,)
    policy = load_residual_agent(out / "best_model.zip")
    assert isinstance(policy.agent, JointSharedAgent)
    curve = json.loads((out / "validation.json").read_text())["curve"]
    suite = load_suite(VALIDATION_SUITE).head(2)
    kappa = yaml.safe_load((out / "config.yml").read_text())["env_kwargs"].get("base_kappa")
    astsmc = float(metrics.rms_score(rollout(astsmc_base(1e-3, kappa), suite.scenario, suite.seeds).error).mean())
    assert curve[0]["rms_deg"] == pytest.approx(astsmc, rel=1e-12)
    assert curve[-1]["timesteps"] >= 600 and len(curve) >= 2
    r = rollout(policy, "randomized", [3])
    assert np.all(np.isfinite(r.u)) and r.u.shape == (1, 10_000, 3)


@pytest.mark.slow
def test_observer_run_with_a_decaying_learning_rate(tmp_path):
    """``observer: true`` trains on 16 entries per joint, and the loader rebuilds the observer;
    ``learning_rate: lin_X`` falls linearly from X to 0 (the zoo's schedule), saved with the model.
    """
    out = tmp_path / "obs"
    cfg = write_config(tmp_path / "o.yml", env_kwargs={"observer": True}, learning_rate="lin_0.001")
    assert main(["--timesteps", "300", "--out", str(out), "--config", str(cfg), "--no-progress"]) == 0
    from stable_baselines3 import SAC

    model = SAC.load(out / "final_model.zip", device="cpu")  # the schedule as a resume gets it
    assert model.observation_space.shape == (16,)
    assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    assert model.actor.optimizer.param_groups[0]["lr"] < 1e-4  # it fell over the run
    policy = load_residual_agent(out / "final_model.zip")
    assert policy.observer and policy.agent.predict(np.zeros((2, 39), np.float32))[0].shape == (2, 3)
    r = rollout(policy, "randomized", [3])
    assert np.all(np.isfinite(r.u))


@pytest.mark.slow
def test_bad_schedule_and_bad_env_kwargs_in_a_models_config(tmp_path, smoke, capsys):
    import shutil

    bad = write_config(tmp_path / "bad.yml", learning_rate="exp_0.1")
    assert main(["--out", str(tmp_path / "b"), "--config", str(bad), "--no-progress"]) == 2
    err = capsys.readouterr().err  # the schema (astsmc_train.config) names the key and the value
    assert "learning_rate" in err and "'exp_0.1'" in err and err.count("\n") == 1
    assert not (tmp_path / "b").exists()  # refused before the run's folder was written
    many = write_config(tmp_path / "many.yml", eval_episodes=10_000)
    assert main(["--out", str(tmp_path / "c"), "--config", str(many), "--no-progress"]) == 2
    err = capsys.readouterr().err  # the validation suite has 100 episodes
    assert "eval_episodes" in err and "100" in err and "10000" in err and not (tmp_path / "c").exists()
    model = tmp_path / "m"
    model.mkdir()
    shutil.copy(smoke / "best_model.zip", model / "best_model.zip")
    (model / "config.yml").write_text(yaml.safe_dump({"env_kwargs": {"observer": "yes"}}))
    with pytest.raises(ValueError, match=r"config\.yml's env_kwargs: observer: expected True or False, got 'yes'"):
        load_residual_agent(model / "best_model.zip")


def test_warmup_actions_are_small_not_uniform():
    import gymnasium as gym

    import astsmc_gym  # noqa: F401
    from astsmc_train.algorithms import ResidualSAC

    model = ResidualSAC("MlpPolicy", gym.make("ThreeDofArmResidual-v0"), learning_starts=1000, seed=0, device="cpu")
    model.warmup_std = 0.1
    actions = np.array([model._sample_action(1000, None, 1)[0][0] for _ in range(500)])
    assert abs(actions.mean()) < 0.02 and 0.08 < actions.std() < 0.12  # uniform on [-1, 1] would have std 0.58


def sidecars(folder: Path) -> list[int]:
    """The steps of the complete checkpoints in ``folder``, oldest first."""
    return sorted(int(p.name.split("_")[1]) for p in folder.glob("model_*_steps.json"))


def without_wall_times(meta: dict) -> dict:
    """A sidecar or ``validation.json`` without its wall-clock entries (validation points'
    ``wall_time_s``, the monitor's episode times ``t``): what must match bit for bit.
    """
    meta = json.loads(json.dumps(meta))
    state = meta.get("validation", meta)
    for point in [*state["curve"], *([state["best"]] if state["best"] else [])]:
        point.pop("wall_time_s")
    for info in meta.get("ep_info_buffer", []):
        info.pop("t")
    return meta


def assert_same_run(a: Path, b: Path) -> None:
    """Runs ``a`` and ``b`` ended bit for bit alike: the final policy's every tensor, the
    validation curve, and the last checkpoint's replay buffer, env record, random states and
    counters.
    """
    import torch

    pa, pb = (load_sb3_policy(run / "final_model.zip").policy.state_dict() for run in (a, b))
    assert pa.keys() == pb.keys()
    assert [k for k in pa if not torch.equal(pa[k], pb[k])] == []
    va, vb = (json.loads((run / "validation.json").read_text()) for run in (a, b))
    assert without_wall_times(va) == without_wall_times(vb)
    last = sidecars(a / "checkpoints")[-1]
    assert sidecars(b / "checkpoints")[-1] == last
    for name in (f"model_replay_buffer_{last}_steps.npz", f"model_state_{last}_steps.npz"):
        if (a / "checkpoints" / name).exists() or (b / "checkpoints" / name).exists():
            with np.load(a / "checkpoints" / name) as x, np.load(b / "checkpoints" / name) as y:
                assert x.files == y.files
                for k in x.files:
                    assert x[k].dtype == y[k].dtype and x[k].tobytes() == y[k].tobytes(), (name, k)
    ma, mb = (json.loads((run / "checkpoints" / f"model_{last}_steps.json").read_text()) for run in (a, b))
    assert without_wall_times(ma) == without_wall_times(mb)


def killed_after(run: Path, steps: int, into: Path) -> Path:
    """A copy of the finished ``run`` as a kill just after its checkpoint at ``steps`` leaves
    it: no final model, the later checkpoints without their sidecars, the later validation
    points and best model still there (the resume sets them back).
    """
    import shutil

    shutil.copytree(run, into)
    (into / "final_model.zip").unlink()
    for later in [s for s in sidecars(into / "checkpoints") if s > steps]:
        (into / "checkpoints" / f"model_{later}_steps.json").unlink()
    return into


@pytest.mark.slow
@pytest.mark.parametrize(
    ("algo", "extra", "budget", "middle"),
    [
        # per-joint SAC (sac.yml): 12 timesteps a decision; learning starts at 120, checkpoints every 240
        ("sac", {"learning_starts": 120, "checkpoint_freq": 240, "eval_freq": 240}, 720, 240),
        # the same with the asymmetric critic (astsmc_train.asymmetric): privileged entries in the buffer
        (
            "sac",
            {"learning_starts": 120, "checkpoint_freq": 240, "eval_freq": 240, "privileged_critic": True},
            720,
            240,
        ),
        # TD3 (td3.yml: normal action noise, from numpy's global generator) on 4 episodes
        ("td3", {"learning_starts": 40, "checkpoint_freq": 120, "eval_freq": 120}, 360, 120),
        # PPO on 4 episodes: rollouts of 4 x 32 steps, checkpoints every 256
        (
            "ppo",
            {"n_steps": 32, "batch_size": 64, "n_epochs": 2, "checkpoint_freq": 256, "eval_freq": 256},
            768,
            256,
        ),
    ],
)
def test_a_resumed_run_ends_bit_for_bit_as_the_uninterrupted_one(tmp_path, algo, extra, budget, middle, capsys):
    """2N steps uninterrupted, and N steps, a kill after the checkpoint at N, and --resume to
    2N: the same policy, validation curve, replay buffer, env record and random states.
    """
    cfg = tmp_path / "c.yml"
    cfg.write_text(
        yaml.safe_dump({k: v for k, v in {**TINY, **extra}.items() if algo != "ppo" or k != "learning_starts"})
    )
    a = tmp_path / "a"
    argv = ["--algo", algo, "--timesteps", str(budget), "--seed", "2", "--config", str(cfg), "--no-progress"]
    assert main([*argv, "--out", str(a)]) == 0
    assert middle in sidecars(a / "checkpoints") and sidecars(a / "checkpoints")[-1] == budget
    b = killed_after(a, middle, tmp_path / "b")
    capsys.readouterr()
    assert main(["--out", str(b), "--resume", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert f"resuming from model_{middle}_steps at {middle} steps" in err and "not bit for bit" not in err
    assert_same_run(a, b)


@pytest.mark.slow
def test_resume_after_sigkill_continues_from_the_last_checkpoint(tmp_path):
    """A real ``python -m astsmc_train`` killed with SIGKILL after its first checkpoint, then
    ``--resume``: it ends bit for bit as the same command run without interruption.
    """
    out = tmp_path / "run"
    cfg = write_config(tmp_path / "c.yml", checkpoint_freq=120, eval_freq=600)
    argv = ["-m", "astsmc_train", "--algo", "sac", "--timesteps", "1800", "--config", str(cfg), "--no-progress"]
    cmd = [sys.executable, *argv, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.time() + 300
        while time.time() < deadline and not sidecars(out / "checkpoints"):
            time.sleep(0.1)
        time.sleep(0.5)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "final_model.zip").exists(), "killed too late: the run had finished"
    done = sidecars(out / "checkpoints")
    assert done, "no checkpoint before the kill"
    res = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert f"resuming from model_{done[-1]}_steps" in res.stderr and "not bit for bit" not in res.stderr
    reference = tmp_path / "reference"
    res = subprocess.run([sys.executable, *argv, "--out", str(reference)], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert load_sb3_policy(out / "final_model.zip").num_timesteps == 1800
    assert_same_run(out, reference)


@pytest.mark.parametrize(("per_joint", "privileged"), [(False, False), (True, False), (True, True), (False, True)])
def test_the_episode_record_replays_the_env_bit_for_bit(per_joint, privileged):
    """Episodes that fail at different times (pure RL pushed hard) with measurement noise: a
    fresh env, and one already used (as after a failed resume), put back by replaying the
    record at step 250, go on exactly as the original env, step by step.
    """
    from astsmc_baselines.residual import make_residual_vector_env
    from astsmc_train.vec_env import NativeVecEnv, PerJointVecEnv

    def make():
        venv = make_residual_vector_env(num_envs=5, base=False, decision_period=20, obs_noise=0.05)
        env = PerJointVecEnv(venv, privileged=privileged) if per_joint else NativeVecEnv(venv, privileged=privileged)
        env.seed(11)
        return env

    rng = np.random.default_rng(0)
    actions = np.clip(rng.normal(0.6, 0.5, size=(550, 5, 3)), -1, 1).astype(np.float32)
    shaped = actions.reshape(550, -1, 1) if per_joint else actions
    original = make()
    obs = original.reset()
    for a in shaped[:250]:
        obs, *_ = original.step(a)
    record = original.record()
    assert 0 < len(record.actions) < 250 and len(set(record.starts)) > 2  # staggered episodes, the log trimmed
    fresh, used = make(), make()
    used.reset()
    for a in shaped[:37]:
        used.step(-a)
    for env in (fresh, used):
        replayed, as_recorded = env.replay(record)
        assert as_recorded and replayed.tobytes() == obs.tobytes()

    def terminal(info):
        return info["terminal_observation"].tobytes() if "terminal_observation" in info else None

    ended = 0
    for a in shaped[250:]:
        (o, r, d, infos), *others = [env.step(a) for env in (original, fresh, used)]
        ended += int(d.sum())
        for o2, r2, d2, infos2 in others:
            assert o2.tobytes() == o.tobytes() and r2.tobytes() == r.tobytes() and (d2 == d).all()
            assert [terminal(i) for i in infos2] == [terminal(i) for i in infos]
    assert ended > 3
    last = original.record()
    for env in (fresh, used):
        mine = env.record()
        assert mine.actions.tobytes() == last.actions.tobytes() and (mine.starts == last.starts).all()
        assert mine.rngs == last.rngs
    wrong = record._replace(starts=np.zeros_like(record.starts))  # as if no episode had restarted
    assert make().replay(wrong)[1] is False


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--algo", "dqn"], "invalid choice"),
        (["--timesteps", "0"], "--timesteps"),
        (["--seed", "-1"], "--seed"),
    ],
)
def test_bad_arguments(argv, message, tmp_path, capsys):
    try:
        status = main([*argv, "--out", str(tmp_path / "o"), "--no-progress"])
    except SystemExit as e:  # argparse's own errors
        status = e.code
    assert status == 2 and message in capsys.readouterr().err


def test_bad_config_and_out_folders(tmp_path, capsys):
    bad = tmp_path / "bad.yml"
    bad.write_text("learning_rat: 0.1\n")
    assert main(["--out", str(tmp_path / "a"), "--config", str(bad), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "unknown key(s) ['learning_rat']" in err and "learning_rate" in err
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "something").write_text("keep me")
    assert main(["--out", str(taken), "--no-progress"]) == 2
    assert "already holds a run" in capsys.readouterr().err and (taken / "something").read_text() == "keep me"
    empty = tmp_path / "empty"
    assert main(["--out", str(empty), "--resume", "--no-progress"]) == 2
    assert "no run to resume" in capsys.readouterr().err


@pytest.mark.slow
def test_a_trained_agent_goes_on_the_leaderboard_by_path(smoke, tmp_path):
    from astsmc_eval import leaderboard

    suite = tmp_path / "short.yaml"
    suite.write_text("name: short\nscenario: randomized\noverrides: {duration: 0.5}\nseeds: [1000000, 1000001]\n")
    rows = leaderboard.run([f"residual:{smoke / 'best_model.zip'}", "astsmc"], [str(suite)], show_progress=False)
    assert {r["policy"] for r in rows} == {"run", "astsmc"}  # named after its folder
    assert all(np.isfinite(r["rms_mean_deg"]) for r in rows)


@pytest.mark.slow
def test_a_residual_model_without_its_config_is_refused(smoke, tmp_path):
    import shutil

    from astsmc_eval.policies import make_policy

    lonely = tmp_path / "lonely.zip"
    shutil.copy(smoke / "best_model.zip", lonely)
    with pytest.raises(ValueError, match=r"no config\.yml beside it"):
        make_policy(f"residual:{lonely}")


@pytest.mark.slow
def test_training_figures(smoke, tmp_path):
    from astsmc_eval.analysis.training_figures import main as figures

    figures([str(smoke), "--out", str(tmp_path)])
    for name in ("learning_curve.png", "tracking_residual-randomized-test.png", "tracking_residual-realistic-test.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    from astsmc_eval.analysis.training_figures import validation_episodes

    assert validation_episodes(smoke).seeds == load_suite(VALIDATION_SUITE).head(2).seeds  # the run's eval_episodes


@pytest.mark.slow
def test_resume_skips_a_checkpoint_cut_by_the_kill(smoke, tmp_path, capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(smoke, run)
    buffers = sorted(
        (run / "checkpoints").glob("model_replay_buffer_*_steps.npz"), key=lambda p: int(p.name.split("_")[3])
    )
    assert len(buffers) >= 2
    newest = buffers[-1]
    newest.write_bytes(newest.read_bytes()[: len(newest.read_bytes()) // 2])  # as a SIGKILL mid-write leaves it
    config = yaml.safe_load((run / "config.yml").read_text())
    config["n_timesteps"] += 200
    (run / "config.yml").write_text(yaml.safe_dump(config))
    (run / "final_model.zip").unlink()  # as if killed before the end
    assert main(["--out", str(run), "--resume", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert f"skipping checkpoint {newest.name.replace('_replay_buffer', '').replace('.npz', '')}: " in err
    assert "resuming from " + buffers[-2].name.replace("_replay_buffer", "").replace(".npz", "") in err


def shipped_members(path):
    """The model files of a shipped model: its zip, or its ensemble's members."""
    from astsmc_eval.ensemble import read_manifest

    return read_manifest(path) if path.name == "ensemble.yml" else [path]


def test_shipped_models_load_and_act():
    import gymnasium as gym

    import astsmc_gym  # noqa: F401
    from astsmc_eval.policies import make_policy, shipped_models

    assert {"residual-sac", "sac-pure"} <= set(shipped_models())
    from astsmc_baselines.smc import KAPPA_RAD

    residual, pure = make_policy("residual-sac"), make_policy("sac-pure")
    assert residual.controller.kappa.tolist() == [KAPPA_RAD] * 3 and residual.limit_v == 10.0
    assert pure.controller is None and pure.limit_v == 10.0
    for name, path in shipped_models().items():
        for member in shipped_members(path):
            for f in ("config.yml", "command.txt", "validation.json"):
                assert (member.parent / f).exists(), (name, member, f)
        policy = make_policy(name)
        env = gym.make("ThreeDofArm-v0")
        obs, _ = env.reset(seed=1_000_000)
        action, _ = policy.predict(obs)  # the command before saturation (ASTSMC's + the residual)
        assert action.shape == (3,) and np.all(np.isfinite(action))
        *_, info = env.step(action)
        assert np.all(np.abs(info["u"]) <= 10.0)


def test_the_shipped_models_configs_are_what_the_documented_commands_resolve():
    """``astsmc-train --algo sac`` (and with ``--no-base``) on ``sac.yml``'s defaults repeats
    the shipped runs: their saved configs equal the resolved hyperparameters.
    """
    from astsmc_eval.policies import shipped_models
    from astsmc_train.cli import load_hyperparams

    residual = load_hyperparams("sac")
    pure = dict(residual)
    kept = {k: v for k, v in residual["env_kwargs"].items() if k != "base_kappa"}
    pure["env_kwargs"] = {**kept, "base": False, "residual_limit": None}
    expected = {"residual-sac": residual, "sac-pure": pure}
    for name, path in shipped_models().items():
        members = shipped_members(path)
        for member in members:
            assert yaml.safe_load((member.parent / "config.yml").read_text()) == expected[name], (name, member)
            command = (member.parent / "command.txt").read_text().split()
            assert command[:3] == ["astsmc-train", "--algo", "sac"] and ("--no-base" in command) == (name == "sac-pure")
        if path.name == "ensemble.yml":  # the ensemble's own command: one member per seed, same flags
            command = yaml.safe_load(path.read_text())["command"].split()
            seeds = yaml.safe_load(path.read_text())["seeds"]
            assert command[:3] == ["astsmc-train", "--algo", "sac"] and ("--no-base" in command) == (name == "sac-pure")
            assert command[command.index("--seeds") + 1 :][: len(seeds)] == [str(s) for s in seeds]
            assert [m.parent.name for m in members] == [f"seed_{s}" for s in seeds]


def test_the_best_within_budget_ranks_any_point_within_the_tv_budget_first(tmp_path):
    from astsmc_gym.residual_env import residual_settings
    from astsmc_train.callbacks import ValidationCallback

    suite = load_suite(SUITE_DIR / "realistic-validation.yaml")
    assert suite.tv_budget == 110.0
    settings = residual_settings()

    def point(rms, tv):
        return {"timesteps": 0, "rms_deg": rms, "tv_u": tv, "failure_rate": 0.0, "wall_time_s": 0.0}

    inside, outside, better_outside = point(1.2, 90.0), point(1.0, 150.0), point(0.8, 120.0)
    choose = ValidationCallback(suite, tmp_path, 10, settings, 1e-3, within_budget=True)
    plain = ValidationCallback(suite, tmp_path, 10, settings, 1e-3)
    assert choose.better(outside, None) and choose.better(better_outside, outside)
    assert choose.better(inside, better_outside)  # the first point within the budget wins
    assert not choose.better(better_outside, inside)  # and a lower RMS over it does not replace it
    assert choose.better(point(1.1, 110.0), inside)  # at the budget counts as within it
    assert not choose.better(point(1.1, float("nan")), inside)
    assert plain.better(better_outside, inside) and not plain.better(inside, better_outside)


def test_a_run_with_best_within_budget_keeps_the_best_point_by_that_rule(tmp_path):
    out = tmp_path / "run"
    cfg = write_config(
        tmp_path / "c.yml", eval_suite="realistic-validation", scenario="realistic", best_within_budget=True
    )
    argv = ["--algo", "sac", "--timesteps", "1200", "--seed", "1", "--out", str(out), "--config", str(cfg)]
    assert main([*argv, "--no-progress"]) == 0
    state = json.loads((out / "validation.json").read_text())
    assert len(state["curve"]) >= 3
    inside = [p for p in state["curve"] if p["tv_u"] <= 110.0]
    ranked = inside or state["curve"]
    assert state["best"] == min(ranked, key=lambda p: p["rms_deg"])
    assert yaml.safe_load((out / "config.yml").read_text())["best_within_budget"] is True


def test_reward_terms_splits_a_models_reward_and_its_error_term_is_the_metrics_square(capsys):
    from astsmc_eval.analysis import reward_terms as tool
    from astsmc_eval.policies import shipped_dir

    model = shipped_dir() / "residual-sac" / "seed_0" / "model.zip"
    t = tool.reward_terms(model, "realistic-validation", 1)
    assert t.decisions == 2000 and t.weights["rate"] == 8.0 and t.weights["command"] == 0.0
    assert sum(t.means.values()) == pytest.approx(t.reward, rel=1e-12)
    assert t.means["command"] == 0.0 and t.means["rate"] < 0 and t.means["l1"] < 0
    suite = load_suite(SUITE_DIR / "realistic-validation.yaml").head(1)
    r = rollout(load_residual_agent(model), suite.scenario, suite.seeds, **suite.env_settings)
    assert not r.failed.any()
    # the env's error term uses each period's error after the period, the rollout's before it
    assert t.means["error"] == pytest.approx(-np.mean((r.error / 10.0) ** 2), rel=1e-3)
    assert tool.main([str(model), "--episodes", "1"]) == 0
    rows = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines()[2:]}
    assert float(rows["reward"][1]) == pytest.approx(t.reward, abs=5e-6)
    assert float(rows["rate"][2]) == pytest.approx(t.means["rate"], abs=5e-6)
    assert tool.main(["nowhere.zip"]) == 2
    assert "nowhere.zip" in capsys.readouterr().err
    # what the agent did: no channel; the env's rate term also counts the first decision's step from 0 V
    a = t.actions
    assert a.factor_median is None and a.fast_share is None and (a.residual_v > 0).all()
    moved = a.step_v.sum() * (t.decisions - 1)
    charged = -t.means["rate"] * t.decisions * 10.0 / 8.0 * 3
    assert moved <= charged * (1 + 1e-9) and charged <= moved + 3 * 10.0


def test_reward_terms_report_a_constant_agents_residual_and_adaptation_exactly():
    from astsmc_eval.analysis import reward_terms as tool
    from astsmc_gym.residual_env import residual_settings

    settings = residual_settings(residual_limit=5.0, adaptation_range=1e4, decision_period=5)

    class Constant:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            a = np.array([0.2, -0.4, 0.6, -1.0, -0.2, 0.3], dtype=np.float32)
            return np.tile(a, (len(obs), 1)), None

    t = tool.agent_terms(Constant(), settings, "realistic-validation", 2)
    np.testing.assert_allclose(t.actions.residual_v, [1.0, 2.0, 3.0], rtol=1e-6)
    np.testing.assert_array_equal(t.actions.step_v, np.zeros(3))
    np.testing.assert_allclose(t.actions.factor_median, [1e-4, 1e4 ** np.float32(-0.2), 1.0], rtol=1e-6)
    np.testing.assert_array_equal(t.actions.fast_share, [0.0, 1.0, 1.0])  # 1e4^-0.2 = 0.158 > 0.1
    assert t.means["command"] == 0.0 and t.decisions == 2 * 2000
