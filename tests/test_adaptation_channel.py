"""The residual env's adaptation channel (``adaptation_range`` R > 1): the action's second half b
scales the base ASTSMC's adaptation gain to kappa R^b for the decision; zero is Table 1's ASTSMC."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import astsmc_gym
from astsmc_baselines.residual import astsmc_base
from astsmc_baselines.smc import ASTSMC
from astsmc_gym.evaluation import rollout
from astsmc_gym.per_joint import JointSharedAgent, joint_action_space, merge_joint_actions, split_joints
from astsmc_gym.residual import RESIDUAL_OBS_SIZE, ResidualAgentPolicy

RID = astsmc_gym.RESIDUAL_ENV_ID


class LinearAgent:
    """A fixed, deterministic stand-in for a trained agent with ``outputs`` actions: a = tanh(W x)."""

    def __init__(self, seed: int = 0, outputs: int = 6, size: int = RESIDUAL_OBS_SIZE, scale: float = 0.3) -> None:
        self.w = np.random.default_rng(seed).normal(0, scale, (outputs, size))

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        x = np.asarray(obs, dtype=np.float64)
        return np.tanh((x[:, None, :] * self.w[None]).sum(axis=2)).astype(np.float32), None


class Constant:
    """An agent that always returns ``action``."""

    def __init__(self, action) -> None:
        self.action = np.asarray(action, dtype=np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.tile(self.action, (np.asarray(obs).shape[0], 1)), None


def traces(env, seed, agent):
    obs, _ = env.reset(seed=seed)
    errs, us, scales = [], [], []
    while True:
        obs, _, term, trunc, info = env.step(agent.predict(obs[None])[0][0])
        errs.append(info["error_trace"])
        us.append(info["u_trace"])
        scales.append(info.get("kappa_scale"))
        if term or trunc:
            return np.concatenate(errs)[None], np.concatenate(us)[None], scales


def test_zero_action_with_the_channel_is_table_1_astsmc_bit_for_bit():
    env = gym.make(RID, scenario="realistic", adaptation_range=1e4)
    assert env.action_space.shape == (6,)
    err, u, scales = traces(env, 5, Constant(np.zeros(6)))
    ref = rollout(ASTSMC(), "realistic", [5])
    np.testing.assert_array_equal(err, ref.error)
    np.testing.assert_array_equal(u, ref.u)
    assert all(np.array_equal(s, np.ones(3)) for s in scales)  # info["kappa_scale"]: R^0 = 1 exactly


@pytest.mark.parametrize(("b", "kappa"), [(-1.0, 0.5), (-0.5, 1.0), (1.0, 2.0), (0.3, 2.0)])
def test_the_channel_sets_the_adaptation_gain_to_kappa_times_r_to_the_min_of_b_and_0(b, kappa):
    # R = 4: R^b and 2 R^b are exact in binary, so the env must equal ASTSMC(kappa) bit for bit
    env = gym.make(RID, scenario="randomized", adaptation_range=4.0)
    err, u, _ = traces(env, 2, Constant([0, 0, 0, b, b, b]))
    ref = rollout(ASTSMC(kappa=kappa), "randomized", [2])
    np.testing.assert_array_equal(err, ref.error)
    np.testing.assert_array_equal(u, ref.u)
    assert (kappa == 2.0) == np.array_equal(u, rollout(ASTSMC(), "randomized", [2]).u)  # b >= 0: Table 1's


def test_the_agent_with_the_channel_acts_on_the_base_env_as_in_the_residual_env():
    agent = LinearAgent(seed=3)
    settings = {"adaptation_range": 100.0, "residual_limit": 5.0, "decision_period": 5}
    env = gym.make(RID, scenario="realistic", obs_noise=(0.01, 0.5), **settings)
    err, u, _ = traces(env, 7, agent)
    assert err.shape == (1, 10_000, 3)
    policy = ResidualAgentPolicy(agent, base_factory=astsmc_base, **settings)
    via_base = rollout(policy, "realistic", [7], obs_noise=(0.01, 0.5))
    np.testing.assert_array_equal(err, via_base.error)
    np.testing.assert_array_equal(u, via_base.u)
    # the channel reached the command: without it (b = 0) the same voltages give another run
    voltage_only = LinearAgent(seed=3)
    voltage_only.w[3:] = 0.0
    other = rollout(ResidualAgentPolicy(voltage_only, base_factory=astsmc_base, **settings), "realistic", [7])
    assert not np.array_equal(u, other.u)


def test_per_joint_actions_merge_channel_by_channel():
    # per-joint rows 3 r + i hold (a_i, b_i) of observation r; the arm's action is (a_1..a_3, b_1..b_3)
    per_joint = np.array([[1, 10], [2, 20], [3, 30], [4, 40], [5, 50], [6, 60]], dtype=np.float32)
    np.testing.assert_array_equal(merge_joint_actions(per_joint, 2), [[1, 2, 3, 10, 20, 30], [4, 5, 6, 40, 50, 60]])
    np.testing.assert_array_equal(merge_joint_actions(per_joint[:, 0]), [[1, 2, 3], [4, 5, 6]])
    assert joint_action_space(2).shape == (2,)
    with pytest.raises(ValueError, match=r"\(2 entries each\), got 10 entries"):
        merge_joint_actions(per_joint[:5], 2)


def test_a_per_joint_agent_with_two_channels_acts_for_each_joint():
    class PerJoint:  # joint i's action depends on its own error (entry 0) and its one-hot code only
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            code = obs[:, -3:] @ np.array([1.0, 2.0, 3.0])
            return np.stack([np.tanh(obs[:, 0]) * 0.1 * code, -0.1 * code], axis=1).astype(np.float32), None

    obs = np.random.default_rng(0).normal(0, 1, (4, RESIDUAL_OBS_SIZE)).astype(np.float32)
    a, _ = JointSharedAgent(PerJoint(), channels=2).predict(obs)
    assert a.shape == (4, 6)
    joints = split_joints(obs)
    expected, _ = PerJoint().predict(joints)
    np.testing.assert_array_equal(a[:, :3], expected[:, 0].reshape(4, 3))
    np.testing.assert_array_equal(a[:, 3:], expected[:, 1].reshape(4, 3))


def test_per_joint_training_env_has_two_actions_per_joint():
    pytest.importorskip("stable_baselines3")
    from astsmc_train.vec_env import PerJointVecEnv

    venv = gym.make_vec(RID, num_envs=2, vectorization_mode="vector_entry_point", adaptation_range=10.0)
    env = PerJointVecEnv(venv)
    assert env.action_space.shape == (2,) and env.num_envs == 6
    env.reset()
    env.step_async(np.tile([[0.5, -1.0]], (6, 1)).astype(np.float32))
    env.step_wait()
    np.testing.assert_array_equal(env._actions, np.tile([[0.5, 0.5, 0.5, -1.0, -1.0, -1.0]], (2, 1)))


def test_checkers_are_clean_with_the_channel():
    env = gym.make(RID, adaptation_range=1e3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"adaptation_range": 0.5}, r"adaptation_range: expected a number in \[1, 1e\+12\].*got 0.5"),
        ({"adaptation_range": float("nan")}, "adaptation_range: expected"),
        ({"adaptation_range": "wide"}, "adaptation_range: expected"),
        ({"adaptation_range": True}, "adaptation_range: expected"),
        ({"adaptation_range": 1e13}, "adaptation_range: expected"),
        ({"adaptation_range": 10.0, "base": False}, "adaptation_range: 10.0 scales the base's adaptation"),
    ],
)
def test_bad_adaptation_ranges_are_one_line_errors(kwargs, match):
    with pytest.raises(ValueError, match=match) as e:
        gym.make(RID, **kwargs)
    assert "\n" not in str(e.value)


def test_an_action_without_the_channel_is_refused():
    env = gym.make(RID, adaptation_range=10.0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"\(6,\)"):
        env.unwrapped.step(np.zeros(3, np.float32))


def test_a_training_config_takes_the_range_and_refuses_a_bad_one():
    pytest.importorskip("stable_baselines3")
    from astsmc_train.config import ResidualEnvKwargs

    assert ResidualEnvKwargs(adaptation_range=1e4).adaptation_range == 1e4
    with pytest.raises(ValueError, match="adaptation_range"):
        ResidualEnvKwargs(adaptation_range=0.1)


def test_the_agent_starts_from_its_initial_adaptation_and_a_zero_voltage(tmp_path):
    pytest.importorskip("stable_baselines3")
    from astsmc_train.algorithms import ResidualSAC, set_initial_mean, zero_last_layer
    from astsmc_train.vec_env import PerJointVecEnv

    venv = gym.make_vec(RID, num_envs=1, vectorization_mode="vector_entry_point", adaptation_range=1e4)
    model = ResidualSAC("MlpPolicy", PerJointVecEnv(venv), policy_kwargs={"net_arch": [8]}, device="cpu", seed=0)
    zero_last_layer(model, 0.1)
    set_initial_mean(model, [1], -0.99)
    obs = np.random.default_rng(1).normal(0, 1, (5, model.observation_space.shape[0])).astype(np.float32)
    a, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(a[:, 0], 0.0, atol=1e-7)  # the voltage channel starts at ASTSMC's command
    np.testing.assert_allclose(a[:, 1], -0.99, atol=1e-6)  # the adaptation channel at b0
    assert model.warmup_mean.tolist() == [0.0, -0.99]
    with pytest.raises(ValueError, match=r"expected a number in \(-1, 1\), got 1.0"):
        set_initial_mean(model, [1], 1.0)


@pytest.mark.parametrize("per_joint", [False, True])
def test_members_of_neighbouring_seeds_draw_disjoint_training_episodes(per_joint, tmp_path):
    # SB3's seed= re-seeds the env with seed + i; astsmc-train puts back seed * n_envs + i
    pytest.importorskip("stable_baselines3")
    import argparse

    from astsmc_train.cli import build, load_hyperparams

    params = {**load_hyperparams("sac"), "n_envs": 4, "per_joint": per_joint, "joint_weights": None}
    streams = {}
    for seed in (0, 1, 2):
        built = build(argparse.Namespace(algo="sac", seed=seed, threads=1), params, tmp_path)
        streams[seed] = built.env.venv._venv_seeds()
    assert streams == {0: [0, 1, 2, 3], 1: [4, 5, 6, 7], 2: [8, 9, 10, 11]}
