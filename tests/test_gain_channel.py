"""The residual env's gain channel (``gain_range`` G > 1): the action's last channel g scales the
base ASTSMC's slope n and super-twisting gains mu, eta by G^g for the decision; zero is Table 1's
ASTSMC, a constant g an ASTSMC built with the scaled gains."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from test_adaptation_channel import Constant, LinearAgent, traces

import astsmc_gym
from astsmc_baselines.residual import astsmc_base
from astsmc_baselines.smc import ASTSMC, ASTSMC_GAINS
from astsmc_gym.evaluation import rollout
from astsmc_gym.residual import ResidualAgentPolicy, action_channels, split_action

RID = astsmc_gym.RESIDUAL_ENV_ID
N, MU, ETA = (np.asarray(ASTSMC_GAINS[k], dtype=np.float64) * np.ones(3) for k in ("n", "mu", "eta"))


def test_zero_action_with_the_gain_channel_is_table_1_astsmc_bit_for_bit():
    env = gym.make(RID, scenario="realistic", gain_range=8.0, adaptation_range=100.0)
    assert env.action_space.shape == (9,)  # a, b, g
    err, u, _ = traces(env, 5, Constant(np.zeros(9)))
    ref = rollout(ASTSMC(), "realistic", [5])
    np.testing.assert_array_equal(err, ref.error)
    np.testing.assert_array_equal(u, ref.u)


@pytest.mark.parametrize("g", [-1.0, -0.5, 0.5, 1.0])
def test_a_constant_gain_action_is_the_astsmc_with_scaled_gains_bit_for_bit(g):
    # G = 4: G^g is exact in binary for these g, and so are the scaled gains
    env = gym.make(RID, scenario="randomized", gain_range=4.0)
    assert env.action_space.shape == (6,)  # a, g
    err, u, _ = traces(env, 2, Constant([0, 0, 0, g, g, g]))
    scale = 4.0**g
    ref = rollout(ASTSMC(n=N * scale, mu=MU * scale, eta=ETA * scale), "randomized", [2])
    np.testing.assert_array_equal(err, ref.error)
    np.testing.assert_array_equal(u, ref.u)
    assert not np.array_equal(u, rollout(ASTSMC(), "randomized", [2]).u)  # the gains reached the command


def test_the_channels_split_in_order_voltage_adaptation_gain():
    action = np.array([[0.1, 0.2, 0.3, -1.0, 0.0, 1.0, -1.0, 0.0, 0.5]])
    parts = split_action(action, 100.0, 4.0)
    np.testing.assert_array_equal(parts.a, action[:, :3])
    np.testing.assert_array_equal(parts.kappa, [[0.01, 1.0, 1.0]])  # R^min(b, 0): never faster
    np.testing.assert_array_equal(parts.gains, [[0.25, 1.0, 2.0]])  # G^g: both ways
    only_gain = split_action(action[:, :6], 1.0, 4.0)
    assert only_gain.kappa is None
    np.testing.assert_array_equal(only_gain.gains, [[0.25, 1.0, 4.0]])
    assert [action_channels(r, g) for r, g in ((1, 1), (10, 1), (1, 10), (10, 10))] == [1, 2, 2, 3]


def test_the_agent_with_the_gain_channel_acts_on_the_base_env_as_in_the_residual_env():
    agent = LinearAgent(seed=4, outputs=9)
    settings = {"adaptation_range": 100.0, "gain_range": 8.0, "residual_limit": 2.0, "decision_period": 5}
    env = gym.make(RID, scenario="realistic", obs_noise=(0.01, 0.5), **settings)
    err, u, _ = traces(env, 7, agent)
    policy = ResidualAgentPolicy(agent, base_factory=astsmc_base, **settings)
    via_base = rollout(policy, "realistic", [7], obs_noise=(0.01, 0.5))
    np.testing.assert_array_equal(err, via_base.error)
    np.testing.assert_array_equal(u, via_base.u)
    # the gain channel reached the command: with g = 0 the same other channels give another run
    no_gain = LinearAgent(seed=4, outputs=9)
    no_gain.w[6:] = 0.0
    other = rollout(ResidualAgentPolicy(no_gain, base_factory=astsmc_base, **settings), "realistic", [7])
    assert not np.array_equal(u, other.u)


def test_the_env_reports_the_gain_scale_it_applied():
    env = gym.make(RID, gain_range=9.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0, 0, 0, 0.5, -0.5, 0.0], np.float32))
    np.testing.assert_allclose(info["gain_scale"], [3.0, 1.0 / 3.0, 1.0], rtol=1e-6)


def test_checkers_are_clean_with_the_gain_channel():
    env = gym.make(RID, gain_range=10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gain_range": 0.5}, r"gain_range: expected a number in \[1, 1000\].*got 0.5"),
        ({"gain_range": float("nan")}, "gain_range: expected"),
        ({"gain_range": "wide"}, "gain_range: expected"),
        ({"gain_range": True}, "gain_range: expected"),
        ({"gain_range": 1e4}, "gain_range: expected"),
        ({"gain_range": 10.0, "base": False}, "gain_range: 10.0 scales the base's gains"),
    ],
)
def test_bad_gain_ranges_are_one_line_errors(kwargs, match):
    with pytest.raises(ValueError, match=match) as e:
        gym.make(RID, **kwargs)
    assert "\n" not in str(e.value)


def test_a_training_config_takes_the_gain_channel_and_refuses_what_does_not_fit():
    pytest.importorskip("stable_baselines3")
    from astsmc_train.config import check_config

    sb3 = ["learning_rate"]
    base = {"n_timesteps": 100, "eval_freq": 50, "checkpoint_freq": 50}
    ok = check_config({**base, "env_kwargs": {"gain_range": 8.0}, "initial_gain": 0.3}, "sac", sb3, "cfg")
    assert ok["env_kwargs"]["gain_range"] == 8.0 and ok["initial_gain"] == 0.3
    with pytest.raises(ValueError, match=r"initial_gain: 0.3 needs the gain channel \(env_kwargs: gain_range > 1\)"):
        check_config({**base, "initial_gain": 0.3}, "sac", sb3, "cfg")
    with pytest.raises(ValueError, match="gain_range"):
        check_config({**base, "env_kwargs": {"gain_range": 5000.0}}, "sac", sb3, "cfg")
    with pytest.raises(ValueError, match="teacher: the warm start labels the voltage and adaptation channels only"):
        check_config({**base, "env_kwargs": {"gain_range": 8.0}, "teacher": "pid-tuned"}, "sac", sb3, "cfg")
    # and the teacher's labeller itself, for a caller that skips the config
    from astsmc_eval.policies import make_policy
    from astsmc_gym.residual_env import residual_settings
    from astsmc_train.teacher import TeacherResidualPolicy

    with pytest.raises(ValueError, match=r"teacher: labels the voltage and adaptation channels only.*gain_range 8.0"):
        TeacherResidualPolicy(make_policy("pid-tuned"), residual_settings(gain_range=8.0))


@pytest.mark.parametrize("per_joint", [False, True])
def test_the_agent_starts_from_its_initial_gain_and_adaptation(per_joint, tmp_path):
    pytest.importorskip("stable_baselines3")
    import argparse

    from astsmc_train.cli import build, load_hyperparams

    params = {
        **load_hyperparams("sac"),
        "n_envs": 1,
        "per_joint": per_joint,
        "joint_weights": None,
        "env_kwargs": {"adaptation_range": 1e4, "gain_range": 8.0, "decision_period": 5},
        "initial_adaptation": -0.5,
        "initial_gain": 0.25,
    }
    model = build(argparse.Namespace(algo="sac", seed=0, threads=1), params, tmp_path).model
    obs = np.random.default_rng(1).normal(0, 1, (5, model.observation_space.shape[0])).astype(np.float32)
    a, _ = model.predict(obs, deterministic=True)
    expected = [0.0, -0.5, 0.25] if per_joint else [0.0] * 3 + [-0.5] * 3 + [0.25] * 3
    np.testing.assert_allclose(a, np.tile(expected, (5, 1)), atol=1e-6)
    assert model.warmup_mean.tolist() == expected


def test_the_gain_scales_tool_scores_the_fixed_rival_as_the_channel_acts(capsys):
    from astsmc_eval.analysis.gain_scales import main
    from astsmc_gym import metrics
    from astsmc_gym.suites import get_suite

    suite = get_suite("realistic-validation").head(1)
    # the channel at a constant g = 1/2 with G = 4 (2x the gains) and the adaptation at b = -1/2
    # with R = 1e4 (1/100 of kappa), run through the env as an agent acts
    env = gym.make(RID, scenario=suite.scenario, gain_range=4.0, adaptation_range=1e4, **suite.env_settings)
    err, u, _ = traces(env, suite.seeds[0], Constant([0, 0, 0, -0.5, -0.5, -0.5, 0.5, 0.5, 0.5]))
    assert (
        main(["--suite", "realistic-validation", "--episodes", "1", "--scales", "1", "2", "--kappa-scales", "0.01"])
        == 0
    )
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[2:]]
    assert [r[:2] for r in rows] == [["1", "0.01"], ["2", "0.01"]]
    assert rows[1][2] == f"{float(metrics.rms_score(err).mean()):.3f}"
    assert rows[1][3] == f"{float(metrics.tv_rate(u, suite.env_settings['dt']).mean()):.1f}"
    assert rows[0][2] != rows[1][2]


def test_the_gain_scales_tool_refuses_a_test_suite_and_a_bad_factor(capsys):
    from astsmc_eval.analysis.gain_scales import main

    for argv, message in (
        (["--suite", "realistic-test"], "seed 4000000 is not a validation seed"),
        (["--scales", "0"], "expected a number from 0.001 to 1000, got '0'"),
        (["--kappa-scales", "nan"], "expected a number from 0.001 to 1000, got 'nan'"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1


def test_reward_terms_report_the_gain_factor_and_its_step():
    pytest.importorskip("stable_baselines3")
    from astsmc_eval.analysis import reward_terms as tool
    from astsmc_gym.residual_env import residual_settings

    settings = residual_settings(residual_limit=1.0, gain_range=4.0, decision_period=5)

    class Alternating:  # g = (0.5, 0.5, 0) then (0.5, -0.5, 0) ...: factors (2, 2 or 1/2, 1)
        calls = 0

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            Alternating.calls += 1
            g = [0.5, 0.5 if self.calls % 2 else -0.5, 0.0]
            return np.tile(np.array([0, 0, 0, *g], dtype=np.float32), (len(obs), 1)), None

    t = tool.agent_terms(Alternating(), settings, "realistic-validation", 2)
    assert t.actions.factor_median is None  # no adaptation channel
    # joint 2's factor is 1/2 at 2000 decisions and 2 at 2000: the median is their mean
    np.testing.assert_array_equal(t.actions.gain_median, [2.0, 1.25, 1.0])
    # joint 2 steps by 1.5 at every decision but an episode's first
    np.testing.assert_allclose(t.actions.gain_step, [0.0, 1.5, 0.0])
