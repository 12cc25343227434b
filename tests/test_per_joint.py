"""One policy shared by the three joints: its observation, reward and training env."""

from __future__ import annotations

import numpy as np
import pytest

from astsmc_baselines.residual import make_residual_vector_env as ThreeDofArmResidualVectorEnv
from astsmc_gym.per_joint import (
    JOINT_OBS_SIZE,
    JointSharedAgent,
    joint_observation_space,
    merge_joint_actions,
    split_joints,
)
from astsmc_gym.residual import OBSERVER_OBS_SIZE, RESIDUAL_OBS_SIZE


@pytest.mark.parametrize(("size", "per"), [(RESIDUAL_OBS_SIZE, 11), (OBSERVER_OBS_SIZE, 13)])
def test_split_joints_puts_each_joints_entries_and_code_in_its_row(size, per):
    rng = np.random.default_rng(0)
    feats = rng.normal(size=(4, size)).astype(np.float32)
    rows = split_joints(feats)
    assert rows.shape == (12, per + 3) and rows.dtype == np.float32
    assert joint_observation_space(size).shape == (per + 3,)
    for r in range(4):
        for i in range(3):
            np.testing.assert_array_equal(rows[3 * r + i, :per], feats[r, i::3])
            np.testing.assert_array_equal(rows[3 * r + i, per:], np.eye(3)[i])


def test_split_joints_refuses_a_wrong_shape():
    with pytest.raises(ValueError, match=r"expected shape \(m, 33\) or \(m, 39\) \(observer\), got \(2, 30\)"):
        split_joints(np.zeros((2, 30)))
    with pytest.raises(ValueError, match=r"expected 3 m per-joint actions \(1 entries each\), got 4 entries"):
        merge_joint_actions(np.zeros(4))


class ErrorAgent:
    """A per-joint agent whose action is its joint's scaled error (entry 0), plus the code."""

    def predict(self, obs, deterministic=False):
        assert obs.shape[1] == JOINT_OBS_SIZE
        return (obs[:, 0] + 10 * np.argmax(obs[:, 11:], axis=1))[:, None], None


def test_joint_shared_agent_maps_each_joint_to_its_own_action():
    feats = np.arange(2 * RESIDUAL_OBS_SIZE, dtype=np.float32).reshape(2, RESIDUAL_OBS_SIZE) / 100
    a, _ = JointSharedAgent(ErrorAgent()).predict(feats)
    np.testing.assert_allclose(a, feats[:, 0:3] + [0, 10, 20])
    one, _ = JointSharedAgent(ErrorAgent()).predict(feats[1])
    np.testing.assert_allclose(one, a[1])


def run_joint_rewards(rate_penalty: float, steps: int = 30, error_l1_weight: float = 0.0, command: float = 0.0):
    env = ThreeDofArmResidualVectorEnv(
        num_envs=4,
        rate_penalty=rate_penalty,
        max_episode_steps=25,
        error_l1_weight=error_l1_weight,
        command_rate_penalty=command,
    )
    env.report(joint_rewards=True)
    env.reset(seed=11)
    rng = np.random.default_rng(1)
    out = []
    for _ in range(steps):
        _, reward, term, trunc, info = env.step(rng.uniform(-1, 1, (4, 3)).astype(np.float32))
        out.append((reward, info["joint_reward"].copy(), term | trunc))
    return out


@pytest.mark.parametrize(
    ("rate_penalty", "l1", "command"), [(0.0, 0.0, 0.0), (2.5, 0.0, 0.0), (2.5, 0.3, 0.0), (2.5, 0.3, 0.4)]
)
def test_the_three_joints_rewards_average_to_the_envs_reward(rate_penalty, l1, command):
    out = run_joint_rewards(rate_penalty, error_l1_weight=l1, command=command)
    for reward, joint, _ in out:
        np.testing.assert_allclose(joint.mean(axis=1), reward, rtol=1e-12, atol=1e-15)
    assert any(d.any() for *_, d in out)  # the autoreset step is covered: all zeros there
    joint = out[5][1]
    assert not np.allclose(joint[:, 0], joint[:, 1]) and not np.allclose(joint[:, 1], joint[:, 2])


def test_joint_rewards_are_not_computed_unless_asked():
    env = ThreeDofArmResidualVectorEnv(num_envs=2)
    env.reset(seed=0)
    assert "joint_reward" not in env.step(np.zeros((2, 3), dtype=np.float32))[4]


@pytest.mark.parametrize("observer", [False, True])
def test_per_joint_vec_env_is_the_native_env_split_by_joint(observer):
    pytest.importorskip("stable_baselines3")
    from astsmc_train.vec_env import PerJointVecEnv

    venv = PerJointVecEnv(ThreeDofArmResidualVectorEnv(num_envs=2, max_episode_steps=3, observer=observer))
    ref = ThreeDofArmResidualVectorEnv(num_envs=2, max_episode_steps=3, observer=observer)
    ref.report(joint_rewards=True)
    size = 16 if observer else JOINT_OBS_SIZE
    assert venv.num_envs == 6 and venv.observation_space.shape == (size,) and venv.action_space.shape == (1,)
    venv.seed(5)
    obs = venv.reset()
    ref_obs, _ = ref.reset(seed=[5, 6])
    np.testing.assert_array_equal(obs, split_joints(ref_obs))
    actions = np.array([[0.5], [-0.2], [0.1], [0.0], [0.3], [-1.0]], dtype=np.float32)
    for k in range(3):
        obs, reward, done, infos = venv.step(actions)
        ref_obs, _, _, _, info = ref.step(actions.reshape(2, 3))
        np.testing.assert_allclose(reward, info["joint_reward"].reshape(-1), rtol=1e-6)
        if k < 2:
            np.testing.assert_array_equal(obs, split_joints(ref_obs))
            assert not done.any()
    assert done.all() and all(i["TimeLimit.truncated"] for i in infos)  # 3 decisions: truncated
    np.testing.assert_array_equal(np.stack([i["terminal_observation"] for i in infos]), split_joints(ref_obs))
    assert not np.array_equal(obs, split_joints(ref_obs))  # the fresh episodes' first observations


def test_joint_weights_scale_each_joints_error_term_not_its_rate_penalty():
    pytest.importorskip("stable_baselines3")
    from astsmc_train.vec_env import PerJointVecEnv

    w = np.array([2.0, 1.0, 0.5])
    venv = PerJointVecEnv(ThreeDofArmResidualVectorEnv(num_envs=2, rate_penalty=3.0), joint_weights=w)
    ref = ThreeDofArmResidualVectorEnv(num_envs=2, rate_penalty=3.0)
    ref.report(joint_rewards=True)
    venv.seed(8)
    venv.reset()
    ref.reset(seed=[8, 9])
    actions = np.linspace(-0.9, 0.9, 6, dtype=np.float32)[:, None]
    _, reward, _, _ = venv.step(actions)
    *_, info = ref.step(actions.reshape(2, 3))
    error_term = info["joint_error_reward"]
    penalty = 3.0 * np.abs(actions.reshape(2, 3).astype(np.float64))  # |r - r_prev| / limit = |a| from a_prev = 0
    np.testing.assert_allclose(info["joint_reward"], error_term - penalty, rtol=1e-6)
    np.testing.assert_allclose(reward, (w * error_term - penalty).reshape(-1), rtol=1e-5)


@pytest.mark.parametrize("bad", [[1.0, 2.0], [1.0, -1.0, 1.0], [1.0, float("nan"), 1.0]])
def test_bad_joint_weights_are_refused(bad):
    pytest.importorskip("stable_baselines3")
    from astsmc_train.vec_env import PerJointVecEnv

    with pytest.raises(ValueError, match=r"joint_weights: expected 3 positive numbers, got \["):
        PerJointVecEnv(ThreeDofArmResidualVectorEnv(num_envs=1), joint_weights=bad)
