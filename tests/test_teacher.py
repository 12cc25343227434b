"""The teacher's warm start (astsmc_train.teacher): labels are the probe's oracle residual as
actions, the clone imitates the teacher, the actor is held while the critic learns, and a
config names only a built-in teacher."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import astsmc_gym
from astsmc_baselines.smc import ASTSMC
from astsmc_eval.analysis.residual_probe import OracleResidual
from astsmc_eval.policies import make_policy
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.residual_env import residual_settings

pytest.importorskip("stable_baselines3")

from astsmc_train.algorithms import ResidualSAC
from astsmc_train.teacher import TeacherResidualPolicy, fit_actor, teacher_rollout, warm_start
from astsmc_train.vec_env import PerJointVecEnv

RID = astsmc_gym.RESIDUAL_ENV_ID
SEEDS = [11, 12, 13]
#: R = 4 and b_T = -0.5: the adaptation gain 2 * 4^-0.5 = 1 exactly
SETTINGS = residual_settings(decision_period=5, residual_limit=10.0, observer=True, adaptation_range=4.0)


class Zero:
    """An agent that always returns the zero action of the arm (6 entries)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros((np.asarray(obs).shape[0], 6), np.float32), None


@pytest.mark.parametrize("teacher", ["pid-tuned", "oracle"])
def test_the_teacher_acting_is_the_probes_oracle_residual_bit_for_bit(teacher):
    mine = TeacherResidualPolicy(make_policy(teacher), SETTINGS, teacher_adaptation=-0.5)
    probe = OracleResidual(make_policy(teacher), 10.0, 5, kappa=1.0)
    probe.privileged = teacher == "oracle"
    probe.set_episode_params = probe.target.set_episode_params if probe.privileged else None
    assert mine.privileged == probe.privileged
    a = rollout(mine, "realistic", SEEDS)
    b = rollout(probe, "realistic", SEEDS)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.error, b.error)


def test_labels_are_the_teachers_residual_and_b_at_every_decision():
    policy = TeacherResidualPolicy(make_policy("pid-tuned"), SETTINGS, teacher_adaptation=-0.5)
    r = rollout(policy, "realistic", SEEDS, record=True)
    rec = policy.labeller
    obs, labels = np.concatenate(rec.obs), np.concatenate(rec.labels)
    decisions = r.u.shape[1] // 5
    assert obs.shape == (len(SEEDS) * decisions, 39) and labels.shape == (len(SEEDS) * decisions, 6)
    np.testing.assert_array_equal(labels[:, 3:], -0.5)
    assert np.abs(labels[:, :3]).max() == 1.0  # the 10 V bound is reached, and clipped
    assert 0.05 < np.mean(np.abs(labels[:, :3])) < 0.9  # a real residual, not the bound everywhere


def test_an_agent_acting_is_labelled_by_the_teacher_but_acts_as_itself():
    labelled = TeacherResidualPolicy(make_policy("pid-tuned"), SETTINGS, -0.5, agent=Zero())
    a = rollout(labelled, "realistic", SEEDS)
    b = rollout(ASTSMC(), "realistic", SEEDS)
    np.testing.assert_array_equal(a.u, b.u)  # a zero action: Table 1's ASTSMC
    labels = np.concatenate(labelled.labeller.labels)
    assert np.abs(labels[:, :3]).mean() > 0.05  # the teacher would have corrected it


def _model(settings=SETTINGS, seed: int = 0) -> ResidualSAC:
    venv = gym.make_vec(
        RID, num_envs=2, vectorization_mode="vector_entry_point", scenario="realistic", **settings._asdict()
    )
    return ResidualSAC("MlpPolicy", PerJointVecEnv(venv), policy_kwargs={"net_arch": [64, 64]}, device="cpu", seed=seed)


def test_the_fit_lowers_the_error_to_the_teachers_actions():
    model = _model()
    rec = teacher_rollout("pid-tuned", SETTINGS, "realistic", [100], teacher_adaptation=-0.5)
    from astsmc_gym.per_joint import split_joints

    x = split_joints(rec.obs)
    y = rec.labels.reshape(-1, 2, 3).transpose(0, 2, 1).reshape(-1, 2)
    before = fit_actor(model, x, y, epochs=0, seed=0)
    after = fit_actor(model, x, y, epochs=5, seed=0)
    assert after < 0.5 * before, (before, after)


@pytest.fixture
def one_torch_thread():
    """Torch on one thread, as ``astsmc-train --threads 1`` runs, restored after the test: the
    fit's sums, and so the clone, differ with the thread count (a test that set it earlier
    changed this one's result).
    """
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_the_warm_started_clone_closes_a_third_of_the_gap_to_its_teacher(one_torch_thread):
    # sac-teacher.yml's channel: R = 1e8, the teacher at b = -0.5 (kappa = 2e-4). The share of
    # the gap between ASTSMC and the teacher that a clone of 8 episodes closes moves with the
    # model's seed and torch's thread count (it was once under half): the check asks for a third
    settings = SETTINGS._replace(adaptation_range=1e8)
    model = _model(settings)
    done, (x, y, x_next) = warm_start(
        model, "pid-tuned", settings, "realistic", member=0, episodes=8, epochs=10, dagger_rounds=1, per_joint=True,
        teacher_adaptation=-0.5, suite="realistic-test", initial_std=0.1,
    )  # fmt: skip
    held = list(range(800_016, 800_024))  # the block after the first rollout's and the round's: no fit saw it
    astsmc = rollout(ASTSMC(), "realistic", held)
    base = float(metrics.rms_score(astsmc.error).mean())
    assert done.base_rms == base and done.base_tv == float(metrics.tv_rate(astsmc.u, astsmc.dt).mean())
    assert done.samples == 2 * 8 * 2000 * 3 == len(x) == len(y) and len(done.rounds_rms) == 1
    assert x.shape[1] == 16 and y.shape[1] == 2 and x.dtype == y.dtype == np.float32
    assert x_next.shape == x.shape and x_next.dtype == np.float32
    # the next decision's observation row by row: decisions are rows of 8 episodes, 3 joints each
    np.testing.assert_array_equal(x_next[:24], x[24:48])
    # on the same episodes ASTSMC is far behind the teacher, and the clone closes a third of the gap
    assert done.teacher_rms < 0.5 * base, (done, base)
    assert done.clone_rms < base - (base - done.teacher_rms) / 3, (done, base)
    std = np.exp(model.actor.log_std.bias.detach().numpy())
    np.testing.assert_allclose(std, 0.1, rtol=1e-6)


def test_the_warm_start_is_deterministic():
    runs = []
    for _ in range(2):
        model = _model()
        warm_start(model, "pid-tuned", SETTINGS, "realistic", 0, 2, 2, 0, True, -0.5)
        runs.append([p.detach().numpy().copy() for p in model.actor.parameters()])
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_actor_is_held_during_the_delay_while_the_critic_learns():
    model = _model()
    model.learning_starts = 0
    model.actor_delay = 10**9
    model.learn(200)
    actor = [p.detach().clone() for p in model.actor.parameters()]
    critic = [p.detach().clone() for p in model.critic.parameters()]
    model.learn(200, reset_num_timesteps=False)
    assert all(np.array_equal(a, p.detach()) for a, p in zip(actor, model.actor.parameters(), strict=True))
    assert not all(np.array_equal(c, p.detach()) for c, p in zip(critic, model.critic.parameters(), strict=True))
    assert all(p.requires_grad for p in model.actor.parameters())  # given back after each train()
    model.actor_delay = 0
    model.learn(200, reset_num_timesteps=False)
    assert not all(np.array_equal(a, p.detach()) for a, p in zip(actor, model.actor.parameters(), strict=True))


def test_a_warm_started_model_acts_with_its_own_policy_during_learning_starts():
    import torch as th

    model = _model()
    model.warm_started = True
    model._last_obs = model.env.reset()
    th.manual_seed(3)
    action, _ = model._sample_action(learning_starts=10**6, n_envs=model.env.num_envs)
    th.manual_seed(3)
    expected, _ = model.predict(model._last_obs, deterministic=False)
    np.testing.assert_array_equal(action, expected)  # the policy's own draw, not the warm-up's
    assert not np.allclose(action, np.clip(action, -0.3, 0.3))  # nor small draws about 0


@pytest.mark.parametrize(
    ("extra", "algo", "match"),
    [
        ({"teacher": "my_module:Evil"}, "sac", r"teacher: expected a built-in policy, one of \[.*'pid-tuned'"),
        ({"teacher": "pid-tuned"}, "td3", "teacher: the warm start is for SAC, not TD3"),
        ({"bc_epochs": 5}, "sac", "bc_epochs: a warm-start setting, it needs a teacher"),
        ({"teacher": "pid-tuned", "dagger_rounds": 11}, "sac", "dagger_rounds"),
        ({"teacher": "pid-tuned", "env_kwargs": {"base": False}}, "sac", "teacher: needs a residual on the ASTSMC"),
        ({"teacher": "pid-tuned", "env_kwargs": {"residual_power": 2.0}}, "sac", "residual_power=2.0"),
        ({"teacher": "pid-tuned", "bc_smoothing": 11.0}, "sac", "bc_smoothing"),
        ({"teacher": "pid-tuned", "bc_weight": -1.0}, "sac", "bc_weight"),
    ],
)
def test_bad_teacher_settings_are_one_line_errors(extra, algo, match):
    from astsmc_train.cli import check_params, load_hyperparams

    params = {**load_hyperparams(algo), **extra}
    with pytest.raises(ValueError, match=match) as e:
        check_params(params, algo, "cfg")
    assert "\n" not in str(e.value)


def test_the_shipped_teacher_config_builds_a_warm_started_sac(tmp_path):
    from astsmc_train.cli import build, check_params, load_hyperparams

    config = Path(__file__).parents[1] / "train" / "hyperparams" / "sac-teacher.yml"
    params = check_params(load_hyperparams("sac", config), "sac", "cfg")
    assert params["teacher"] == "pid-tuned"
    built = build(argparse.Namespace(algo="sac", seed=0, threads=1), params, tmp_path)
    assert built.warm_start is not None
    assert built.model.warm_started and built.model.actor_delay == params["actor_delay"]


@pytest.mark.slow
@pytest.mark.parametrize(("smooth", "privileged"), [(False, False), (True, True)])  # CI's time: two runs
def test_a_warm_started_run_starts_near_its_teacher_and_resumes_bit_for_bit(tmp_path, capsys, smooth, privileged):
    """A tiny run from sac-teacher.yml with the anchor: the clone's first validation point is
    far below ASTSMC's, and a run killed after its first checkpoint resumes (without a second
    warm start, the anchor read back from its file) to the uninterrupted run's end bit for bit.
    With the smooth anchor (its temporal term), an anchor file without next_obs (written before
    it had one) is a one-line error on resume. The smooth run also has the asymmetric critic:
    the same holds, and the clone the run hands out takes the observation alone (16 entries
    with the observer).
    """
    import yaml
    from test_train import assert_same_run, killed_after, sidecars

    from astsmc_eval.tune import load_suites
    from astsmc_train.cli import main

    config = Path(__file__).parents[1] / "train" / "hyperparams" / "sac-teacher.yml"
    tiny = {
        **yaml.safe_load(config.read_text()),
        **{"n_envs": 4, "batch_size": 64, "policy_kwargs": {"net_arch": [64, 64]}, "eval_episodes": 2},
        **{"teacher_episodes": 4, "bc_epochs": 10, "dagger_rounds": 0, "actor_delay": 240, "bc_weight": 1.0},
        **{"learning_starts": 0, "eval_freq": 240, "checkpoint_freq": 240},
        **({"anchor_smoothness": True, "bc_temporal": 10.0} if smooth else {}),
        **({"privileged_critic": True} if privileged else {}),
    }
    cfg = tmp_path / "c.yml"
    cfg.write_text(yaml.safe_dump(tiny))
    a = tmp_path / "a"
    # one torch thread a run: CI runs the slow set on 2 cores with 2 pytest workers
    argv = ["--algo", "sac", "--timesteps", "720", "--seed", "0", "--config", str(cfg), "--no-progress"]
    argv += ["--threads", "1"]
    assert main([*argv, "--out", str(a)]) == 0
    assert "warm start: 24000 samples of the teacher cloned" in capsys.readouterr().err
    done = json.loads((a / "warm_start.json").read_text())
    curve = json.loads((a / "validation.json").read_text())["curve"]
    (suite,) = load_suites(["realistic-validation"], 2)
    base = float(metrics.rms_score(rollout(ASTSMC(), suite.scenario, suite.seeds, **suite.env_settings).error).mean())
    assert curve[0]["rms_deg"] < 0.6 * base, (curve[0], base, done)
    best = json.loads((a / "validation.json").read_text())["best"]  # what best_model.zip scored
    assert best["rms_deg"] < 0.6 * base, (best, base)  # a short run improves on Table 1's ASTSMC by 40 %
    if privileged:
        from astsmc_eval.models import load_sb3_policy

        assert load_sb3_policy(a / "best_model.zip").observation_space.shape == (16,)
    b = killed_after(a, 240, tmp_path / "b")
    assert main(["--out", str(b), "--resume", "--no-progress", "--threads", "1"]) == 0
    err = capsys.readouterr().err
    assert "resuming from model_240_steps" in err and "warm start" not in err
    assert sidecars(b / "checkpoints")[-1] == 720
    assert_same_run(a, b)
    if smooth:
        c = killed_after(a, 240, tmp_path / "c")
        with np.load(c / "warm_start_data.npz") as npz:
            old = {k: npz[k] for k in ("obs", "labels")}
        with open(c / "warm_start_data.npz", "wb") as f:
            np.savez(f, **old)
        before = {p.relative_to(c): p.read_bytes() for p in c.rglob("*") if p.is_file()}
        assert main(["--out", str(c), "--resume", "--no-progress"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "no next_obs" in err[0] and "warm_start_data.npz" in err[0]
        assert {p.relative_to(c): p.read_bytes() for p in c.rglob("*") if p.is_file()} == before  # nothing lost


def test_the_anchor_pulls_the_actor_to_the_labels_after_the_delay_only():
    model = _model()
    model.learning_starts = 0
    rng = np.random.default_rng(0)
    x = rng.normal(0, 1, (512, model.observation_space.shape[0])).astype(np.float32)
    y = np.tile(np.float32([0.5, -0.5]), (512, 1))
    model.set_anchor(x, y, weight=100.0)
    model.actor_delay = 10**9
    error = lambda: float(np.mean((model.predict(x, deterministic=True)[0] - y) ** 2))  # noqa: E731
    model.learn(120)
    held = error()
    model.actor_delay = 0
    model.learn(600, reset_num_timesteps=False)
    assert error() < 0.2 * held, (held, error())


def test_the_anchors_temporal_term_keeps_the_actor_smooth_along_the_labels_sequence():
    """Labels that flip sign every decision: the plain anchor pulls the actor onto the flips,
    the anchor with the fit's temporal term keeps its consecutive actions close.
    """
    changes = {}
    for temporal in (0.0, 30.0):
        model = _model()
        model.learning_starts = 0
        rng = np.random.default_rng(0)
        # the observation alternates between two regions, the labels with it
        sign = np.where(np.arange(513) % 2 == 0, 1.0, -1.0)[:, None]
        walk = (sign + rng.normal(0, 0.1, (513, model.observation_space.shape[0]))).astype(np.float32)
        x, x_next = walk[:-1], walk[1:]
        y = (0.5 * sign[:-1] * np.ones((1, 2))).astype(np.float32)
        model.set_anchor(x, y, 100.0, x_next if temporal else None, 0.0, temporal)
        model.actor_delay = 0
        model.learn(600)
        a = model.predict(walk, deterministic=True)[0]
        changes[temporal] = float(np.mean(np.abs(np.diff(a, axis=0))))
    assert changes[0.0] > 0.5 and changes[30.0] < 0.3 * changes[0.0], changes
    with pytest.raises(ValueError, match="needs next_obs"):
        model.set_anchor(x, y, 100.0, None, 0.0, 1.0)


def _anchor_file(tmp_path, **arrays):
    path = tmp_path / f"anchor_{len(list(tmp_path.iterdir()))}.npz"
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def test_a_bad_anchor_file_is_a_one_line_error_and_runs_nothing(tmp_path):
    from astsmc_train.checkpoints import read_anchor

    good = {"obs": np.zeros((4, 16), np.float32), "labels": np.zeros((4, 2), np.float32)}
    obs, labels, following = read_anchor(_anchor_file(tmp_path, **good), 16)
    assert obs.shape == (4, 16) and labels.shape == (4, 2) and following is None  # a file of before next_obs
    nxt = read_anchor(_anchor_file(tmp_path, **good, next_obs=np.ones((4, 16), np.float32)), 16)[2]
    np.testing.assert_array_equal(nxt, np.ones((4, 16), np.float32))
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04 not a zip")
    one = tmp_path / "one.npz"
    np.save(one.with_suffix(".npy"), np.zeros(3))
    one.with_suffix(".npy").rename(one)
    cases = [
        (tmp_path / "missing.npz", "missing"),
        (junk, "not a numpy .npz file"),
        (one, "got one array"),
        (_anchor_file(tmp_path, obs=good["obs"]), r"expected the arrays obs, labels and next_obs, got \['obs'\]"),
        (_anchor_file(tmp_path, **good, next_obs=np.zeros((3, 16), np.float32)), "next_obs of obs's shape"),
        (_anchor_file(tmp_path, **good, next_obs=np.full((4, 16), np.inf, np.float32)), "NaN or inf"),
        (_anchor_file(tmp_path, obs=np.zeros((4, 16)), labels=good["labels"]), "obs: expected float32"),
        (_anchor_file(tmp_path, obs=np.zeros((4, 14), np.float32), labels=good["labels"]), r"expected obs \(m, 16\)"),
        (_anchor_file(tmp_path, obs=np.full((4, 16), np.nan, np.float32), labels=good["labels"]), "NaN or inf"),
        (_anchor_file(tmp_path, obs=np.array([{"x": 1}] * 4, dtype=object), labels=good["labels"]), "obs"),
    ]
    for path, match in cases:
        with pytest.raises(ValueError, match=match) as e:
            read_anchor(path, 16)
        assert "\n" not in str(e.value) and "anchor file" in str(e.value)


def test_the_smoothness_term_makes_the_clone_less_sensitive_to_noise_in_its_input():
    rng = np.random.default_rng(0)
    x = rng.normal(0, 1, (1024, 16)).astype(np.float32)
    y = np.tanh(np.stack([np.sin(5 * x[:, 0]), 0.5 * np.cos(5 * x[:, 1])], axis=1)).astype(np.float32)  # steep labels
    eps = rng.normal(0, 0.2, x.shape).astype(np.float32)

    def sensitivity(smoothing: float) -> float:
        model = _model()
        fit_actor(model, x, y, epochs=400, seed=0, smoothing=smoothing)
        a = model.predict(x, deterministic=True)[0]
        return float(np.mean((model.predict(x + eps, deterministic=True)[0] - a) ** 2))

    plain, smooth = sensitivity(0.0), sensitivity(0.5)
    assert smooth < 0.5 * plain, (plain, smooth)


def test_the_clone_tool_prints_the_warm_starts_summary(tmp_path, capsys):
    from astsmc_train.clone import main

    config = Path(__file__).parents[1] / "train" / "hyperparams" / "sac-teacher.yml"
    save = tmp_path / "clone.zip"
    argv = ["--config", str(config), "--episodes", "2", "--epochs", "1", "--rounds", "0", "--save", str(save)]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["samples"] == 2 * 2000 * 3 and summary["rounds_rms"] == [] and save.is_file()
    assert summary["teacher_rms"] > 0 and summary["clone_rms"] > 0
    assert summary["teacher_tv"] > 0 and summary["clone_tv"] > 0
    # the saved clone scores as residual:PATH: its resolved config (the flags applied) is beside it
    from astsmc_eval.policies import load_residual_member

    cfg = yaml.safe_load((tmp_path / "config.yml").read_text())
    assert cfg["teacher"] == "pid-tuned" and cfg["teacher_episodes"] == 2 and cfg["dagger_rounds"] == 0
    agent, settings, per_joint = load_residual_member(save)
    assert per_joint and settings.adaptation_range == cfg["env_kwargs"]["adaptation_range"]
    action, _ = agent.predict(np.zeros((4, agent.observation_space.shape[0]), dtype=np.float32), deterministic=True)
    assert action.shape == (4, 2)


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--smoothing", "nan"], "--smoothing: expected a number from 0 to 10, got 'nan'"),
        (["--rounds", "11"], "--rounds"),
        (["--episodes", "0"], "--episodes: expected a positive integer"),
    ],
)
def test_the_clone_tool_refuses_bad_flags_in_one_line(argv, match, capsys):
    from astsmc_train.clone import main

    config = Path(__file__).parents[1] / "train" / "hyperparams" / "sac-teacher.yml"
    assert main(["--config", str(config), *argv]) == 2
    err = capsys.readouterr().err
    assert re.search(match, err) and err.count("\n") == 1, err


def test_the_clone_tool_refuses_a_config_without_a_teacher(tmp_path, capsys):
    from astsmc_train.clone import main

    plain = tmp_path / "plain.yml"
    plain.write_text("n_timesteps: 1000\n")
    assert main(["--config", str(plain)]) != 0
    err = capsys.readouterr().err
    assert "names no teacher" in err and err.count("\n") == 1, err


def test_the_next_observation_is_the_same_episodes_at_its_next_decision():
    rec = teacher_rollout("pid-tuned", SETTINGS, "realistic", [100, 101, 102], teacher_adaptation=-0.5)
    n = 3
    np.testing.assert_array_equal(rec.next_obs[:-n], rec.obs[n:])
    np.testing.assert_array_equal(rec.next_obs[-n:], rec.obs[-n:])  # an episode's last decision: its own
    assert len(rec.obs) == n * 2000


def test_the_temporal_term_makes_consecutive_actions_of_the_clone_closer():
    rng = np.random.default_rng(1)
    x = rng.normal(0, 1, (1024, 16)).astype(np.float32)
    x_next = (x + rng.normal(0, 0.1, x.shape)).astype(np.float32)
    y = np.tanh(rng.normal(0, 1, (1024, 2))).astype(np.float32)  # labels unrelated to the small step o -> o'

    def step(temporal: float) -> float:
        model = _model()
        fit_actor(model, x, y, epochs=200, seed=0, next_obs=x_next, temporal=temporal)
        return float(
            np.mean((model.predict(x_next, deterministic=True)[0] - model.predict(x, deterministic=True)[0]) ** 2)
        )

    assert step(10.0) < 0.5 * step(0.0)
